"""Release policies on one sampled population: benchmark.json, benchmark.md and benchmark.png.

Every policy runs the same draws (the spec's runs 0 .. N-1, seeds included) with only ``release_policy``
forced, each as a campaign of its own under ``DIR/<policy>/`` (runs.jsonl, summary.json, report.html, cases/).
benchmark.json::

    {"spec": ..., "seed": ..., "runs": N, "default_policy": "lstm",
     "policies": {name: summary.json of that policy (all its runs)},
     "feasible": {name: the summary of its feasible runs (feasibility.json's "feasible")},
     "infeasible": {name: {"runs": n, "outcomes": {...}, "reasons": {reason without numbers: n}}},
     "paired": {metric: {policy: {"median": m, "ci95": [lo, hi], "pairs": n}}}}

Failures are counted among the feasible runs (:func:`gripmpc.campaigns.spec.feasibility`: whether a run can
end well does not depend on the policy, so every policy has the same feasible runs); the runs that are not
feasible are reported apart, as each policy's campaign does.

``paired`` holds, for each other policy, the median over runs of (its metric - the default policy's metric in
the same run), with a 95 % percentile-bootstrap interval (:data:`BOOTSTRAP` resamples of the runs), over the
runs where both have the metric.
"""

import json
from pathlib import Path

import numpy as np

from gripmpc.campaigns.engine import run_campaign
from gripmpc.campaigns.report import reason_class, write_report
from gripmpc.campaigns.spec import CampaignSpec
from gripmpc.progress import progress_context

PAIRED_METRICS = (
    "taker_pull_peak_n",
    "baton_jerk_peak",
    "max_slip_mm",
    "transfer_time_ms",
    "release_duration_ms",
    "shared_hold_ms",
    "min_no_slip_margin_n",
)
"""The metrics compared run by run against the default policy."""

BENCHMARK_OUTPUTS = ("benchmark.json", "benchmark.md", "benchmark.png")
"""What a benchmark writes into its folder (beside a folder per policy)."""

BOOTSTRAP = 2000
"""Bootstrap resamples of the paired differences."""


def paired_difference(a: list, b: list, *, seed: int = 0) -> dict:
    """Median of ``a[i] - b[i]`` over the pairs where both are numbers, with a 95 % bootstrap interval.

    Returns:
        ``{"median", "ci95": [lo, hi], "pairs"}``; median and interval None when there is no pair.
    """
    pairs = [
        (x, y)
        for x, y in zip(a, b, strict=True)
        if isinstance(x, int | float) and isinstance(y, int | float) and np.isfinite(x) and np.isfinite(y)
    ]
    if not pairs:
        return {"median": None, "ci95": [None, None], "pairs": 0}
    diff = np.array([x - y for x, y in pairs])
    rng = np.random.default_rng(seed)
    medians = np.median(diff[rng.integers(0, len(diff), size=(BOOTSTRAP, len(diff)))], axis=1)
    lo, hi = np.percentile(medians, [2.5, 97.5])
    return {"median": float(np.median(diff)), "ci95": [float(lo), float(hi)], "pairs": len(diff)}


def _metric_by_index(records: list[dict], name: str, runs: int) -> list:
    by_index = {r["index"]: (r["metrics"] or {}).get(name) for r in records}
    return [by_index.get(i) for i in range(runs)]


def _check_policies(policies: list[str], default_policy: str) -> None:
    """Raise a ValueError naming a policy that is unknown or repeated, or a default not among them."""
    from gripmpc.systems.policies import POLICIES

    for name in policies:
        if name not in POLICIES:
            raise ValueError(f"--policies: unknown policy {name!r}; expected some of {tuple(POLICIES)}")
    if len(set(policies)) != len(policies) or not policies:
        raise ValueError(f"--policies: expected distinct policy names, got {policies}")
    if default_policy not in policies:
        raise ValueError(f"--policies: the default policy {default_policy!r} must be among {policies}")


def _infeasible_summary(split: dict) -> dict:
    """The runs that are not feasible, of one policy's feasibility.json: count, outcomes, reasons by class."""
    reasons: dict[str, int] = {}
    for reason in split["infeasible_reasons"].values():
        reasons[reason_class(reason)] = reasons.get(reason_class(reason), 0) + 1
    return {
        "runs": split["infeasible"]["runs"],
        "outcomes": split["infeasible"]["outcomes"],
        "reasons": dict(sorted(reasons.items(), key=lambda item: -item[1])),
    }


