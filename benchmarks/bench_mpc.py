"""Grip MPC solve time: gripmpc.control.GripMPC vs cvxpy + OSQP vs Drake MathematicalProgram + OsqpSolver.

One closed loop of 200 ticks (after 20 warm-up ticks) with a moving grip reference and a moving load (a
0.8 kg baton that the taker gradually unloads and loads again), parallel jaw, N = 70 at 120 Hz. GripMPC
drives the loop; at every tick the very same QP (same state, last command, reference and no-slip floor) is
also solved by

- cvxpy + OSQP: the problem written once with cvxpy Parameters (DPP), compiled once, warm-started;
- Drake MathematicalProgram + OsqpSolver, rebuilt every tick (Drake's OSQP starts cold each solve).

All three at OSQP eps_abs = eps_rel = 1e-5, no polishing. The QP is GripMPC's documented problem: track
max(reference, floor + CUSHION) with the rate penalty, 0 <= u <= grip_max, |Δu| <= rate dt - margin, and
grip >= floor + margin at every step (the grip condensed through python-control's actuator model).
Agreement: the first command and the cost of each plan, against GripMPC's.

    python benchmarks/bench_mpc.py                      # table on stdout (no cvxpy column without cvxpy)
    python benchmarks/bench_mpc.py --json out/bench_mpc.json
    python benchmarks/bench_mpc.py --ticks 100 --skip-drake
    python benchmarks/bench_mpc.py --skip-cvxpy --check     # exit 1 when a target is missed

Rows: N = 70 at 120 Hz (the controller's problem), N = 20 at 120 Hz, and N = 70 at 1 kHz (the 120 Hz
reference resampled to 1 ms).

Targets: in every case the GripMPC solve p99 fits in 1 ms and its first commands agree with every baseline's
to 1 mN; in the nominal case each baseline is slower than GripMPC (median).
"""

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a checkout without installing

from machine import machine_line  # noqa: E402  (benchmarks/machine.py, beside this script)
from targets import Target, add_check_option, check_targets  # noqa: E402  (benchmarks/targets.py)

from gripmpc.control import GripMPC, GripMPCConfig  # noqa: E402
from gripmpc.control.mpc import CUSHION  # noqa: E402

EPS = 1e-5
# The solve runs inside the 120 Hz controller tick, whose p99 must stay <= 1 ms (bench_controller_tick.py);
# at 1 kHz the whole period is 1 ms. Either way a solve p99 above 1 ms cannot meet the rate.
MAX_SOLVE_P99_US = 1000.0
# Agreement with the baselines' solutions of the same QP: within GripMPCConfig.margin (1 mN), the tightening
# that keeps OSQP's residuals inside the true limits; a larger gap means a different problem is solved.
MAX_FIRST_COMMAND_DIFF_N = 1e-3
# The reason GripMPC keeps its own OSQP workspace: each baseline is slower (median) on the nominal problem.
MIN_BASELINE_SLOWDOWN = 1.0


def scenario(t: float, horizon: int, dt: float) -> tuple[np.ndarray, np.ndarray]:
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


class CvxpyOsqp:
    name = "cvxpy + OSQP (DPP, compiled once)"

    def __init__(self, qp: CondensedQP):
        import cvxpy as cp

        self.cp, self.qp = cp, qp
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
        start = time.perf_counter()
        self.free.value, self.tracked.value, self.floor.value, self.prev.value = free, tracked, floor, u_prev
        self.problem.solve(
            solver=self.cp.OSQP, warm_start=True, eps_abs=EPS, eps_rel=EPS, max_iter=4000, polishing=False
        )
        elapsed = time.perf_counter() - start
        return np.asarray(self.u.value, float), elapsed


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
        start = time.perf_counter()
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
        elapsed = time.perf_counter() - start
        if not result.is_success():
            return np.full(qp.n, np.nan), elapsed
        return np.asarray(result.GetSolution(u), float), elapsed


