"""The docs pages: their Python runs, they type no measured figure, and their generated parts cover the code.

* Every fenced ```python block of every page under docs/ is executed in a fresh namespace (tracebacks name the
  page and line). A block fenced ```python notest is only shown, never run.
* No measured figure is typed by hand into README.md or a page outside docs/results/ (the benchmarks write
  those): a number with a unit of time, force, length, memory or a ratio in prose fails. Settings are written
  as code (`baton.mass: 0.8`); code blocks and inline code are not checked.
* The generated pages (docs/_ext/gripmpc_docs.py): the scenario field reference lists every field of
  HandoverScenario, found here by walking the dataclasses; the API pages name every module file; the diagram's
  drawing holds every named system of the built diagram.
"""

import contextlib
import dataclasses as dc
import importlib.util
import io
import re
import typing
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
README = ROOT / "README.md"
GENERATED = ("_build", "_generated", "api", "results")  # written by the build or by the benchmarks
GENERATED_PAGES = ("scenario-fields.md",)
RECORDS = ("mutation-testing.md",)  # a dated record of a mutmut run (date, version, machine), not a benchmark


def _load_extension():
    spec = importlib.util.spec_from_file_location("gripmpc_docs", DOCS / "_ext" / "gripmpc_docs.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


EXT = _load_extension()


def pages() -> list[Path]:
    """The docs pages written by hand (not the build's output, the generated pages or the results)."""
    found = []
    for path in sorted(DOCS.rglob("*.md")):
        rel = path.relative_to(DOCS)
        if rel.parts[0] in GENERATED or rel.as_posix() in GENERATED_PAGES:
            continue
        found.append(path)
    return found


# ---------------------------------------------------------------------------------------------------------
# Python blocks

_FENCE = re.compile(r"^```python(?P<info>[^\n]*)\n(?P<code>.*?)^```[ \t]*$", re.DOTALL | re.MULTILINE)


def python_blocks(text: str) -> list[tuple[int, str, bool]]:
    """(line of the block's first code line, the code, runnable) for every ```python block of a page."""
    blocks = []
    for match in _FENCE.finditer(text):
        line = text.count("\n", 0, match.start("code")) + 1
        runnable = "notest" not in match.group("info").split()
        blocks.append((line, match.group("code"), runnable))
    return blocks


BLOCKS = [
    (path, line, code)
    for path in pages()
    for line, code, runnable in python_blocks(path.read_text())
    if runnable
]


def test_the_extractor_finds_blocks_lines_and_the_notest_mark():
    text = "# A\n\n```python\nx = 1\n```\n\n```python notest\nrobot.connect()\n```\n```bash\nls\n```\n"
    assert python_blocks(text) == [(4, "x = 1\n", True), (8, "robot.connect()\n", False)]
    assert len(BLOCKS) >= 5, "the docs pages lost their runnable Python blocks"


@pytest.mark.parametrize(
    ("path", "line", "code"), BLOCKS, ids=[f"{p.relative_to(DOCS)}:{n}" for p, n, _ in BLOCKS]
)
def test_docs_block_runs(path, line, code):
    namespace: dict = {"__name__": "__docs__"}
    with contextlib.redirect_stdout(io.StringIO()):
        # Offset the code so a traceback's line number is the page's.
        exec(compile("\n" * (line - 1) + code, str(path), "exec"), namespace)  # noqa: S102


# ---------------------------------------------------------------------------------------------------------
# No measured figure typed by hand

UNITS = "ms|µs|μs|us|ns|s|min|h|mN|N·m|N/s|N/m|N|mm|cm|%|×|runs/s|MB|kB|GB|m/s³|m/s²|Hz|kHz|kg"
FIGURE = re.compile(rf"(?<![\w.])[-+−]?\d+(?:[.,]\d+)?\s?(?:{UNITS})(?![\w/])")
ALLOWED = ("9.81 m/s²",)  # physical constants, not measurements
_CODE_BLOCK = re.compile(r"^(```+|~~~+).*?^\1[ \t]*$", re.DOTALL | re.MULTILINE)
_INLINE_CODE = re.compile(r"(`+)(?:(?!\1).)+?\1")
_LINK_TARGET = re.compile(r"\]\([^)]*\)")


def typed_figures(text: str) -> list[tuple[int, str]]:
    """(line, text) of every number with a unit in a page's prose (outside code blocks and inline code)."""
    text = _CODE_BLOCK.sub(lambda m: "\n" * m.group(0).count("\n"), text)
    found = []
    for number, line in enumerate(text.splitlines(), 1):
        prose = _LINK_TARGET.sub("]()", _INLINE_CODE.sub("``", line))
        for allowed in ALLOWED:
            prose = prose.replace(allowed, "")
        found += [(number, m.group(0)) for m in FIGURE.finditer(prose)]
    return found


def test_the_figure_check_tells_figures_from_settings():
    text = (
        "The tick takes 248 µs median and 3.3× real time, 12 %.\n"
        "A setting: `baton.mass: 0.8` kg, `--duration 2.9`, g = 9.81 m/s².\n"
        "```\ngripmpc hardware --duration 2.9  # 0.9 ms\n```\n"
        "Pull 2.1 N; slip 0.01mm; 0.77 runs/s; [a link](results/x-10ms.md); Python 3.11; 70 steps.\n"
    )
    assert typed_figures(text) == [
        (1, "248 µs"),
        (1, "3.3×"),
        (1, "12 %"),
        (6, "2.1 N"),
        (6, "0.01mm"),
        (6, "0.77 runs/s"),
    ]


@pytest.mark.parametrize(
    "path", [README, *pages()], ids=lambda p: p.relative_to(ROOT).as_posix() if p.is_absolute() else str(p)
)
def test_no_figure_is_typed_by_hand(path):
    if path.name in RECORDS and path.parent == DOCS:
        pytest.skip("a dated record of a mutation-testing run, which no benchmark repeats")
    found = typed_figures(path.read_text(encoding="utf-8"))
    assert not found, (
        f"{path.relative_to(ROOT)}: numbers with units typed by hand (include docs/results/ instead, or "
        f"write a setting as code): " + ", ".join(f"line {n}: {t!r}" for n, t in found)
    )


# ---------------------------------------------------------------------------------------------------------
# README as a front page


def test_the_readme_is_a_front_page_whose_links_resolve():
    text = README.read_text(encoding="utf-8")
    assert len(text.splitlines()) <= 200
    targets = [t.split("#")[0] for t in re.findall(r"\]\(([^)]+)\)", text) if "://" not in t]
    assert "docs/index.md" in targets and "CHANGELOG.md" in targets
    for target in targets:
        if target.startswith("docs/results/") and not (ROOT / "docs" / "results").is_dir():
            continue  # written by `python benchmarks/run_all.py`
        assert (ROOT / target).exists(), f"README.md links to {target}, which does not exist"


def test_every_topic_page_is_in_the_table_of_contents():
    index = (DOCS / "index.md").read_text(encoding="utf-8")
    toc = re.search(r"```\{toctree\}(.*?)```", index, re.DOTALL).group(1).split()
    for path in pages():
        rel = path.relative_to(DOCS).with_suffix("").as_posix()
        if rel == "index" or path.name in RECORDS:  # the record is included in testing.md
            continue
        assert rel in toc, f"docs/{rel}.md is not in docs/index.md's toctree"
    assert "scenario-fields" in toc and "api/index" in toc


# ---------------------------------------------------------------------------------------------------------
# Generated pages


def _fields_by_walking(schema: type, prefix: str = "") -> list[str]:
    """Every leaf field's dotted path, walking nested dataclasses and pydrake configs (``__fields__``)."""
    hints = typing.get_type_hints(schema)
    paths = []
    for field in dc.fields(schema):
        kind = hints[field.name]
        path = prefix + field.name
        if dc.is_dataclass(kind):
            paths += _fields_by_walking(kind, path + ".")
        elif isinstance(getattr(kind, "__fields__", None), tuple):
            paths += [f"{path}.{f.name}" for f in kind.__fields__]
        else:
            paths.append(path)
    return paths


def test_the_field_reference_lists_every_field_of_the_scenario_once():
    from gripmpc.sim.scenario import HandoverScenario

    page = EXT.fields_page()
    listed = re.findall(r"^\| `([^`]+)` \(", page, re.MULTILINE)
    expected = _fields_by_walking(HandoverScenario)
    assert len(expected) > 100  # the walk found the nested configs
    assert sorted(listed) == sorted(expected)
    # Spot checks against the dataclasses' own defaults and units.
    row = next(line for line in page.splitlines() if line.startswith("| `taker.human.stiffness` (float) |"))
    assert "`500.0`" in row and "| N/m |" in row
    row = next(line for line in page.splitlines() if line.startswith("| `baton.mass` (float) |"))
    assert f"`{HandoverScenario().baton.mass}`" in row and "| kg |" in row


def test_the_api_pages_name_every_module():
    pages_text = "\n".join(EXT.api_page(p, s) for p, s in EXT.API_PACKAGES.items())
    for package in EXT.API_PACKAGES:
        folder = ROOT / Path(*package.split("."))
        files = sorted(folder.rglob("*.py")) if folder.is_dir() else [folder.with_suffix(".py")]
        for file in files:
            if file.name.startswith("_") and file.name != "__init__.py":
                continue
            parts = file.relative_to(ROOT).with_suffix("").parts
            name = ".".join(parts[:-1] if file.name == "__init__.py" else parts)
            assert f".. automodule:: {name}\n" in pages_text, f"{name} is missing from the API reference"
    index = EXT.api_index()
    assert all(p.replace("gripmpc.", "") in index for p in EXT.API_PACKAGES)


def test_the_diagram_drawing_holds_every_named_system_of_the_built_diagram():
    from gripmpc.sim import build_handover_diagram, load_scenario

    handles = build_handover_diagram(load_scenario("default", overrides=["output.replay=false"]))
    names = [s.get_name() for s in handles.diagram.GetSystems()]
    dot = EXT.diagram_dot()
    assert dot.startswith("digraph")
    for name in ("plant", "wrist_sensor", "release_trigger", "release_policy", "grip_controller", "taker"):
        assert name in names
    for name in names:
        assert f"name={name}" in dot, f"the drawing lacks {name}"


def test_the_scenario_table_lists_every_shipped_scenario_with_its_fields():
    table = EXT.scenarios_table()
    folder = ROOT / "gripmpc" / "systems" / "scenarios"
    for path in folder.glob("*.yaml"):
        assert f"| `{path.stem}` |" in table
    row = next(line for line in table.splitlines() if line.startswith("| `weak_taker` |"))
    assert "`taker.human.grip_strength: 5.0`" in row


def test_plain_text_docstring_blocks_become_literal_blocks():
    lines = [
        "A system.",
        "",
        "Ports:",
        "    input ``wrench``: (6,) [N, N·m],",
        "        NaN while stale.",
        "Both from state.",
        "",
        "Args:",
        "    period: tick period [s].",
        "* a list item ending in a colon:",
        "  its text.",
        "The norm |f| / g.",
    ]
    assert EXT.plain_text_blocks(lines) == [
        "A system.",
        "",
        "Ports::",
        "",
        "    input ``wrench``: (6,) [N, N·m],",
        "        NaN while stale.",
        "",
        "Both from state.",
        "",
        "Args:",
        "    period: tick period [s].",
        "* a list item ending in a colon:",
        "  its text.",
        "The norm \\|f\\| / g.",
    ]