def _paired_differences(records: dict, policies: list[str], default_policy: str, runs: int) -> dict:
    """metric -> policy -> :func:`paired_difference` against ``default_policy`` over the same draws."""
    return {
        metric: {
            name: paired_difference(
                _metric_by_index(records[name], metric, runs),
                _metric_by_index(records[default_policy], metric, runs),
            )
            for name in policies
            if name != default_policy
        }
        for metric in PAIRED_METRICS
    }


def run_benchmark(
    spec: CampaignSpec,
    policies: list[str],
    runs: int,
    out: Path,
    *,
    workers: int = 2,
    engine: str = "local",
    address: str | None = None,
    resume: bool = False,
    run_timeout: float | None = None,
    default_policy: str = "lstm",
    progress: bool = True,
) -> dict:
    """Run ``spec``'s first ``runs`` draws once per policy and compare them; writes DIR's files.

    Args:
        spec: the population.
        policies: release policies (names in :data:`gripmpc.systems.policies.POLICIES`).
        runs: runs per policy.
        out: output folder.
        workers, engine, address, resume, run_timeout: as for :func:`run_campaign` (each policy resumes on
            its own).
        default_policy: the policy the others are paired against (it must be among ``policies``).
        progress: progress on stderr, each line naming the policy that runs (``campaign (policy ramp, 4 of
            5): ...``).

    Returns:
        The benchmark.json contents.

    Raises:
        ValueError: naming the policy that is unknown or repeated, or a default policy not among them.
        CampaignInterrupted: on Ctrl-C or SIGTERM (see :func:`run_campaign`).
    """
    _check_policies(policies, default_policy)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    # An older benchmark's outputs go first: never beside policies' campaigns they do not sum up.
    for name in BENCHMARK_OUTPUTS:
        (out / name).unlink(missing_ok=True)
    summaries, feasible, infeasible, records = {}, {}, {}, {}
    for k, name in enumerate(policies, start=1):
        policy_spec = spec.with_forced({"controller.release_policy": name})
        with progress_context(f"policy {name}, {k} of {len(policies)}"):
            campaign = run_campaign(
                policy_spec,
                runs,
                out / name,
                workers=workers,
                engine=engine,
                address=address,
                resume=resume,
                run_timeout=run_timeout,
                progress=progress,
            )
        written = write_report(policy_spec, campaign, out / name, title=f"gripmpc benchmark: policy {name}")
        summaries[name] = json.loads(written["summary"].read_text())
        split = json.loads(written["feasibility"].read_text())
        feasible[name] = split["feasible"]
        infeasible[name] = _infeasible_summary(split)
        records[name] = campaign.records
    paired = _paired_differences(records, policies, default_policy, runs)
    result = {
        "spec": spec.source,
        "seed": spec.seed,
        "runs": runs,
        "default_policy": default_policy,
        "policies": summaries,
        "feasible": feasible,
        "infeasible": infeasible,
        "paired": paired,
    }
    (out / "benchmark.json").write_text(json.dumps(result, indent=2))
    (out / "benchmark.md").write_text(format_benchmark(result))
    _plot(result, out / "benchmark.png")
    return result


def _fmt(value, digits: int = 3) -> str:
    return "" if value is None else f"{value:.{digits}g}"


