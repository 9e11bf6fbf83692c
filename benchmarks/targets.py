"""The targets a benchmark checks: one line per target (measured, bound, met or missed) and the exit status.

Every benchmark that has targets builds a list of :class:`Target` from its figures after its table, prints
them with :func:`check_targets` and returns its status, so ``python benchmarks/bench_X.py --check`` exits 1
when a target is missed (a CI job or a release script can rely on the figures, not only print them).
"""

import argparse
import dataclasses as dc
import sys
from typing import TextIO

# The bounds, one place for every benchmark (each imports its own). Speed is judged by ratios measured in the
# same run: this machine's absolute speed drifts by a factor of two within an hour, their ratios do not.

# bench_handover: the 3 s default handover (human taker, lstm, MPC) at the 1 ms plant step.
MIN_CLOSED_LOOP_TO_PLANT = 0.8  # closed-loop real-time factor / the plant alone's, same run
MAX_TICK_P99_US = 1000.0  # the 120 Hz controller tick (trigger + predictor + MPC) p99 <= 1 ms of its 8.3 ms

# bench_campaign: campaign workers on the population spec's 3 s handovers.
MIN_WORKER_TO_PLANT = 0.8  # one worker's runs/s / the runs/s the plant alone allows, same run
MIN_SPEEDUP_1_TO_2 = 1.8  # runs/s on the run loop with 2 workers / with 1
MAX_FIXED_START_S = 3.0  # wall time a campaign spends beyond its run loop (worker start, imports, builds)
MAX_WORKER_RSS_MB = 1536.0  # peak resident memory of any worker process

# bench_mpc: GripMPC with DAQP in every closed-loop family.
MAX_SOLVE_P99_US = 1000.0  # a solve p99 above 1 ms cannot meet the 120 Hz tick's budget (nor 1 kHz)
MAX_SOLVE_MEDIAN_US = 120.0
MIN_CVXPY_SLOWDOWN = 30.0  # cvxpy + OSQP median / GripMPC (DAQP) median, same run
MAX_PLAN_DIFF_N = 1e-4  # every command of an 'optimal' plan against cvxpy + Clarabel's

# bench_forecaster: GripForecaster.update runs inside the controller tick.
MAX_UPDATE_TO_NUMPY_RATIO = 2.0  # update median <= 2x a textbook numpy LSTM step (no overhead)
MAX_UPDATE_P99_US = 200.0  # update p99 < 200 µs, a fifth of the tick's 1 ms budget
MAX_RMSE_TO_CONSTANT = 0.7  # held-out RMSE of the LSTM / the constant baseline's, overall and per class
MAX_RMSE_TO_LOADSHARE = 0.8  # held-out RMSE of the LSTM / the loadshare baseline's, overall and per class

# bench_release_bound and the forecaster: release-time error median on held-out pairs.
MAX_RELEASE_ERROR_MS = 25.0

# bench_fidelity: the default plant step against the 0.5 ms reference.
SLIP_TOL_MM = 0.3  # max_slip_mm may differ by this much between the steps
RELEASE_TOL_MS = 25.0  # release_duration_ms may differ by this much

# bench_policies: what the plant tells apart.
JERK_RATIO = 3.0  # threshold vs the default policy: baton jerk peak at least this many times larger
PULL_RATIO = 3.0  # hold vs the default policy: taker pull peak at least this many times larger

# bench_robustness: the robustness campaign, among its feasible runs.
MAX_LOST = 0  # runs dropped, yanked or sunk: the baton lost, to the floor or through a hand

# bench_lcm: the memq:// lock-step handover against the in-process one (metric -> allowed |LCM - in process|,
# in the metric's units: event times within one 120 Hz control tick), then two processes over UDP multicast.
LCM_AGREEMENT_TOLERANCES = {
    "release_start_s": 1.0 / 120.0,
    "first_taker_contact_s": 1.0 / 120.0,
    "last_giver_contact_s": 1.0 / 120.0,
    "transfer_time_ms": 1e3 / 120.0,
    "max_slip_mm": 0.05,
    "min_no_slip_margin_n": 0.2,
}
MAX_LATENCY_P99_US = 2000.0  # wrench message in to the command that used it out
MAX_DEADLINE_MISSES = 0

# bench_data: the README's 1040 synthetic handovers on the 2-core development machine.
MAX_SYNTH_S = 20.0  # write_synthetic of the default `gripmpc data synth` set
MAX_READ_ALL_S = 8.0  # load_handovers of all of it (both settings)
MAX_INFO_S = 5.0  # `gripmpc data info` (setting 1, with the summary)

# bench_training: the paper's recipe (100 epochs on ~1200 synthetic training handovers, 2 threads).
MAX_TRAIN_TIME_S = 150.0  # i.e. 1.5 s per epoch; a shorter run checks the same rate
RECIPE_EPOCHS = 100

# bench_soak: one worker process, many runs.
MAX_RSS_SLOPE_MB_PER_RUN = 0.1
MAX_TIME_GROWTH_PERCENT_PER_1000 = 10.0
MAX_OBJECT_SLOPE_PER_RUN = 1.0  # Python objects the collector tracks, left behind per run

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
