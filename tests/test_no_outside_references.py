"""The repository speaks of itself alone: no paths to files outside it (a team's notes, a home folder), no
issue numbers, and every path it names inside the repository exists."""

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
TEXT = (".py", ".md", ".yaml", ".yml", ".sdf", ".xml", ".toml", ".txt", ".cfg")
FILES = sorted(
    p
    for top in ("gripmpc", "examples", "benchmarks", "docs", "tests", ".ci")
    for p in (ROOT / top).rglob("*")
    if p.is_file() and (p.suffix in TEXT or p.name == "run") and "__pycache__" not in p.parts
) + [ROOT / "README.md", ROOT / "pyproject.toml"]
HERE = Path(__file__).resolve()

OUTSIDE = re.compile(r"\bshared/(research|paper|style)\b|/work/|\.\./shared\b|\bhandover-facts\b|drake-notes")
ISSUE = re.compile(r"\bissues? ?#?\d+\b|\bthe user asked\b", re.IGNORECASE)
# a repository path: a top-level folder (not inside a URL such as package://gripmpc/...), parts, an extension
REPO_PATH = re.compile(
    r"(?<![/\w])((?:gripmpc|tests|benchmarks|examples|docs)(?:/[\w.-]+)+\.(?:py|md|yaml|sdf|xml|png|pt))\b"
)
PLACEHOLDER = re.compile(r"_X\.|NNN|\*")  # bench_X.py, run_NNNNN.yaml: a pattern, not a file


def _lines(path: Path):
    for number, line in enumerate(path.read_text(errors="replace").splitlines(), 1):
        yield f"{path.relative_to(ROOT)}:{number}", line


def test_the_files_are_found():
    names = {p.relative_to(ROOT).as_posix() for p in FILES}
    assert {"gripmpc/sim/scenario.py", "gripmpc/data/synthetic.py", "README.md"} <= names
    assert "gripmpc/sim/models/gripper.sdf" in names and "gripmpc/models/checkpoints/MODEL_CARD.md" in names


@pytest.mark.parametrize("pattern", [OUTSIDE, ISSUE], ids=["outside-files", "issue-numbers"])
def test_nothing_names_files_outside_the_repository_or_issue_numbers(pattern):
    found = [
        f"{where}: {line.strip()}"
        for p in FILES
        if p != HERE
        for where, line in _lines(p)
        if pattern.search(line)
    ]
    assert found == []


def test_every_repository_path_named_exists():
    missing = [
        f"{where}: {match}"
        for p in FILES
        if p != HERE
        for where, line in _lines(p)
        for match in REPO_PATH.findall(line)
        if not PLACEHOLDER.search(match) and not (ROOT / match).exists()
    ]
    assert missing == []


def test_the_patterns_catch_what_they_are_for():
    """The checks above must not pass because their patterns match nothing."""
    assert OUTSIDE.search("see shared/research/drake-notes.md") and OUTSIDE.search("in /work/shared/paper")
    assert ISSUE.search("as issue 11 asks") and ISSUE.search("(issue #3)") and not ISSUE.search("mutant #14")
    assert REPO_PATH.findall("`gripmpc/systems/gone.py` and docs/x.png") == [
        "gripmpc/systems/gone.py",
        "docs/x.png",
    ]