def format_benchmark(result: dict) -> str:
    """benchmark.md: the policies' outcomes among the feasible runs (failures with Wilson 95 % intervals, the
    runs that are not feasible apart) and medians, then the paired differences."""
    policies = result["feasible"]
    outcomes = sorted({o for s in policies.values() for o in s["outcomes"]})
    lines = [
        f"# Release-policy benchmark: {result['spec']}, seed {result['seed']}, "
        f"{result['runs']} runs per policy",
        "",
        "Failures: feasible runs not ending in their expected outcome (Wilson 95 % interval); the outcomes "
        "are those of the feasible runs, and the runs that are not feasible (no giver could end them well) "
        "are counted apart. Medians over all runs.",
        "",
        "| policy | feasible runs | failures | failure rate [95 %] | "
        + "".join(f"{o} | " for o in outcomes)
        + "not feasible | "
        + " | ".join(f"{m} median" for m in PAIRED_METRICS)
        + " |",
        "|---" * (5 + len(outcomes) + len(PAIRED_METRICS)) + "|",
    ]
    for name, s in policies.items():
        lo, hi = s["failure_rate_ci95"]
        medians = [_fmt(result["policies"][name]["metrics"].get(m, {}).get("median")) for m in PAIRED_METRICS]
        lines.append(
            f"| {name} | {s['runs']} | {s['failures']} | {s['failure_rate']:.1%} [{lo:.1%}, {hi:.1%}] | "
            + "".join(f"{s['outcomes'].get(o, 0)} | " for o in outcomes)
            + f"{result['infeasible'][name]['runs']} | "
            + " | ".join(medians)
            + " |"
        )
    reasons: dict[str, int] = next(iter(result["infeasible"].values()), {}).get("reasons", {})
    if reasons:
        lines += ["", "Not feasible, why: " + "; ".join(f"{n} {why}" for why, n in reasons.items()) + "."]
    others = [p for p in policies if p != result["default_policy"]]
    lines += [
        "",
        f"Paired: median over runs of (policy - {result['default_policy']}) in the same run, bootstrap 95 %.",
        "",
        "| metric | " + " | ".join(others) + " |",
        "|---" * (1 + len(others)) + "|",
    ]
    for metric, by_policy in result["paired"].items():
        cells = []
        for name in others:
            d = by_policy[name]
            lo, hi = d["ci95"]
            cells.append(f"{_fmt(d['median'])} [{_fmt(lo)}, {_fmt(hi)}]" if d["pairs"] else "")
        lines.append(f"| {metric} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _error_bars(value, lo, hi) -> np.ndarray:
    """(2, n) non-negative error bar lengths of ``value`` within [lo, hi] (rounding can cross by 1 ulp)."""
    value = np.asarray(value, dtype=float)
    return np.maximum(np.array([value - np.asarray(lo, float), np.asarray(hi, float) - value]), 0.0)


def _plot(result: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    policies = list(result["policies"])
    others = [p for p in policies if p != result["default_policy"]]
    metrics = list(result["paired"])
    fig, axes = plt.subplots(1, 1 + len(metrics[:3]), figsize=(4 * (1 + len(metrics[:3])), 3.5))
    feasible = result["feasible"]
    rates = np.array([feasible[p]["failure_rate"] for p in policies])
    ci = np.array([feasible[p]["failure_rate_ci95"] for p in policies])
    x = np.arange(len(policies))
    axes[0].bar(x, 100 * rates, color="tab:red", alpha=0.8)
    axes[0].errorbar(x, 100 * rates, yerr=100 * _error_bars(rates, ci[:, 0], ci[:, 1]), fmt="none",
                     ecolor="black", elinewidth=1, capsize=4)  # fmt: skip
    # each policy's count under its name: legible at 0 failures too, never over a bar or the title
    labels = [f"{p}\n{feasible[p]['failures']}/{feasible[p]['runs']}" for p in policies]
    axes[0].set_xticks(x, labels, fontsize=8)
    axes[0].set_ylim(0, min(100.0, max(5.0, 100 * float(ci[:, 1].max()) * 1.15)))
    axes[0].set_ylabel("failures among feasible runs [%]", fontsize=8)
    infeasible = next(iter(result["infeasible"].values()), {}).get("runs", 0)
    apart = f"{infeasible} run{'' if infeasible == 1 else 's'} not feasible, apart"
    axes[0].set_title(f"failure rate (Wilson 95 %); {apart}", fontsize=9)
    for ax, metric in zip(axes[1:], metrics[:3], strict=True):
        d = [result["paired"][metric][p] for p in others]
        med = [x["median"] if x["median"] is not None else np.nan for x in d]
        lo = [x["ci95"][0] if x["median"] is not None else np.nan for x in d]
        hi = [x["ci95"][1] if x["median"] is not None else np.nan for x in d]
        ax.errorbar(others, med, yerr=_error_bars(med, lo, hi), fmt="o", capsize=3)
        ax.tick_params(axis="x", labelrotation=30, labelsize=8)
        ax.axhline(0.0, color="grey", lw=0.8)
        ax.set_title(f"{metric}: paired vs {result['default_policy']}", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
