"""The targets a benchmark checks: one line per target (measured, bound, met or missed) and the exit status.

Every benchmark that has targets builds a list of :class:`Target` from its figures after its table, prints
them with :func:`check_targets` and returns its status, so ``python benchmarks/bench_X.py --check`` exits 1
when a target is missed (a CI job or a release script can rely on the figures, not only print them).
"""

import argparse
import dataclasses as dc
import sys
from typing import TextIO

_COMPARE = {
    "<=": lambda value, bound: value <= bound,
    "<": lambda value, bound: value < bound,
    ">=": lambda value, bound: value >= bound,
    ">": lambda value, bound: value > bound,
}


@dc.dataclass(frozen=True)
class Target:
    """One measured figure and the bound it must meet.

    Attributes:
        name: what is measured, e.g. ``"controller tick p99"``.
        value: the measured figure, in ``unit``.
        op: ``"<="``, ``"<"``, ``">="`` or ``">"``: met when ``value op bound``.
        bound: the target, in ``unit``.
        unit: unit of value and bound (``"µs"``, ``"s"``, ``"x real time"``; ``""`` for a ratio).
    """

    name: str
    value: float
    op: str
    bound: float
    unit: str = ""

    def __post_init__(self):
        if self.op not in _COMPARE:
            raise ValueError(f"Target {self.name!r}: op must be one of {sorted(_COMPARE)}, got {self.op!r}")

    @property
    def met(self) -> bool:
        """True if ``value op bound``; a NaN (nothing measured) compares false: it misses."""
        return _COMPARE[self.op](self.value, self.bound)

    def line(self) -> str:
        unit = f" {self.unit}" if self.unit else ""
        return (
            f"target {self.name}: {self.value:.4g}{unit} (target {self.op} {self.bound:g}{unit}): "
            f"{'met' if self.met else 'MISSED'}"
        )

    def as_dict(self) -> dict:
        """JSON-ready: the fields plus ``met``."""
        return {**dc.asdict(self), "met": self.met}


def add_check_option(parser: argparse.ArgumentParser) -> None:
    """Add ``--check`` (exit status 1 when a target is missed) to a benchmark's parser."""
    parser.add_argument(
        "--check", action="store_true", help="exit with status 1 when a target is missed (0 when all are met)"
    )


def check_targets(targets: list[Target], *, check: bool = True, out: TextIO | None = None) -> int:
    """Print one line per target and return the exit status.

    Args:
        targets: the benchmark's targets with their measured values (at least one).
        check: True (``--check``): status 1 when any target is missed; False: always 0 (report only).
        out: where the lines go (default: stdout).

    Returns:
        0 if every target is met or ``check`` is False, else 1.

    Raises:
        ValueError: if ``targets`` is empty (a check of nothing must not pass).
    """
    if not targets:
        raise ValueError("targets: expected at least one target, got none")
    out = sys.stdout if out is None else out
    for target in targets:
        print(target.line(), file=out)
    missed = [t.name for t in targets if not t.met]
    print(f"targets: {len(targets) - len(missed)} of {len(targets)} met", file=out)
    return 1 if check and missed else 0
