"""Sphinx extension of the gripmpc docs: pages written from the code at build time, and re-exported names.

At ``builder-inited`` it writes, into the source folder (git-ignored, see ``docs/.gitignore``):

* ``api/``: one page per package of the API reference, one ``automodule`` per module found in the package,
  so a new module is documented without editing a page;
* ``scenario-fields.md``: every field of :class:`gripmpc.sim.scenario.HandoverScenario` with its type,
  default, unit, documented range and description (from :mod:`gripmpc.config_fields`);
* ``_generated/handover_diagram.dot`` and ``.svg``: Drake's Graphviz drawing of the default handover diagram,
  drawn by Graphviz's ``dot``;
* ``_generated/scenarios.md``: the shipped scenarios, each with its file's comment and the fields it sets.

A file is rewritten only when its text changes, so an incremental build re-reads only what moved.

The API pages document every object where it is defined (``gripmpc.data.handover.Handover``), while the
docstrings name it where users import it (``gripmpc.data.Handover``) or by its bare name inside a module that
imports it. ``missing-reference`` resolves such a name by importing it and looking up where it is defined;
a name that does not import still fails the nitpicky build.
"""

from __future__ import annotations

import importlib
import pkgutil
import re
import sys
from pathlib import Path

#: The packages of the API reference, in reading order (the layers, left to right), with a one-line summary.
API_PACKAGES = {
    "gripmpc.data": "Handover data: readers, the long-form CSV, crossing alignment, the synthetic generator.",
    "gripmpc.models": "The learned forecaster, its baselines, training, checkpoints and evaluation.",
    "gripmpc.control": "Actuator models, grasp contacts and friction cones, the grip MPC.",
    "gripmpc.outcome": "The verdict of one handover from its raw signals.",
    "gripmpc.systems": "Drake systems that run on the robot: predictor, release, policies, controller.",
    "gripmpc.hardware": "The controller behind LCM, its drivers and replay.",
    "gripmpc.sim": "The simulated handover: scene, scenario, diagram, takers, recording, stand-in robot.",
    "gripmpc.campaigns": "Randomized campaigns and the release-policy benchmark.",
    "gripmpc.config_fields": "The fields of a config (path, type, default, unit, range), from its source.",
    "gripmpc.config_yaml": "Configs from YAML: --set items, nested field types, the scenario's moved keys.",
    "gripmpc.progress": "Progress of long commands: a bar on a terminal, a line now and then in a log.",
}

DIAGRAM_DOT = Path("_generated") / "handover_diagram.dot"
FIELDS_PAGE = Path("scenario-fields.md")
SCENARIOS_TABLE = Path("_generated") / "scenarios.md"


def modules_of(package: str) -> list[str]:
    """The package itself, then every module and subpackage under it (sorted by name)."""
    mod = importlib.import_module(package)
    if not hasattr(mod, "__path__"):
        return [package]
    found = [package]
    for info in pkgutil.walk_packages(mod.__path__, prefix=package + "."):
        if not info.name.rsplit(".", 1)[-1].startswith("_"):
            found.append(info.name)
    return sorted(found[:1]) + sorted(found[1:])


def api_page(package: str, summary: str) -> str:
    """The MyST source of one package's API page (autodoc emits reStructuredText, hence ``eval-rst``)."""
    lines = [f"# `{package}`", "", summary, ""]
    modules = modules_of(package)
    if len(modules) == 1:
        return "\n".join(lines + ["```{eval-rst}", f".. automodule:: {package}", "```", ""])
    lines += ["```{eval-rst}", f".. automodule:: {package}", "   :no-members:", "```", ""]
    for name in modules[1:]:
        lines += [f"## `{name}`", "", "```{eval-rst}", f".. automodule:: {name}", "```", ""]
    return "\n".join(lines)


def api_index() -> str:
    """The MyST source of the API reference's index page."""
    lines = [
        "# API reference",
        "",
        "Rendered from the docstrings. Each object is documented in the module that defines it; the packages",
        "re-export the public names (`from gripmpc.control import GripMPC`).",
        "",
        "```{toctree}",
        ":maxdepth: 1",
        "",
    ]
    lines += [package.replace("gripmpc.", "") for package in API_PACKAGES]
    lines += ["```", ""]
    lines += [
        f"- [`{package}`]({package.replace('gripmpc.', '')}.md): {summary}"
        for package, summary in API_PACKAGES.items()
    ]
    return "\n".join(lines) + "\n"


