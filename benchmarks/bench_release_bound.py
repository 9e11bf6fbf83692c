"""How well can ANY forecaster that reads only the wrench time the giver's release on the synthetic data?

The release-time error of ``gripmpc evaluate`` (release = first horizon step with giver grip < 1 N) depends
on two traits of the synthetic giver that the interaction wrench never shows (``gripmpc.data.synthetic``):
its anticipation (how far its release leads the load share, 20-140 ms per participant, +-20 ms per trial; the
start of a human giver's release is anticipatory, vision driven: Mason & MacKenzie 2005) and the load share
at which its grip reaches zero (0.55-0.8 per participant, +-0.04 per trial). The wrench follows the share
the taker has taken, the motion and the pushes; the giver's grip enters no wrench channel.

This script computes the error of an oracle that knows everything else about each held-out handover
exactly (its every other parameter, the recording's noise and offsets, the time of the window's end on the
share's timeline) and forecasts, for each window, the median release step over the giver traits the
generator could have drawn (``--draws`` from their priors, kept only where the window's end lies inside the
evaluation's t_e range of that draw's crossing, as the windows are drawn). That is the best any
wrench-only forecaster of these windows can do under the absolute-error median, so its figure is a lower
bound on the LSTM's.

Handovers: the held-out pairs (``--test-pairs``, default 12 and 13) of the shipped checkpoint's data
(``gripmpc data synth DIR --per-set 6 --masses 0.8 1.0 1.2 1.4 1.6 1.8 2.0 --seed 0``), regenerated here
in memory; ``--windows`` per handover with t_e uniform over whole samples in [``--te-min``, ``--te-max``]
ms (the extended recipe's [-250, +300]) and t_o in [``--to-min``, ``--to-max``] ms, as ``gripmpc evaluate``
draws them. Every random number is drawn in the main process, in order; ``--workers N`` renders N
handovers' draws at once in worker processes (the figures are the same).

    python benchmarks/bench_release_bound.py [--draws 200] [--windows 5] [--workers 2] [--json OUT] [--check]

``--check`` exits 1 when even the oracle misses the forecaster's target (release-time error median <=
25 ms): then no wrench-only forecaster can meet it on these handovers.
"""

from __future__ import annotations

import copy
import dataclasses as dc
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from machine import BenchRun, bench_parser, parallel_map  # noqa: E402  (benchmarks/machine.py, beside this script)
from targets import MAX_RELEASE_ERROR_MS, Target  # noqa: E402  (benchmarks/targets.py)

from gripmpc.data import synthetic as syn  # noqa: E402
from gripmpc.data.crossing import crossing_position  # noqa: E402
from gripmpc.data.rpl import GIVER_FILE, TAKER_FILE  # noqa: E402
from gripmpc.models.evaluation import GRIP_RELEASE_N, release_steps  # noqa: E402
from gripmpc.progress import Progress  # noqa: E402

HORIZON = 70  # forecast steps (583 ms at 120 Hz)


@dc.dataclass
class Recording:
    """One regenerated handover: its trial, the random state its rendering starts from, and its truth."""

    trial: object  # gripmpc.data.synthetic._Trial
    state: dict  # the bit generator's state before _render
    tau_zero: float  # the share's timeline [s] at the recording's grip crossing (t = 0)
    grip: np.ndarray  # (rows,) recorded giver grip [N]
    tau: np.ndarray  # (rows,) the share's timeline [s] of each row


