"""Grip MPC solve time over closed loops: GripMPC (DAQP and OSQP) vs cvxpy (+ OSQP, + Clarabel) vs Drake.

Each problem family is one closed loop of ``--ticks`` ticks (after ``--warmup`` untimed ones), run
``--repeats`` times with fresh solvers; GripMPC with ``solver='daqp'`` drives the loop (the actuator
model in numpy applies its first command) and the very same QPs (same state, last command, reference and
no-slip floor, tick by tick in order) are then also solved, one solver after the other, by

- GripMPC with ``solver='osqp'`` (the sparse QP, its own OSQP workspace, shifted warm start);
- cvxpy + OSQP: the problem written once with cvxpy Parameters (DPP), compiled once, warm-started;
- cvxpy + Clarabel (interior point, gaps and feasibility to 1e-10): the reference solution the plans are
  compared with;
- Drake MathematicalProgram + OsqpSolver, rebuilt every tick (Drake's OSQP starts cold each solve).

The OSQP solvers run at eps_abs = eps_rel = 1e-5, no polishing. The QP is GripMPC's documented problem:
track max(reference, floor + CUSHION) with the rate penalty, 0 <= u <= grip_max, |Δu| <= rate dt - margin,
and grip >= floor + margin at every step (the grip condensed through python-control's actuator model).
Agreement: the largest difference of any command of a plan from cvxpy + Clarabel's (ticks whose plan is
'optimal'; a 'saturated' tick relaxes its own bounds, which the baselines do not know).

Families (N = 70 at 120 Hz unless named):

    nominal            a swelling grip reference and a load the taker unloads and loads again (300 N/s)
    binding rate       the hand-over: grip_rate_max 24 N/s, μ 0.6, s 1.2; a 10 N hold falls (half cosine,
                       peak 31 N/s) over 0.5 s while the 4.9 N load is handed over in 0.6 s (half cosine)
    binding floor      the reference 2 N below a floor that follows a forecast load (N, 3) swelling 0.6-1.0
                       of 7.85 N: the floor rows bind over most of the horizon
    saturation         the baton (7.85 N) appears while the gripper is open, is put down, and once weighs
                       more than grip_max holds: 'saturated' ticks, then the floor binding while rising
    short horizon      nominal with N = 20
    1 kHz              nominal with N = 70 at 1 ms (the 120 Hz reference resampled)

    python benchmarks/bench_mpc.py                      # table on stdout (no cvxpy column without cvxpy)
    python benchmarks/bench_mpc.py --json out/bench_mpc.json
    python benchmarks/bench_mpc.py --ticks 100 --repeats 1 --skip-drake
    python benchmarks/bench_mpc.py --check              # exit 1 when a target is missed

Targets, for GripMPC with DAQP in every family: solve median <= 120 µs and p99 <= 1 ms (wall clock,
pooled over the repeats), >= 30x faster than cvxpy + OSQP (medians, same run), every command of every
'optimal' plan within 1e-4 N of cvxpy + Clarabel's. The OSQP rows are printed beside it for comparison.
"""

import dataclasses as dc
import logging
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a checkout without installing

from machine import BenchRun, bench_parser, machine_line  # noqa: E402  (benchmarks/machine.py, beside this script)
from targets import (  # noqa: E402  (benchmarks/targets.py)
    MAX_PLAN_DIFF_N,
    MAX_SOLVE_MEDIAN_US,
    MAX_SOLVE_P99_US,
    MIN_CVXPY_SLOWDOWN,
    Target,
)

from gripmpc.control import GripMPC, GripMPCConfig  # noqa: E402
from gripmpc.control.mpc import CUSHION  # noqa: E402

EPS = 1e-5
OURS, OURS_OSQP = "GripMPC (DAQP, condensed, active set)", "GripMPC (OSQP workspace, shifted warm start)"
CVXPY_OSQP, CVXPY_CLARABEL = "cvxpy + OSQP (DPP, compiled once)", "cvxpy + Clarabel (DPP, reference)"
BINDING_RATE = {"grip_rate_max": 24.0, "mu": 0.6, "safety_factor": 1.2}


def half_cosine(t, start: float, length: float):
    """1 before ``start``, 0 after ``start + length`` [s], a half cosine between (peak slope π / 2 length)."""
    return 0.5 * (1.0 + np.cos(np.pi * np.clip((np.asarray(t) - start) / length, 0.0, 1.0)))