def run_case(label: str, horizon: int, dt: float, ticks: int, warmup: int, baselines: list[str]) -> dict:
    cfg = GripMPCConfig(horizon=horizon, dt=dt)
    mpc = GripMPC(cfg)
    qp = CondensedQP(mpc)
    others = []
    if "cvxpy" in baselines:
        others.append(CvxpyOsqp(qp))
    if "drake" in baselines:
        others.append(DrakeOsqp(qp))
    a, b = np.asarray(mpc.actuator.A, float), np.asarray(mpc.actuator.B, float)[:, 0]
    x = mpc.steady_state(11.0)
    u_prev = 11.0
    times = {"GripMPC (osqp workspace, shifted warm start)": []}
    iterations, statuses = [], []
    agreement = {other.name: {"first_command": [], "cost_rel": []} for other in others}
    for other in others:
        times[other.name] = []
    for tick in range(ticks + warmup):
        t = tick * dt
        reference, load = scenario(t, horizon, dt)
        plan = mpc.solve(reference, load, x, last_command=u_prev)
        floor = plan.no_slip_floor
        ours_cost = qp.cost(plan.command, x, reference, floor, u_prev)
        results = [(other, *other.solve(x, reference, floor, u_prev)) for other in others]
        if tick >= warmup:
            times["GripMPC (osqp workspace, shifted warm start)"].append(plan.solve_time_s)
            iterations.append(plan.iterations)
            statuses.append(plan.status)
            for other, command, elapsed in results:
                times[other.name].append(elapsed)
                if plan.status == "optimal" and np.isfinite(command).all():
                    theirs = qp.cost(command, x, reference, floor, u_prev)
                    agreement[other.name]["first_command"].append(abs(command[0] - plan.command[0]))
                    agreement[other.name]["cost_rel"].append((ours_cost - theirs) / max(abs(theirs), 1e-9))
        u_prev = float(plan.command[0])
        x = a @ x + b * u_prev
    ours = np.asarray(times["GripMPC (osqp workspace, shifted warm start)"])
    rows = []
    for name, values in times.items():
        values = np.asarray(values)
        row = {
            "method": name,
            "median_us": float(np.median(values) * 1e6),
            "p99_us": float(np.percentile(values, 99) * 1e6),
            "ratio_median": float(np.median(values) / np.median(ours)),
        }
        if name in agreement and agreement[name]["first_command"]:
            row["max_first_command_diff_n"] = float(np.max(agreement[name]["first_command"]))
            row["median_cost_rel_diff"] = float(np.median(agreement[name]["cost_rel"]))
            row["max_abs_cost_rel_diff"] = float(np.max(np.abs(agreement[name]["cost_rel"])))
        rows.append(row)
    return {
        "case": label,
        "horizon": horizon,
        "dt": dt,
        "ticks": ticks,
        "gripmpc_iterations_median": float(np.median(iterations)),
        "gripmpc_status_counts": {s: statuses.count(s) for s in sorted(set(statuses))},
        "rows": rows,
    }


def print_case(case: dict) -> None:
    print(
        f"\n{case['case']}: N = {case['horizon']}, dt = {case['dt'] * 1e3:.3f} ms, {case['ticks']} ticks; "
        f"GripMPC iterations (median) {case['gripmpc_iterations_median']:.0f}, "
        f"statuses {case['gripmpc_status_counts']}"
    )
    print(f"{'method':<50}{'median µs':>11}{'p99 µs':>10}{'× GripMPC':>11}{'Δu0 max N':>11}{'Δcost rel':>11}")
    for row in case["rows"]:
        du = f"{row['max_first_command_diff_n']:.1e}" if "max_first_command_diff_n" in row else "-"
        dc = f"{row['median_cost_rel_diff']:+.1e}" if "median_cost_rel_diff" in row else "-"
        print(
            f"{row['method']:<50}{row['median_us']:11.0f}{row['p99_us']:10.0f}{row['ratio_median']:11.1f}"
            f"{du:>11}{dc:>11}"
        )


def case_targets(cases: list[dict]) -> list[Target]:
    """The targets of the cases' figures (see the module docstring); the first row of a case is GripMPC's."""
    targets = []
    for case in cases:
        ours, *others = case["rows"]
        targets.append(
            Target(f"{case['case']}: GripMPC solve p99", ours["p99_us"], "<=", MAX_SOLVE_P99_US, "µs")
        )
        for row in others:
            diff = row.get("max_first_command_diff_n", float("nan"))
            label = f"{case['case']}: {row['method']}"
            targets.append(Target(f"{label} first-command gap", diff, "<=", MAX_FIRST_COMMAND_DIFF_N, "N"))
            if case["case"] == "nominal":
                targets.append(
                    Target(f"{label} slowdown (median)", row["ratio_median"], ">", MIN_BASELINE_SLOWDOWN, "x")
                )
    return targets


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "--ticks", type=int, default=200, help="timed closed-loop ticks per case (default 200)"
    )
    parser.add_argument("--warmup", type=int, default=20, help="untimed ticks before them (default 20)")
    parser.add_argument("--skip-cvxpy", action="store_true", help="leave out the cvxpy baseline")
    parser.add_argument("--skip-drake", action="store_true", help="leave out the Drake baseline")
    parser.add_argument("--json", type=Path, metavar="OUT", help="also write all figures as one JSON object")
    add_check_option(parser)
    args = parser.parse_args(argv)
    baselines = [name for name, skip in (("cvxpy", args.skip_cvxpy), ("drake", args.skip_drake)) if not skip]
    header = machine_line()
    print(header)
    print(f"# tolerance eps_abs = eps_rel = {EPS:g} for every solver, no polishing; wall clock per tick")
    if "cvxpy" in baselines and not _cvxpy_installed():
        print('# cvxpy is not installed: its column is left out (pip install -e ".[bench]" adds it)')
        baselines.remove("cvxpy")
    cases = []
    for label, horizon, dt in (
        ("nominal", 70, 1 / 120),
        ("short horizon", 20, 1 / 120),
        ("1 kHz, resampled reference", 70, 1e-3),
    ):
        case = run_case(label, horizon, dt, args.ticks, args.warmup, baselines)
        print_case(case)
        cases.append(case)
        sys.stdout.flush()
    print()
    targets = case_targets(cases)
    status = check_targets(targets, check=args.check)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        figures = {"machine": header, "eps": EPS, "cases": cases, "targets": [t.as_dict() for t in targets]}
        args.json.write_text(json.dumps(figures, indent=2))
        print(f"\nwrote {args.json}")
    return status


if __name__ == "__main__":
    raise SystemExit(main())
