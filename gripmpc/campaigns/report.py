"""What a campaign found: summary.json, feasibility.json, the case files and report.html.

summary.json (exactly these keys)::

    runs, outcomes {name: count} ("error" for a run that raised), failures, failure_rate, failure_rate_ci95
    (Wilson), metrics {name: {median, p90, p99, max}}, wall_s, runs_per_s, engine, workers

A failure is a run that did not end in its scenario's expected outcome (``metrics.ok`` false), or raised.
feasibility.json holds the rule (:func:`gripmpc.campaigns.spec.feasibility`) and one summary of the same keys
for the feasible runs and one for the others, which are reported apart, never dropped.

Every failed run and the most extreme runs (largest :data:`EXTREME_METRICS`) get their resolved scenario in
``cases/run_NNNNN.yaml``: ``gripmpc simulate --scenario cases/run_00017.yaml`` runs it again, alone, to the
same outcome and metrics.
"""

import base64
import dataclasses as dc
import html
import io
import json
import math
from pathlib import Path

import numpy as np

from gripmpc.campaigns.engine import Campaign
from gripmpc.campaigns.spec import CARRY_CHECK_BELOW, TAKER_GRIP_MARGIN, CampaignSpec

SUMMARY_KEYS = (
    "runs",
    "outcomes",
    "failures",
    "failure_rate",
    "failure_rate_ci95",
    "metrics",
    "wall_s",
    "runs_per_s",
    "engine",
    "workers",
)
"""The keys of summary.json."""

EXTREME_METRICS = ("max_slip_mm", "taker_slip_mm", "taker_pull_peak_n", "baton_jerk_peak")
"""The metrics whose largest values mark a run as extreme (its case file is written)."""

EXTREMES_PER_METRIC = 3
"""How many of the largest runs per extreme metric get a case file."""

HISTOGRAM_METRICS = (
    "max_slip_mm",
    "taker_slip_mm",
    "taker_pull_peak_n",
    "baton_jerk_peak",
    "transfer_time_ms",
    "release_duration_ms",
    "min_no_slip_margin_n",
    "worker_peak_rss_mb",
)
WORST_ROWS = 60
"""Rows of the report's worst-runs table (every case file is written)."""

SEVERITY = ("error", "dropped", "yanked", "sunk", "stuck", "kept", "transferred")
"""Outcomes from worst to best, for ordering the worst runs."""

_SKIPPED_METRICS = ("worker_pid",)  # numbers that are no measurement
_BINS = 6  # bins of a sampled parameter in the failure-rate plots
_Z95 = 1.959963984540054  # two-sided 95 % normal quantile


def wilson_interval(successes: int, n: int, z: float = _Z95) -> list[float]:
    """Wilson score interval [lo, hi] of a binomial proportion ``successes / n`` (95 % by default).

    ``(p + z²/2n ± z sqrt(p(1-p)/n + z²/4n²)) / (1 + z²/n)``; [0, 1] when n = 0.

    Raises:
        ValueError: if not 0 <= successes <= n.
    """
    if not 0 <= successes <= n:
        raise ValueError(f"wilson_interval: expected 0 <= successes <= n, got {successes} of {n}")
    if n == 0:
        return [0.0, 1.0]
    p = successes / n
    denom = 1 + z**2 / n
    centre = (p + z**2 / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z**2 / (4 * n**2)) / denom
    return [max(0.0, centre - half), min(1.0, centre + half)]


def failed(record: dict) -> bool:
    """A run that raised, or did not end in its expected outcome."""
    return record["error"] is not None or not record["metrics"]["ok"]


def _numbers(records: list[dict], name: str) -> np.ndarray:
    values = [r["metrics"].get(name) for r in records if r["metrics"] is not None]
    return np.array(
        [v for v in values if isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)]
    )


def metric_names(records: list[dict]) -> list[str]:
    """The numeric metrics the records hold, in their order."""
    names: dict[str, None] = {}
    for r in records:
        for name, value in (r["metrics"] or {}).items():
            if (
                isinstance(value, int | float)
                and not isinstance(value, bool)
                and name not in _SKIPPED_METRICS
            ):
                names[name] = None
    return list(names)