def _render_giver(config, trial, state: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(tau, giver grip, taker grip) of ``trial`` rendered from ``state`` (the same noise for any trial)."""
    rng = np.random.default_rng()
    rng.bit_generator.state = state
    shift = np.random.default_rng()
    shift.bit_generator.state = state
    tables = syn._render(config, copy.deepcopy(trial), rng)
    tau = (
        syn._crossing_time(trial) + (np.arange(syn._ROWS) - syn._CROSSING_ROW + shift.uniform(-1, 1)) / 120.0
    )
    return tau, -tables[GIVER_FILE][:, 2], -tables[TAKER_FILE][:, 2]


def regenerate(config, pair: int, set_number: int, reverse: bool, index: int, mass_kg) -> Recording:
    """The handover ``synthesize_handover`` writes for these arguments, with what the oracle needs."""
    trial, rng = syn.draw_handover_trial(config, pair, set_number, reverse, index, mass_kg)
    state = copy.deepcopy(rng.bit_generator.state)
    tau, grip_giver, grip_taker = _render_giver(config, trial, state)
    p = crossing_position(grip_giver, grip_taker)
    tau_zero = float(np.interp(p, np.arange(tau.size), tau))
    return Recording(trial, state, tau_zero, grip_giver, tau)


def prior_traits(config, trial, rng) -> tuple[float, float]:
    """One draw of the giver traits the wrench does not show, (anticipation [s], release share), from the
    generator's priors: a participant's trait plus the per-trial spread (``synthetic._draw_trial``)."""
    anticipation = syn._uniform(rng, config.anticipation) + 0.02 * float(rng.standard_normal())
    share = syn._uniform(rng, config.release_share) + 0.04 * float(rng.standard_normal())
    return min(anticipation, -trial.touch - config.reaction), float(np.clip(share, 0.4, 0.95))


def draw_traits(config, trial, draws: int, rng, traits=prior_traits) -> list[tuple[float, float]]:
    """``draws`` giver traits ``traits(config, trial, rng)`` for one handover, drawn in order from ``rng``."""
    return [traits(config, trial, rng) for _ in range(draws)]


def release_steps_under(config, rec: Recording, tau_e, tau_o, drawn, te_range, to_range) -> np.ndarray:
    """(len(drawn), W) release steps of windows from ``tau_o`` to ``tau_e`` [s] on the share's timeline under
    each of the giver traits ``drawn`` ((anticipation [s], release share) pairs); NaN for a draw under which a
    window's ends do not both lie in their ranges [s] relative to that draw's crossing (it could not have
    given that window), unless no draw could (rare: then every draw counts)."""
    steps = np.full((len(drawn), tau_e.size), np.nan)
    inside = np.zeros((len(drawn), tau_e.size), dtype=bool)
    for d, (anticipation, release_share) in enumerate(drawn):
        trial = copy.deepcopy(rec.trial)
        trial.anticipation, trial.release_share = anticipation, release_share
        try:
            tau, grip_giver, grip_taker = _render_giver(config, trial, rec.state)
        except ValueError:  # the grips of this draw never cross: the generator would not have written it
            continue
        p = crossing_position(grip_giver, grip_taker)
        if p is None:
            continue
        tau_zero = float(np.interp(p, np.arange(tau.size), tau))
        t_e, t_o = tau_e - tau_zero, tau_o - tau_zero
        inside[d] = (
            (t_e >= te_range[0] - 1e-9)
            & (t_e <= te_range[1] + 1e-9)
            & (t_o >= to_range[0] - 1e-9)
            & (t_o <= to_range[1] + 1e-9)
        )
        horizon = tau_e[:, None] + np.arange(HORIZON)[None, :] / 120.0
        steps[d] = release_steps(np.interp(horizon, tau, grip_giver))
    possible = inside.any(axis=0)
    return np.where(possible[None, :], np.where(inside, steps, np.nan), steps)


def posterior_release_steps(
    config, rec: Recording, tau_e, tau_o, draws: int, te_range, to_range, rng, traits=prior_traits
) -> np.ndarray:
    """(draws, W) :func:`release_steps_under` ``draws`` giver traits drawn from ``rng`` by ``traits``."""
    drawn = draw_traits(config, rec.trial, draws, rng, traits)
    return release_steps_under(config, rec, tau_e, tau_o, drawn, te_range, to_range)


def oracle_release_steps(*args, **kwargs) -> np.ndarray:
    """(W,) the point oracle: the median of :func:`posterior_release_steps` (same arguments) per window."""
    return np.nanmedian(posterior_release_steps(*args, **kwargs), axis=0)


@dc.dataclass(frozen=True)
class HandoverJob:
    """One held-out handover's share of the work, its random numbers already drawn.

    Attributes:
        config: the synthetic data's config.
        handover: (pair, set, reverse, index, mass [kg]) as :func:`regenerate` takes them.
        e, o: (W,) the windows' ends and starts [samples] relative to the recording's crossing.
        drawn: the giver traits drawn for it (:func:`draw_traits`).
        te_range, to_range: the ranges [s] of the windows' ends and starts relative to a crossing.
    """

    config: object
    handover: tuple
    e: np.ndarray
    o: np.ndarray
    drawn: list
    te_range: tuple[float, float]
    to_range: tuple[float, float]


def score_handover(job: HandoverJob) -> tuple[float, np.ndarray, np.ndarray]:
    """(mass [kg], (W,) actual release steps, (draws, W) release steps under the drawn traits) of one
    handover's windows."""
    rec = regenerate(job.config, *job.handover)
    tau_e, tau_o = rec.tau_zero + job.e / 120.0, rec.tau_zero + job.o / 120.0
    horizon = tau_e[:, None] + np.arange(HORIZON)[None, :] / 120.0
    actual = release_steps(np.interp(horizon, rec.tau, rec.grip))
    posterior = release_steps_under(job.config, rec, tau_e, tau_o, job.drawn, job.te_range, job.to_range)
    return rec.trial.mass, actual, posterior


def coverage_bound_steps(posterior: np.ndarray, horizon: int = HORIZON) -> tuple[int, list[float]]:
    """The smallest error d [steps] that any forecaster with the oracle's knowledge can keep half of the
    scored windows within, and the best expected share of windows within d for d = 0, 1, ...

    A window is scored when its actual release lies in the horizon, so each window's draws are those
    (``posterior`` (draws, W), NaN = not possible) with a release step < ``horizon``. On a window, no
    forecast is within d of the truth with a larger probability than the densest interval of 2 d + 1 steps
    of those draws holds; so the share of windows within d has an expected value at most the mean of those
    densest intervals, and a median error of d needs that mean to reach one half.
    """
    scored = np.where(posterior < horizon, posterior, np.nan)
    valid = np.isfinite(scored)
    keep = valid.any(axis=0)
    scored, valid = scored[:, keep], valid[:, keep]
    n = valid.sum(axis=0)
    centres = np.arange(horizon)
    shares = []
    for d in range(horizon):
        near = np.abs(scored[:, :, None] - centres[None, None, :]) <= d  # NaN compares False
        shares.append(float(np.mean(near.sum(axis=0).max(axis=1) / n)))
        if shares[-1] >= 0.5:
            return d, shares
    return horizon, shares


def main(argv: list[str] | None = None) -> int:
    parser = bench_parser(__doc__)
    parser.add_argument(
        "--draws", type=int, default=200, help="giver traits drawn per handover (default 200)"
    )
    parser.add_argument("--windows", type=int, default=5, help="windows per handover (default 5)")
    parser.add_argument("--test-pairs", default="12,13", help="held-out pairs (default 12,13)")
    parser.add_argument("--te-min", type=float, default=-250.0, help="t_e range start [ms] (default -250)")
    parser.add_argument("--te-max", type=float, default=300.0, help="t_e range end [ms] (default +300)")
    parser.add_argument("--to-min", type=float, default=-1250.0, help="t_o range start [ms] (default -1250)")
    parser.add_argument("--to-max", type=float, default=-260.0, help="t_o range end [ms] (default -260)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the windows and draws (default 0)")
    parser.add_argument("--workers", type=int, default=1, help="worker processes (default 1)")
    args = parser.parse_args(argv)
    pairs = {int(p) for p in args.test_pairs.split(",")}
    config = syn.SynthConfig(per_set=6, masses=(0.8, 1.0, 1.2, 1.4, 1.6, 1.8, 2.0), seed=0)
    layout = [row for row in syn._layout(config) if row[0] in pairs]
    handovers = [(p, s, rev, i, m) for p, _, _, s, rev, _, m in layout for i in range(config.per_set)]
    rng = np.random.default_rng(args.seed)
    e_min, e_max = math.ceil(args.te_min * 0.12 - 1e-9), math.floor(args.te_max * 0.12 + 1e-9)
    o_min, o_max = math.ceil(args.to_min * 0.12 - 1e-9), math.floor(args.to_max * 0.12 + 1e-9)
    te_range, to_range = (e_min / 120.0, e_max / 120.0), (o_min / 120.0, o_max / 120.0)
    run = BenchRun(args, argv)
    # Every random number is drawn here, in the order of the handovers (the figures do not depend on
    # --workers); the renders under the drawn traits, most of the work, run in the workers.
    jobs = [
        HandoverJob(
            config,
            handover,
            rng.integers(e_min, e_max + 1, size=args.windows),
            rng.integers(o_min, o_max + 1, size=args.windows),
            draw_traits(config, syn.draw_handover_trial(config, *handover)[0], args.draws, rng),
            te_range,
            to_range,
        )
        for handover in handovers
    ]
    errors, posteriors, masses = [], [], []
    start = time.perf_counter()
    bar = Progress(len(jobs), "bound", "handover")
    for mass, actual, posterior in parallel_map(score_handover, jobs, args.workers):
        used = actual < HORIZON
        point = np.rint(np.nanmedian(posterior, axis=0))
        errors.extend((np.abs(point[used] - actual[used]) * 1000.0 / 120.0).tolist())
        posteriors.append(posterior[:, used])
        masses.extend([mass] * int(used.sum()))
        bar.update(postfix=f"point oracle median so far {np.median(errors):.1f} ms" if errors else "")
    bar.close()
    errors, masses = np.array(errors), np.array(masses)
    posterior = np.concatenate(posteriors, axis=1)
    bound, shares = coverage_bound_steps(posterior)
    step_ms = 1000.0 / 120.0
    by_mass = {}
    for m in sorted(set(masses.round(1))):
        here = masses.round(1) == m
        by_mass[f"{m:.1f}"] = {
            "point_oracle_median_ms": float(np.median(errors[here])),
            "bound_ms": coverage_bound_steps(posterior[:, here])[0] * step_ms,
        }
    summary = {
        "test_pairs": sorted(pairs),
        "windows_per_handover": args.windows,
        "windows": int(errors.size),
        "bound_ms": bound * step_ms,
        "best_share_within_steps": shares,
        "point_oracle_ms": {"median": float(np.median(errors)), "p90": float(np.percentile(errors, 90))},
        "by_mass": by_mass,
        "draws": args.draws,
        "grip_release_n": GRIP_RELEASE_N,
        "wall_s": time.perf_counter() - start,
    }
    print(
        f"pairs {args.test_pairs}, {errors.size} windows whose grip falls below {GRIP_RELEASE_N:g} N in the "
        f"horizon, {args.draws} draws of the giver's hidden traits each:"
    )
    print(
        "  bound: no wrench-only forecaster keeps half of the windows within "
        f"{(bound - 1) * step_ms:.1f} ms (the best expected share within d steps, d = 0 ..: "
        + ", ".join(f"{x:.2f}" for x in shares)
        + f"); its release-time error median is at least {bound * step_ms:.1f} ms"
    )
    print(
        f"  point oracle (the median step over the draws): median {summary['point_oracle_ms']['median']:.1f} "
        f"ms, p90 {summary['point_oracle_ms']['p90']:.1f} ms"
    )
    for m, row in by_mass.items():
        point = row["point_oracle_median_ms"]
        print(f"  {m} kg: bound {row['bound_ms']:.1f} ms, point oracle {point:.1f} ms")
    # The forecaster's target can only be reached if the bound allows it.
    targets = [
        Target(
            "release-time error median that a wrench-only forecaster can reach at best",
            summary["bound_ms"],
            "<=",
            MAX_RELEASE_ERROR_MS,
            "ms",
        )
    ]
    return run.finish(summary, targets)


if __name__ == "__main__":
    sys.exit(main())