def diagram_dot() -> str:
    """Drake's Graphviz source of the default handover diagram (``build_handover_diagram`` of ``default``)."""
    from gripmpc.sim import build_handover_diagram, load_scenario

    handles = build_handover_diagram(load_scenario("default", overrides=["output.replay=false"]))
    # The plant's inputs drawn apart from its outputs, so the signals flow left to right.
    return handles.diagram.GetGraphvizString(max_depth=1, options={"plant/split": "I/O"})


def render_svg(dot_source: str) -> str:
    """The SVG of a Graphviz source, drawn by Graphviz's ``dot``.

    Raises:
        RuntimeError: if ``dot`` is not on the PATH (``apt-get install graphviz``) or fails.
    """
    import shutil
    import subprocess

    dot = shutil.which("dot")
    if dot is None:
        raise RuntimeError(
            "the docs draw the handover diagram with Graphviz's `dot`: apt-get install graphviz"
        )
    done = subprocess.run([dot, "-Tsvg"], input=dot_source, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise RuntimeError(f"dot failed on the handover diagram: {done.stderr.strip()}")
    return done.stdout


def fields_page() -> str:
    """The MyST source of the scenario field reference, from :func:`gripmpc.config_fields.describe_fields`."""
    from gripmpc.config_fields import describe_fields
    from gripmpc.sim.scenario import HandoverScenario

    return render_fields(describe_fields(HandoverScenario))


def scenarios_table() -> str:
    """A Markdown table of the shipped scenarios: name, the file's leading comment, the fields it sets."""
    import yaml

    folder = Path(importlib.import_module("gripmpc.sim").__file__).parent / "scenarios"
    rows = ["| scenario | what it is | fields it sets |", "|---|---|---|"]
    for path in sorted(folder.glob("*.yaml")):
        text = path.read_text(encoding="utf-8")
        comment = []
        for line in text.splitlines():
            if not line.startswith("#"):
                break
            comment.append(line.lstrip("#").strip())
        data = yaml.safe_load(text) or {}
        fields = []
        for name, v in _leaves(data):
            shown = yaml.safe_dump(v, default_flow_style=True).strip().removesuffix("...").strip()
            fields.append(f"`{name}: {shown}`")
        rows.append(f"| `{path.stem}` | {_cell(' '.join(comment))} | {', '.join(fields) or '(none)'} |")
    return "\n".join(rows) + "\n"


def _leaves(data: dict, prefix: str = "") -> list[tuple[str, object]]:
    """(dotted key, value) of every leaf of a parsed scenario file, in the file's order."""
    out = []
    for key, value in data.items():
        if isinstance(value, dict) and value:
            out += _leaves(value, f"{prefix}{key}.")
        else:
            out.append((f"{prefix}{key}", value))
    return out


def _cell(value: object) -> str:
    text = "" if value is None else str(value)
    return text.replace("|", "\\|").replace("\n", " ")


def render_fields(fields) -> str:
    """A field reference page from a list of FieldDoc (path, type, default, unit, range, doc)."""
    lines = [
        "# Scenario fields",
        "",
        "Every field of `HandoverScenario`, written from the dataclasses when the docs are built, so it",
        "always matches the code. Set any of them in a scenario file, or on the command line with",
        "`gripmpc simulate --set path=value` (`--set baton.mass=1.8`, `--set taker.human.stiffness=1500`).",
        "Units are SI unless the unit column says otherwise; a range is the one the code documents.",
        "",
    ]
    sections: dict[str, list] = {}
    for field in fields:
        head = field.path.split(".", 1)[0] if "." in field.path else ""
        sections.setdefault(head, []).append(field)
    for head, group in sections.items():
        lines += [f"## `{head}`" if head else "## Top level", ""]
        lines += ["| field | default | unit | range | description |", "|---|---|---|---|---|"]
        for f in group:
            default = "`null`" if f.default is None else f"`{_cell(f.default)}`"
            cells = [f"`{f.path}` ({_cell(f.type)})", default, _cell(f.unit), _cell(f.range), _cell(f.doc)]
            lines.append("| " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines)


def write_if_changed(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    if not path.exists() or path.read_text(encoding="utf-8") != text:
        path.write_text(text, encoding="utf-8")


def generate(srcdir: Path) -> None:
    """Write every generated page under ``srcdir`` (the docs folder)."""
    write_if_changed(srcdir / "api" / "index.md", api_index())
    for package, summary in API_PACKAGES.items():
        write_if_changed(srcdir / "api" / f"{package.replace('gripmpc.', '')}.md", api_page(package, summary))
    write_if_changed(srcdir / FIELDS_PAGE, fields_page())
    write_if_changed(srcdir / SCENARIOS_TABLE, scenarios_table())
    dot_source = diagram_dot()
    write_if_changed(srcdir / DIAGRAM_DOT, dot_source)
    svg = srcdir / DIAGRAM_DOT.with_suffix(".svg")
    if not svg.exists() or (srcdir / DIAGRAM_DOT).stat().st_mtime > svg.stat().st_mtime:
        write_if_changed(svg, render_svg(dot_source))


def _on_builder_inited(app) -> None:
    generate(Path(app.srcdir))


def _defined_at(target: str, module: str | None, classname: str | None):
    """Where the object a reference names is defined: its full dotted name, or None if it does not import."""
    candidates = []
    if module and classname:
        candidates.append(f"{module}.{classname}.{target}")
    if module:
        candidates.append(f"{module}.{target}")
    candidates.append(target)
    for candidate in candidates:
        parts = candidate.split(".")
        if not all(parts):
            continue
        for cut in range(len(parts), 0, -1):
            try:
                obj = importlib.import_module(".".join(parts[:cut]))
            except (ImportError, ValueError):
                continue
            owner = None
            try:
                for attr in parts[cut:]:
                    owner, obj = obj, getattr(obj, attr)
            except AttributeError:
                break
            if isinstance(obj, type(sys)):
                return obj.__name__, None
            qualname = getattr(obj, "__qualname__", None)
            where = getattr(obj, "__module__", None)
            if (
                isinstance(qualname, str)
                and isinstance(where, str)
                and not isinstance(obj, (int, float, str))
            ):
                return f"{where}.{qualname}", None
            # A constant or a property: found by identity among the documented names that end the same way.
            return None, (owner, parts[-1], obj)
    return None, None


def _on_missing_reference(app, env, node, contnode):
    if node.get("refdomain") != "py":
        return None
    domain = env.get_domain("py")
    target = node.get("reftarget", "").lstrip(".~")
    fullname, by_identity = _defined_at(target, node.get("py:module"), node.get("py:class"))
    if fullname is None and by_identity is not None:
        _owner, attr, obj = by_identity
        for name in domain.objects:
            if not name.endswith("." + attr):
                continue
            mod_name, _, rest = name.rpartition(".")
            holder = sys.modules.get(mod_name)
            if holder is None:
                try:
                    holder_mod, _, cls = mod_name.rpartition(".")
                    holder = getattr(sys.modules[holder_mod], cls)
                except (KeyError, AttributeError):
                    continue
            value = holder.__dict__.get(rest, None) if hasattr(holder, "__dict__") else None
            if value is obj or (value is not None and getattr(holder, rest, None) is obj):
                fullname = name
                break
    if fullname is None or fullname not in domain.objects:
        # A bare name used in a module that does not import it: the one documented object of that name.
        matches = [name for name in domain.objects if name.endswith("." + target)]
        if len(matches) != 1:
            return None
        fullname = matches[0]
    from sphinx.util.nodes import make_refnode

    entry = domain.objects[fullname]
    return make_refnode(app.builder, node["refdoc"], entry.docname, entry.node_id, contnode, fullname)


#: Napoleon's section headers (Google style); their bodies are napoleon's to parse.
_NAPOLEON_SECTIONS = {
    "args",
    "arguments",
    "attention",
    "attributes",
    "caution",
    "danger",
    "error",
    "hint",
    "important",
    "keyword args",
    "keyword arguments",
    "methods",
    "note",
    "notes",
    "other parameters",
    "parameters",
    "receive",
    "receives",
    "return",
    "returns",
    "raise",
    "raises",
    "references",
    "see also",
    "tip",
    "todo",
    "warning",
    "warnings",
    "warn",
    "warns",
    "yield",
    "yields",
}
_LITERAL = re.compile(r"``.*?``")
_LIST_ITEM = re.compile(r"([-*+]|\d+\.|#\.)\s")


def _indent(line: str) -> int:
    return len(line) - len(line.lstrip())


def _escape_bars(line: str) -> str:
    """``|x|`` (a norm) escaped outside inline literals, so docutils does not read a substitution."""
    pieces, last = [], 0
    for match in _LITERAL.finditer(line):
        pieces += [line[last : match.start()].replace("|", "\\|"), match.group(0)]
        last = match.end()
    return "".join(pieces + [line[last:].replace("|", "\\|")])


def plain_text_blocks(lines: list[str]) -> list[str]:
    """A docstring written as plain text, made into reStructuredText that reads the same.

    gripmpc's docstrings lay out ports, frames and terms as a top-level line ending in ``:`` followed by an
    indented block (``Ports:`` then ``input wrench: ...`` with deeper continuation lines). Docutils reads that
    as a broken definition list; here such a block becomes a literal block, shown as written. Napoleon's own
    sections (``Args:``, ``Returns:``, ...) are left to napoleon, except ``Example(s):``, whose code becomes a
    literal block too. Bars outside inline literals are escaped (``|f|`` is a norm, not a substitution).
    """
    out: list[str] = []
    i = 0
    while i < len(lines):
        line = lines[i]
        nxt = lines[i + 1] if i + 1 < len(lines) else ""
        stripped = line.strip()
        label = stripped[:-1].strip().lower()
        opens_block = (
            _indent(line) == 0
            and not _LIST_ITEM.match(line)
            and stripped.endswith(":")
            and not stripped.endswith("::")
            and nxt.strip()
            and _indent(nxt) > 0
            and label not in _NAPOLEON_SECTIONS
        )
        if not opens_block:
            out.append(_escape_bars(line))
            i += 1
            continue
        out += [_escape_bars(line) + ":", ""]
        i += 1
        while i < len(lines) and (not lines[i].strip() or _indent(lines[i]) > 0):
            out.append(lines[i])
            i += 1
        out.append("")
    return out


def _plain_text(app, what, name, obj, options, lines) -> None:
    lines[:] = plain_text_blocks(lines)


_RAW_DOCSTRINGS: dict[str, list[str]] = {}
_PLAIN_KINDS = ("attribute", "data", "property")


def _keep_raw(app, what, name, obj, options, lines) -> None:
    """Before napoleon: remember an attribute's docstring as written."""
    if what in _PLAIN_KINDS:
        _RAW_DOCSTRINGS[name] = list(lines)


def _restore_raw(app, what, name, obj, options, lines) -> None:
    """After napoleon: give an attribute back its docstring as written.

    Napoleon reads the first line of an attribute's docstring as ``type: description``, so the docstring of a
    constant that starts "Order (x, y, z): ..." would render "Order" as an unknown type. gripmpc's attribute
    docstrings are prose, so napoleon is kept off them.
    """
    if what in _PLAIN_KINDS and name in _RAW_DOCSTRINGS:
        lines[:] = _RAW_DOCSTRINGS.pop(name)


def _factory_defaults(app, what, name, obj, options, signature, return_annotation):
    """A dataclass field's ``default_factory`` shows as ``<factory>``, which no signature parser reads."""
    if signature and "<factory>" in signature:
        return signature.replace("<factory>", "..."), return_annotation
    return None


def setup(app):
    app.connect("autodoc-process-signature", _factory_defaults)
    app.connect("autodoc-process-docstring", _plain_text, priority=50)
    app.connect("autodoc-process-docstring", _keep_raw, priority=100)
    app.connect("autodoc-process-docstring", _restore_raw, priority=900)
    app.connect("builder-inited", _on_builder_inited)
    app.connect("missing-reference", _on_missing_reference)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