def summarize(
    records: list[dict], *, wall_s: float, engine: str, workers: int, ran: int | None = None
) -> dict:
    """summary.json of ``records`` (see the module docstring).

    Args:
        records: the runs' records.
        wall_s: wall time [s] of the runs simulated; ran: how many those were (default: all records), for
            ``runs_per_s``.
        engine, workers: how they ran.
    """
    n = len(records)
    outcomes: dict[str, int] = {}
    for r in records:
        key = r["outcome"] if r["error"] is None else "error"
        outcomes[key] = outcomes.get(key, 0) + 1
    failures = sum(failed(r) for r in records)
    metrics = {}
    for name in metric_names(records):
        values = _numbers(records, name)
        if len(values):
            metrics[name] = {
                "median": float(np.median(values)),
                "p90": float(np.percentile(values, 90)),
                "p99": float(np.percentile(values, 99)),
                "max": float(values.max()),
            }
    ran = n if ran is None else ran
    return {
        "runs": n,
        "outcomes": dict(sorted(outcomes.items())),
        "failures": failures,
        "failure_rate": failures / n if n else 0.0,
        "failure_rate_ci95": wilson_interval(failures, n),
        "metrics": metrics,
        "wall_s": wall_s,
        "runs_per_s": ran / wall_s if wall_s > 0 else None,
        "engine": engine,
        "workers": workers,
    }


def feasibility_split(records: list[dict]) -> tuple[list[dict], list[dict]]:
    """(feasible, not feasible) runs; a run that raised before its feasibility was known counts as feasible
    (it must not vanish from the judged population)."""
    ok = [r["metrics"] is None or r["metrics"]["feasible"] for r in records]
    return [r for r, f in zip(records, ok, strict=True) if f], [
        r for r, f in zip(records, ok, strict=True) if not f
    ]


def feasibility_report(records: list[dict], campaign: Campaign) -> dict:
    feasible, infeasible = feasibility_split(records)
    args = {
        "wall_s": campaign.wall_s,
        "engine": campaign.engine,
        "workers": campaign.workers,
        "ran": campaign.ran,
    }
    return {
        "rule": (
            "feasible: the taker's grip holds the baton alone "
            f"(2 mu grip_strength x {TAKER_GRIP_MARGIN} >= m g), the giver's grip_max does "
            "(2 mu grip_max / safety_factor >= m g), and, where the taker's grip for the weight gives less "
            f"than {CARRY_CHECK_BELOW:g} m g of friction, its hand alone carries the baton through its "
            "withdrawal (gripmpc.systems.carry_check)"
        ),
        "feasible": summarize(feasible, **args),
        "infeasible": summarize(infeasible, **args),
        "infeasible_reasons": {str(r["index"]): r["metrics"]["infeasible_reason"] for r in infeasible},
    }


def case_indices(records: list[dict]) -> list[int]:
    """Indices that get a case file: every failed run, and the EXTREMES_PER_METRIC largest of each
    EXTREME_METRICS."""
    chosen = {r["index"] for r in records if failed(r)}
    judged = [r for r in records if r["metrics"] is not None]
    for name in EXTREME_METRICS:
        ranked = [r for r in judged if isinstance(r["metrics"].get(name), int | float)]
        ranked.sort(key=lambda r: r["metrics"][name], reverse=True)
        chosen.update(r["index"] for r in ranked[:EXTREMES_PER_METRIC])
    return sorted(chosen)


def _severity(record: dict) -> tuple:
    """Sort key: failures before the rest, by outcome (SEVERITY), feasible first, largest slip first."""
    m = record["metrics"] or {}
    outcome = "error" if record["error"] else record["outcome"]
    slip = m.get("max_slip_mm")
    return (
        not failed(record),
        SEVERITY.index(outcome) if outcome in SEVERITY else len(SEVERITY),
        not m.get("feasible", True),
        -(slip if isinstance(slip, int | float) else 0.0),
        record["index"],
    )


def case_path(out: Path, index: int) -> Path:
    return Path(out) / "cases" / f"run_{index:05d}.yaml"


def write_cases(spec: CampaignSpec, records: list[dict], out: Path) -> dict[int, Path]:
    """Write the resolved scenario of every case run (see :func:`case_indices`); returns index -> path."""
    from gripmpc.systems.scenario import dump_scenario

    written = {}
    for index in case_indices(records):
        try:
            scenario = spec.scenario_for(index)
        except ValueError:
            continue  # its own load failed: its record's traceback says why, there is no scenario to write
        written[index] = dump_scenario(dc.replace(scenario, replay=False), case_path(out, index))
    return written


def _png(fig) -> str:
    import matplotlib.pyplot as plt

    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=90, bbox_inches="tight")
    plt.close(fig)
    return base64.b64encode(buffer.getvalue()).decode()