def nominal(t: float, horizon: int, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Grip reference (horizon,) [N] and measured load (3,) [N] in G at time t [s].

    The reference is the 120 Hz forecast shape (a slow swell and release), resampled to dt for other rates.
    """
    steps_120 = np.arange(1, 71) / 120.0
    forecast = (
        11.0
        + 4.0 * np.sin(2 * np.pi * 0.7 * (t + steps_120))
        - 3.0 * np.sin(2 * np.pi * 0.23 * (t + steps_120))
    )
    times = (np.arange(horizon) + 1) * dt
    reference = np.interp(times, steps_120, forecast)  # holds the last value beyond the forecast
    unloaded = 0.35 * (1.0 + np.sin(2 * np.pi * 0.4 * t))  # the taker's share, 0..70 %
    load = np.array([0.4 * np.sin(2 * np.pi * 0.9 * t), 0.2, 7.848 * (1.0 - unloaded)])
    return reference, load


def hand_over(t: float, horizon: int, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """The binding-rate case: a 10 N hold falling over 0.5 s, the 4.9 N load handed over in 0.6 s (t >= 0)."""
    times = t + (np.arange(horizon) + 1) * dt
    return 10.0 * half_cosine(times, 0.0, 0.5), np.array([0.0, 0.0, 4.9 * half_cosine(t, 0.0, 0.6)])


def floor_bound(t: float, horizon: int, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """A 2 N reference below the floor of a forecast load (horizon, 3) swelling from 60 to 100 % of 7.85 N."""
    times = t + (np.arange(horizon) + 1) * dt
    share = 0.8 + 0.2 * np.sin(2 * np.pi * 0.8 * times)
    load = np.stack([0.3 * np.sin(2 * np.pi * 0.5 * times), np.zeros(horizon), 7.848 * share], axis=1)
    return np.full(horizon, 2.0) + 0.5 * np.sin(2 * np.pi * 0.3 * times), load


def saturation(t: float, horizon: int, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """The baton appears while the gripper is open (t 0.05 s), is put down (0.8 s), picked up again (1.0 s)
    and weighs 60 N for 50 ms (1.3 s): more than grip_max holds."""
    period = (t % 1.6) if t >= 0 else t
    held = (0.05 <= period < 0.8) or period >= 1.0
    weight = 60.0 if 1.3 <= period < 1.35 else 7.848
    return np.full(horizon, 3.0), np.array([0.2, 0.0, weight if held else 0.0])


@dc.dataclass(frozen=True)
class Family:
    """One closed loop: inputs at time t, N, dt [s], MPC settings, first time [s] and first command [N]."""

    label: str
    inputs: Callable[[float, int, float], tuple[np.ndarray, np.ndarray]]
    horizon: int = 70
    dt: float = 1 / 120
    settings: dict = dc.field(default_factory=dict)
    t0: float = 0.0
    start: float = 11.0


FAMILIES = (
    Family("nominal", nominal),
    Family("binding rate", hand_over, settings=BINDING_RATE, t0=-0.25, start=10.0),
    Family("binding floor", floor_bound, start=12.0),
    Family("saturation", saturation, t0=-0.2, start=0.0),
    Family("short horizon", nominal, horizon=20),
    Family("1 kHz", nominal, dt=1e-3),
)


class CondensedQP:
    """GripMPC's QP in condensed form (grip = free + Γ u), from the MPC's python-control actuator."""

    def __init__(self, mpc: GripMPC):
        cfg = mpc.config
        n = cfg.horizon
        a = np.asarray(mpc.actuator.A, float)
        b = np.asarray(mpc.actuator.B, float)[:, 0]
        c = np.asarray(mpc.actuator.C, float)[0]
        d = float(np.asarray(mpc.actuator.D, float)[0, 0])
        markov, phi, power = [], np.zeros((n, a.shape[0])), np.eye(a.shape[0])
        for k in range(n):
            markov.append(c @ power @ b)
            power = a @ power
            phi[k] = c @ power
        gamma = np.zeros((n, n))
        for k in range(n):
            gamma[k, : k + 1] = markov[k::-1]
            gamma[k, k] += d
        self.n, self.phi, self.gamma = n, phi, gamma
        self.diff = np.eye(n) - np.eye(n, k=-1)
        self.w_track, self.w_rate = cfg.w_track, cfg.w_rate
        self.grip_max = cfg.grip_max
        self.rate = cfg.grip_rate_max * cfg.dt - cfg.margin
        self.margin = cfg.margin

    def tick_data(self, x0, reference, floor):
        free = self.phi @ x0
        tracked = np.maximum(reference, floor + CUSHION)
        return free, tracked

    def cost(self, u, x0, reference, floor, u_prev):
        free, tracked = self.tick_data(x0, reference, floor)
        rate = np.diff(np.concatenate([[u_prev], u]))
        return self.w_track * np.sum((free + self.gamma @ u - tracked) ** 2) + self.w_rate * np.sum(rate**2)


def _cvxpy_installed() -> bool:
    try:
        import cvxpy  # noqa: F401
    except ImportError:
        return False
    return True


class Cvxpy:
    """The condensed QP written once in cvxpy with Parameters (DPP), compiled once, re-solved each tick."""

    def __init__(self, qp: CondensedQP, solver: str):
        import cvxpy as cp

        self.cp, self.qp = cp, qp
        self.name = CVXPY_OSQP if solver == "OSQP" else CVXPY_CLARABEL
        if solver == "OSQP":
            self.options = {"eps_abs": EPS, "eps_rel": EPS, "max_iter": 4000, "polishing": False}
        else:
            self.options = {"tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10}
        self.solver = getattr(cp, solver)
        n = qp.n
        self.u = cp.Variable(n)
        self.free = cp.Parameter(n)
        self.tracked = cp.Parameter(n)
        self.floor = cp.Parameter(n)
        self.prev = cp.Parameter()
        rate_terms = cp.hstack([self.u[0] - self.prev, qp.diff[1:] @ self.u])
        objective = qp.w_track * cp.sum_squares(qp.gamma @ self.u + self.free - self.tracked)
        objective += qp.w_rate * cp.sum_squares(rate_terms)
        constraints = [
            self.u >= 0,
            self.u <= qp.grip_max,
            cp.abs(rate_terms) <= qp.rate,
            qp.gamma @ self.u + self.free >= self.floor + qp.margin,
        ]
        self.problem = cp.Problem(cp.Minimize(objective), constraints)
        assert self.problem.is_dpp()

    def solve(self, x0, reference, floor, u_prev):
        free, tracked = self.qp.tick_data(x0, reference, floor)
        start, start_cpu = time.perf_counter(), time.thread_time()
        self.free.value, self.tracked.value, self.floor.value, self.prev.value = free, tracked, floor, u_prev
        self.problem.solve(solver=self.solver, warm_start=True, **self.options)
        elapsed, cpu = time.perf_counter() - start, time.thread_time() - start_cpu
        if self.u.value is None:
            return np.full(self.qp.n, np.nan), elapsed, cpu
        return np.asarray(self.u.value, float), elapsed, cpu


class DrakeOsqp:
    name = "Drake MathematicalProgram + OsqpSolver (rebuilt)"

    def __init__(self, qp: CondensedQP):
        from pydrake.solvers import MathematicalProgram, OsqpSolver, SolverOptions

        self.qp, self.program = qp, MathematicalProgram
        self.solver = OsqpSolver()
        self.options = SolverOptions()
        for key, value in (("eps_abs", EPS), ("eps_rel", EPS), ("polishing", 0), ("max_iter", 4000)):
            self.options.SetOption(OsqpSolver.id(), key, value)
        self.hessian = 2 * (qp.w_track * qp.gamma.T @ qp.gamma + qp.w_rate * qp.diff.T @ qp.diff)

    def solve(self, x0, reference, floor, u_prev):
        qp = self.qp
        free, tracked = qp.tick_data(x0, reference, floor)
        start, start_cpu = time.perf_counter(), time.thread_time()
        prog = self.program()
        u = prog.NewContinuousVariables(qp.n, "u")
        prev = np.zeros(qp.n)
        prev[0] = u_prev
        linear = 2 * (qp.w_track * qp.gamma.T @ (free - tracked) - qp.w_rate * qp.diff.T @ prev)
        prog.AddQuadraticCost(self.hessian, linear, u, is_convex=True)
        prog.AddBoundingBoxConstraint(0.0, qp.grip_max, u)
        prog.AddLinearConstraint(qp.diff, prev - qp.rate, prev + qp.rate, u)
        prog.AddLinearConstraint(qp.gamma, floor + qp.margin - free, np.full(qp.n, np.inf), u)
        result = self.solver.Solve(prog, None, self.options)
        elapsed, cpu = time.perf_counter() - start, time.thread_time() - start_cpu
        if not result.is_success():
            return np.full(qp.n, np.nan), elapsed, cpu
        return np.asarray(result.GetSolution(u), float), elapsed, cpu


def run_case(family: Family, ticks: int, warmup: int, repeats: int, baselines: list[str]) -> dict:
    """Closed loops of one family: per-solver tick times, GripMPC iterations and statuses, agreements.

    Each repeat first runs the closed loop with GripMPC (DAQP) and records every tick's QP data, then lets
    each other solver solve the recorded ticks in order, one solver at a time: every solver is timed with
    its own data in the caches (interleaved, each would be timed cold after the others' solves).
    """
    cfg = GripMPCConfig(horizon=family.horizon, dt=family.dt, **family.settings)
    times: dict[str, list[float]] = {}
    cpu_times: dict[str, list[float]] = {}  # thread CPU time of each solve [s]
    iterations: dict[str, list[int]] = {OURS: [], OURS_OSQP: []}
    diffs: dict[str, list[float]] = {}
    statuses: list[str] = []
    for _ in range(repeats):
        ours, ours_osqp = GripMPC(dc.replace(cfg, solver="daqp")), GripMPC(cfg)
        qp = CondensedQP(ours)
        others = [Cvxpy(qp, "OSQP"), Cvxpy(qp, "CLARABEL")] if "cvxpy" in baselines else []
        if "drake" in baselines:
            others.append(DrakeOsqp(qp))
        a, b = np.asarray(ours.actuator.A, float), np.asarray(ours.actuator.B, float)[:, 0]
        x, u_prev = ours.steady_state(family.start), family.start
        recorded, commands = [], {}  # (reference, load, state, last command, floor) per tick; plans by solver
        for tick in range(ticks + warmup):
            reference, load = family.inputs(family.t0 + tick * family.dt, family.horizon, family.dt)
            c0 = time.thread_time()
            plan = ours.solve(reference, load, x, last_command=u_prev)
            cpu = time.thread_time() - c0
            recorded.append((reference, load, x, u_prev, plan.no_slip_floor))
            if tick >= warmup:
                statuses.append(plan.status)
                times.setdefault(OURS, []).append(plan.solve_time_s)
                cpu_times.setdefault(OURS, []).append(cpu)
                iterations[OURS].append(plan.iterations)
                commands.setdefault(OURS, []).append(plan.command)
            u_prev = float(plan.command[0])
            x = a @ x + b * u_prev
        for tick, (reference, load, x, u_prev, _) in enumerate(recorded):
            c0 = time.thread_time()
            plan = ours_osqp.solve(reference, load, x, last_command=u_prev)
            cpu = time.thread_time() - c0
            if tick >= warmup:
                times.setdefault(OURS_OSQP, []).append(plan.solve_time_s)
                cpu_times.setdefault(OURS_OSQP, []).append(cpu)
                iterations[OURS_OSQP].append(plan.iterations)
                commands.setdefault(OURS_OSQP, []).append(plan.command)
        for other in others:
            for tick, (reference, _, x, u_prev, floor) in enumerate(recorded):
                command, elapsed, cpu = other.solve(x, reference, floor, u_prev)
                if tick >= warmup:
                    times.setdefault(other.name, []).append(elapsed)
                    cpu_times.setdefault(other.name, []).append(cpu)
                    commands.setdefault(other.name, []).append(command)
        if CVXPY_CLARABEL in commands:
            optimal = [k for k, s in enumerate(statuses[-ticks:]) if s == "optimal"]
            for name in (OURS, OURS_OSQP, CVXPY_OSQP):
                for k in optimal:
                    gap = float(np.max(np.abs(commands[name][k] - commands[CVXPY_CLARABEL][k])))
                    diffs.setdefault(name, []).append(gap)
    fastest, fastest_cpu = float(np.median(times[OURS])), float(np.median(cpu_times[OURS]))
    rows = []
    for name, values in times.items():
        values = np.asarray(values)
        row = {
            "method": name,
            "median_us": float(np.median(values) * 1e6),
            "p99_us": float(np.percentile(values, 99) * 1e6),
            "ratio_median": float(np.median(values) / fastest),
        }
        row["cpu_median_us"] = float(np.median(cpu_times[name]) * 1e6)
        row["cpu_p99_us"] = float(np.percentile(cpu_times[name], 99) * 1e6)
        row["ratio_cpu_median"] = float(np.median(cpu_times[name]) / fastest_cpu)
        if name in iterations:
            row["iterations_median"] = float(np.median(iterations[name]))
            row["iterations_max"] = int(np.max(iterations[name]))
        if diffs.get(name):
            row["max_plan_diff_n"] = float(np.max(diffs[name]))
        rows.append(row)
    return {
        "case": family.label,
        "horizon": family.horizon,
        "dt": family.dt,
        "settings": family.settings,
        "ticks": ticks,
        "repeats": repeats,
        "compared_ticks": len(diffs.get(OURS, [])),
        "gripmpc_status_counts": {s: statuses.count(s) for s in sorted(set(statuses))},
        "rows": rows,
    }


def print_case(case: dict) -> None:
    settings = ", ".join(f"{k} {v:g}" for k, v in case["settings"].items())
    print(
        f"\n{case['case']}: N = {case['horizon']}, dt = {case['dt'] * 1e3:.3f} ms"
        f"{', ' + settings if settings else ''}; {case['ticks']} ticks x {case['repeats']}; "
        f"statuses {case['gripmpc_status_counts']}, {case['compared_ticks']} optimal ticks compared"
    )
    print(
        f"{'method':<46}{'median µs':>10}{'p99 µs':>8}{'CPU med':>8}{'CPU p99':>8}{'× DAQP':>7}"
        f"{'× CPU':>7}{'iter med':>9}{'iter max':>9}{'max |Δu| N':>11}"
    )
    for row in case["rows"]:
        du = f"{row['max_plan_diff_n']:.1e}" if "max_plan_diff_n" in row else "-"
        med = f"{row['iterations_median']:.0f}" if "iterations_median" in row else "-"
        top = f"{row['iterations_max']}" if "iterations_max" in row else "-"
        print(
            f"{row['method']:<46}{row['median_us']:10.0f}{row['p99_us']:8.0f}{row['cpu_median_us']:8.0f}"
            f"{row['cpu_p99_us']:8.0f}{row['ratio_median']:7.1f}{row['ratio_cpu_median']:7.1f}{med:>9}{top:>9}"
            f"{du:>11}"
        )


def case_targets(cases: list[dict]) -> list[Target]:
    """The targets of the families' figures (see the module docstring), on GripMPC with DAQP."""
    targets = []
    for case in cases:
        rows = {row["method"]: row for row in case["rows"]}
        ours, label = rows[OURS], case["case"]
        targets.append(Target(f"{label}: median", ours["median_us"], "<=", MAX_SOLVE_MEDIAN_US, "µs"))
        targets.append(Target(f"{label}: p99", ours["p99_us"], "<=", MAX_SOLVE_P99_US, "µs"))
        if CVXPY_OSQP in rows:
            slower = rows[CVXPY_OSQP]["ratio_median"]
            targets.append(Target(f"{label}: cvxpy + OSQP slowdown", slower, ">=", MIN_CVXPY_SLOWDOWN, "x"))
            diff = ours.get("max_plan_diff_n", float("nan"))
            targets.append(Target(f"{label}: plans vs cvxpy + Clarabel", diff, "<=", MAX_PLAN_DIFF_N, "N"))
    return targets


def main(argv: list[str] | None = None) -> int:
    parser = bench_parser(__doc__)
    parser.add_argument(
        "--ticks", type=int, default=200, help="timed closed-loop ticks per family and repeat (default 200)"
    )
    parser.add_argument("--warmup", type=int, default=20, help="untimed ticks before them (default 20)")
    parser.add_argument("--repeats", type=int, default=3, help="closed loops per family (default 3)")
    parser.add_argument(
        "--families", default=",".join(f.label for f in FAMILIES), help="comma-separated subset to run"
    )
    parser.add_argument("--skip-cvxpy", action="store_true", help="leave out the cvxpy baselines")
    parser.add_argument("--skip-drake", action="store_true", help="leave out the Drake baseline")
    args = parser.parse_args(argv)
    logging.getLogger("gripmpc").setLevel(logging.ERROR)  # saturated ticks are expected here, not news
    baselines = [name for name, skip in (("cvxpy", args.skip_cvxpy), ("drake", args.skip_drake)) if not skip]
    chosen = [f for f in FAMILIES if f.label in args.families.split(",")]
    run = BenchRun(args, argv)
    print(
        f"# OSQP at eps_abs = eps_rel = {EPS:g}, no polishing; wall clock per tick pooled over repeats (CPU:"
        " thread CPU time of each solve, what other load on the machine adds to wall time left out)"
    )
    if "cvxpy" in baselines and not _cvxpy_installed():
        print('# cvxpy is not installed: its column is left out (pip install -e ".[bench]" adds it)')
        baselines.remove("cvxpy")
    cases = []
    for family in chosen:
        case = run_case(family, args.ticks, args.warmup, args.repeats, baselines)
        print_case(case)
        cases.append(case)
        sys.stdout.flush()
    footer = machine_line()
    print(f"\n{footer}")
    targets = case_targets(cases)
    return run.finish({"machine_after": footer, "eps": EPS, "cases": cases}, targets)


if __name__ == "__main__":
    raise SystemExit(main())
