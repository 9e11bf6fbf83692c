"""What gripmpc ships, read from the code without importing Drake or torch: the release policies, the shipped
scenarios and campaign specs, and the version (with the commit of a git checkout).

``gripmpc --help`` and the error messages list these, so neither can drift from the code: the policy names
are the literal :data:`gripmpc.systems.policies.POLICIES` read from that module's source (importing it would
load pydrake), the scenarios and specs are the YAML files in the folders :data:`gripmpc.sim.scenario.
SCENARIOS` and :data:`gripmpc.campaigns.spec.SPECS` name (beside those modules; a test checks that the two
agree).
"""

from __future__ import annotations

import ast
import functools
import importlib.util
import subprocess
from pathlib import Path

from gripmpc.config_fields import did_you_mean

POLICIES_MODULE = "gripmpc.systems.policies"
"""The module whose ``POLICIES`` tuple names the release policies."""

SCENARIO_MODULE = "gripmpc.sim.scenario"
"""The module beside whose file the shipped scenarios lie, in ``scenarios/``."""

SPEC_MODULE = "gripmpc.campaigns.spec"
"""The module beside whose file the shipped campaign specs lie."""


def _module_file(name: str) -> Path:
    """The source file of module ``name``, found without running it."""
    spec = importlib.util.find_spec(name)
    if spec is None or spec.origin is None:
        raise RuntimeError(f"{name}: module not found")
    return Path(spec.origin)


@functools.cache
def release_policies() -> tuple[str, ...]:
    """The release policies' scenario names (``release_policy:``), in their order in the code."""
    tree = ast.parse(_module_file(POLICIES_MODULE).read_text())
    for node in tree.body:
        targets = node.targets if isinstance(node, ast.Assign) else []
        if any(isinstance(t, ast.Name) and t.id == "POLICIES" for t in targets):
            return tuple(ast.literal_eval(node.value))
    raise RuntimeError(f"{POLICIES_MODULE}: no literal POLICIES tuple")


def scenario_folder() -> Path:
    """Folder of the shipped scenario files."""
    return _module_file(SCENARIO_MODULE).parent / "scenarios"


def spec_folder() -> Path:
    """Folder of the shipped campaign specs."""
    return _module_file(SPEC_MODULE).parent


def shipped_scenarios() -> list[str]:
    """The shipped scenarios' names (file stems), sorted."""
    return sorted(p.stem for p in scenario_folder().glob("*.yaml"))


def shipped_specs() -> list[str]:
    """The shipped campaign specs' names (file stems), sorted."""
    return sorted(p.stem for p in spec_folder().glob("*.yaml"))


def resolve_named_file(text: str | Path, kind: str, folder: Path, names: list[str]) -> Path:
    """A file given on the command line, or the shipped one of that name.

    ``text`` that names an existing file is that file. A bare name without a folder (``heavy_baton``, or
    ``heavy_baton.yaml``) that is no file here is the shipped file of that name if there is one.

    Args:
        text: what was given.
        kind: what it is, for the message (``"scenario"``, ``"campaign spec"``).
        folder: where the shipped ones lie; names: their names.

    Raises:
        ValueError: for a path that is no file (``no such file``), or a bare name that is neither a file nor
            a shipped name (``not a file and not a shipped <kind>``, with the nearest shipped names); both
            list the shipped names.
    """
    path = Path(text)
    if path.is_file():
        return path
    shipped = ", ".join(names)
    bare = path.parent == Path(".")
    if bare:
        stem = path.stem if path.suffix in (".yaml", ".yml") else path.name
        if stem in names:
            return folder / f"{stem}.yaml"
        if path.suffix not in (".yaml", ".yml"):
            raise ValueError(
                f"{kind} {str(text)!r}: not a file and not a shipped {kind}{did_you_mean(stem, names)} "
                f"(shipped: {shipped})"
            )
    what = "a folder, not a file" if path.is_dir() else "no such file"
    hint = did_you_mean(path.stem, names) if bare else ""
    raise ValueError(f"{kind} {text}: {what}{hint} (shipped {kind}s: {shipped})")


def version() -> str:
    """``gripmpc X.Y.Z``, plus `` (commit abc1234)`` (`` + local changes``) when run from a git checkout."""
    import gripmpc

    text = f"gripmpc {gripmpc.__version__}"
    root = Path(gripmpc.__file__).resolve().parent.parent
    if not (root / ".git").exists():
        return text

    def git(*argv: str) -> subprocess.CompletedProcess:
        return subprocess.run(["git", "-C", str(root), *argv], capture_output=True, text=True, timeout=5)

    try:
        commit = git("rev-parse", "--short=10", "HEAD")
        changed = git("status", "--porcelain", "--untracked-files=no")
    except (OSError, subprocess.SubprocessError):
        return text
    if commit.returncode != 0 or not commit.stdout.strip():
        return text
    local = " + local changes" if changed.returncode == 0 and changed.stdout.strip() else ""
    return f"{text} (commit {commit.stdout.strip()}{local})"