def _outcome_figure(groups: dict[str, list[dict]]) -> str:
    import matplotlib.pyplot as plt

    names = sorted({(r["outcome"] if r["error"] is None else "error") for rs in groups.values() for r in rs})
    groups = {label: rs for label, rs in groups.items() if rs}  # an empty group has no rates to show
    fig, ax = plt.subplots(figsize=(8, 3.5))
    width = 0.8 / max(len(groups), 1)
    for k, (label, rs) in enumerate(groups.items()):
        n = len(rs)
        counts = [
            sum((r["outcome"] if r["error"] is None else "error") == name for r in rs) for name in names
        ]
        rates = [c / n if n else 0.0 for c in counts]
        ci = [wilson_interval(c, n) for c in counts]
        err = np.array(
            [
                [p - lo for p, (lo, _) in zip(rates, ci, strict=True)],
                [hi - p for p, (_, hi) in zip(rates, ci, strict=True)],
            ]
        )
        x = np.arange(len(names)) + k * width
        ax.bar(x, rates, width, yerr=np.maximum(err, 0.0), capsize=3, label=f"{label} ({n} runs)")
    ax.set_xticks(np.arange(len(names)) + width * (len(groups) - 1) / 2, names)
    ax.set_ylabel("share of runs (Wilson 95 %)")
    ax.set_ylim(0, 1)
    ax.legend()
    return _png(fig)


def _histograms(records: list[dict]) -> str:
    import matplotlib.pyplot as plt

    names = [m for m in HISTOGRAM_METRICS if len(_numbers(records, m))]
    cols = 4
    rows = max(1, math.ceil(len(names) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(12, 2.6 * rows), squeeze=False)
    for ax, name in zip(axes.flat, names, strict=False):
        ax.hist(_numbers(records, name), bins=30)
        ax.set_title(name, fontsize=9)
    for ax in axes.flat[len(names) :]:
        ax.axis("off")
    fig.tight_layout()
    return _png(fig)


def _bins(raw: list) -> tuple[list[str], list[str]]:
    """A label per value and the labels in order: quantile bins of a numeric parameter with many values
    (labelled by their centre), else one label per value; ``None`` (a field left unset at None) is "unset"."""
    numbers = [v for v in raw if v is not None]
    numeric = all(isinstance(v, int | float) and not isinstance(v, bool) for v in numbers)
    unset = ["unset"] if None in raw else []
    if numeric and len(set(numbers)) > _BINS:
        edges = np.unique(np.quantile(numbers, np.linspace(0, 1, _BINS + 1)))
        names = [f"{(lo + hi) / 2:.3g}" for lo, hi in zip(edges[:-1], edges[1:], strict=True)]
        last = len(names) - 1
        labels = [
            "unset"
            if v is None
            else names[int(np.clip(np.searchsorted(edges, v, side="right") - 1, 0, last))]
            for v in raw
        ]
        return labels, unset + list(dict.fromkeys(names))
    if numeric:
        values = sorted(set(numbers))
        return ["unset" if v is None else f"{v:.3g}" for v in raw], unset + [f"{v:.3g}" for v in values]
    return [str(v) for v in raw], sorted({str(v) for v in raw})


def _failure_vs(records: list[dict], keys: tuple[str, ...]) -> str:
    """Failure rate (Wilson 95 %) per bin of each sampled parameter (per value for a non-numeric one)."""
    import matplotlib.pyplot as plt

    keys = [k for k in keys if k != "seed" and any(r["values"] for r in records)]
    cols = 4
    rows = max(1, math.ceil(len(keys) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(12, 2.6 * rows), squeeze=False)
    for ax, key in zip(axes.flat, keys, strict=False):
        rs = [r for r in records if r["values"] is not None]
        raw = [r["values"].get(key) for r in rs]
        labels, order = _bins(raw)
        rates, lows, highs = [], [], []
        for label in order:
            members = [r for r, b in zip(rs, labels, strict=True) if b == label]
            k, n = sum(failed(r) for r in members), len(members)
            lo, hi = wilson_interval(k, n)
            rate = k / n if n else 0.0
            rates.append(rate)
            lows.append(rate - lo)
            highs.append(hi - rate)
        ax.errorbar(range(len(order)), rates, yerr=np.maximum([lows, highs], 0.0), fmt="o", capsize=3)
        ax.set_xticks(range(len(order)), order, rotation=45, fontsize=7)
        ax.set_ylim(-0.02, 1.02)
        ax.set_title(f"failure rate vs {key}", fontsize=9)
    for ax in axes.flat[len(keys) :]:
        ax.axis("off")
    fig.tight_layout()
    return _png(fig)


def _table(rows: list[list], header: list[str]) -> str:
    head = "".join(f"<th>{html.escape(str(h))}</th>" for h in header)
    body = "".join("<tr>" + "".join(f"<td>{c}</td>" for c in row) + "</tr>" for row in rows)
    return f"<table><tr>{head}</tr>{body}</table>"


def _outcome_rows(summary: dict) -> list[list]:
    n = summary["runs"]
    return [
        [html.escape(name), count, f"{count / n:.1%}", "[{:.1%}, {:.1%}]".format(*wilson_interval(count, n))]
        for name, count in summary["outcomes"].items()
    ]


def write_report(
    spec: CampaignSpec, campaign: Campaign, out: Path, *, title: str = "gripmpc campaign"
) -> dict[str, Path]:
    """Write summary.json, feasibility.json, cases/ and report.html for a finished campaign.

    Returns:
        name -> path of what was written (``summary``, ``feasibility``, ``report``, ``cases``).
    """
    import matplotlib

    matplotlib.use("Agg")
    out = Path(out)
    records = campaign.records
    summary = summarize(
        records, wall_s=campaign.wall_s, engine=campaign.engine, workers=campaign.workers, ran=campaign.ran
    )
    feasibility = feasibility_report(records, campaign)
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    (out / "feasibility.json").write_text(json.dumps(feasibility, indent=2))
    cases = write_cases(spec, records, out)

    feasible, infeasible = feasibility_split(records)
    by_index = {r["index"]: r for r in records}
    worst = []
    ranked = sorted(cases, key=lambda i: _severity(by_index[i]))
    for index in ranked[:WORST_ROWS]:
        r = by_index[index]
        m = r["metrics"] or {}
        reason = r["error"].strip().splitlines()[-1] if r["error"] else m.get("reason", "")
        worst.append(
            [
                index,
                html.escape(str(r["outcome"] if r["error"] is None else "error")),
                "yes" if m.get("feasible", True) else "no",
                *(f"{m[k]:.3g}" if isinstance(m.get(k), int | float) else "" for k in EXTREME_METRICS),
                html.escape(reason),
                f'<a href="cases/{cases[index].name}">cases/{cases[index].name}</a>',
            ]
        )
    why_not_feasible = [
        [r["index"], html.escape(str(r["outcome"])), html.escape(str(r["metrics"]["infeasible_reason"]))]
        for r in infeasible
    ]
    stats = summary["metrics"]
    metric_rows = [
        [html.escape(k), *(f"{v[q]:.4g}" for q in ("median", "p90", "p99", "max"))] for k, v in stats.items()
    ]
    rate = "{:.1%} [{:.1%}, {:.1%}]".format(summary["failure_rate"], *summary["failure_rate_ci95"])
    outcome_png = _outcome_figure({"all": records, "feasible": feasible, "not feasible": infeasible})
    parts = [
        f"<h1>{html.escape(title)}</h1>",
        f"<p>{html.escape(spec.source)}, seed {spec.seed}: {summary['runs']} runs, "
        f"engine {summary['engine']}, {summary['workers']} workers, {summary['wall_s']:.1f} s"
        + (f" ({summary['runs_per_s']:.2f} runs/s)" if summary["runs_per_s"] else "")
        + f". Failures (not the expected outcome, or an error): {summary['failures']}, {rate} "
        "(Wilson 95 %).</p>",
        "<h2>Outcomes</h2>",
        f"<p>{html.escape(feasibility['rule'])}.</p>",
        _table(_outcome_rows(summary), ["outcome", "runs", "share", "95 % interval"]),
        "<h3>Feasible runs</h3>",
        _table(_outcome_rows(feasibility["feasible"]), ["outcome", "runs", "share", "95 % interval"]),
        "<h3>Not feasible runs (reported apart)</h3>",
        _table(_outcome_rows(feasibility["infeasible"]), ["outcome", "runs", "share", "95 % interval"]),
        _table(why_not_feasible, ["run", "outcome", "why it is not feasible"]),
        f'<img src="data:image/png;base64,{outcome_png}">',
        "<h2>Metrics</h2>",
        _table(metric_rows, ["metric", "median", "p90", "p99", "max"]),
        f'<img src="data:image/png;base64,{_histograms(records)}">',
        "<h2>Failure rate against each sampled parameter</h2>",
        f'<img src="data:image/png;base64,{_failure_vs(records, spec.sampled_keys)}">',
        "<h2>Worst runs</h2>",
        f"<p>{len(cases)} case files; the {min(len(cases), WORST_ROWS)} worst: errors, then dropped, yanked, "
        "sunk, stuck and other failures (feasible first, largest slip first), then the largest of each "
        "extreme metric. "
        "<code>gripmpc simulate --scenario CASE</code> runs one again, alone.</p>",
        _table(worst, ["run", "outcome", "feasible", *EXTREME_METRICS, "reason", "case file"]),
    ]
    style = (
        "body{font-family:sans-serif;max-width:1200px;margin:auto}"
        "table{border-collapse:collapse;margin:1em 0}"
        "td,th{border:1px solid #ccc;padding:2px 6px;font-size:13px}img{max-width:100%}"
    )
    page = f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>{html.escape(title)}</title>"
    page += f"<style>{style}</style></head><body>{''.join(parts)}</body></html>"
    (out / "report.html").write_text(page)
    return {
        "summary": out / "summary.json",
        "feasibility": out / "feasibility.json",
        "report": out / "report.html",
        "cases": out / "cases",
    }
