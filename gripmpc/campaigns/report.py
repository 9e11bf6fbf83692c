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

report.html reads the same at 8 runs and at 1000: the outcomes' shares and Wilson intervals are over the
feasible runs (those that are not are counted apart, with why), the worst runs are the failures ranked by
what makes each bad (:data:`WORST_BY`), the failure rate and the rate of runs that are not feasible per
decile of each drawn field show where the dangerous styles are, and a section with nothing in it says so
in one line.
"""

import base64
import dataclasses as dc
import html
import io
import json
import math
import re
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
    where = (
        ""
        if math.isinf(CARRY_CHECK_BELOW)
        else f"where the taker's grip for the weight gives less than {CARRY_CHECK_BELOW:g} m g of friction, "
    )
    return {
        "rule": (
            "feasible: the run ended as expected; or else the taker's grip holds the baton alone "
            f"(2 mu grip_strength x {TAKER_GRIP_MARGIN} >= m g), the giver's grip_max does "
            f"(2 mu grip_max / safety_factor >= m g), and, {where}its hand alone carries the baton through "
            "its withdrawal (gripmpc.sim.carry_check)"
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


def case_path(out: Path, index: int) -> Path:
    return Path(out) / "cases" / f"run_{index:05d}.yaml"


def write_cases(spec: CampaignSpec, records: list[dict], out: Path) -> dict[int, Path]:
    """Write the resolved scenario of every case run (see :func:`case_indices`); returns index -> path."""
    from gripmpc.sim.scenario import dump_scenario

    written = {}
    for index in case_indices(records):
        try:
            scenario = spec.scenario_for(index)
        except ValueError:
            continue  # its own load failed: its record's traceback says why, there is no scenario to write
        quiet = dc.replace(scenario, output=dc.replace(scenario.output, replay=False))
        written[index] = dump_scenario(quiet, case_path(out, index))
    return written


WORST_BY = {
    "dropped": ("lowest_baton_drop_m", "fell {:.3g} m"),
    "yanked": ("max_slip_mm", "slid {:.3g} mm through the giver's fingers"),
    "sunk": ("taker_slip_mm", "slid {:.3g} mm in the taker's hand"),
    "stuck": ("shared_hold_ms", "both hands held it {:.0f} ms"),
    "kept": ("giver_load_share_final", "the giver carries {:.0%} of the weight at the end"),
    "transferred": ("taker_load_share_final", "the taker carries {:.0%} of the weight at the end"),
}
"""Outcome of a failed run -> (the metric whose larger value makes it worse, how that reads)."""

DECILES = 10
"""Bins of a drawn numeric field in the report's failure and feasibility rates (its deciles)."""

_NUMBER = re.compile(r"[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?")


def reason_class(reason: str) -> str:
    """A reason with its numbers left out, so runs that fail a check the same way count together:
    ``"taker's grip holds 7.9 N < weight 9.8 N"`` -> ``"taker's grip holds … N < weight … N"``."""
    return _NUMBER.sub("…", str(reason))


def runs(n: int, what: str = "") -> str:
    """``1 run``, ``8 runs``, ``1 feasible run``: a count of runs in words."""
    return f"{n} {what + ' ' if what else ''}run{'' if n == 1 else 's'}"


def outcome_of(record: dict) -> str:
    """The run's outcome, ``error`` for a run that raised."""
    return "error" if record["error"] is not None else str(record["outcome"])


def worst_measure(record: dict) -> tuple[float, str]:
    """(how bad, what makes it so) of a failed run: the :data:`WORST_BY` metric of its outcome (larger is
    worse; an error is worst of all: inf), and that metric in words."""
    if record["error"] is not None:
        return math.inf, record["error"].strip().splitlines()[-1]
    metric, text = WORST_BY.get(outcome_of(record), (None, ""))
    value = (record["metrics"] or {}).get(metric) if metric else None
    if not isinstance(value, int | float) or isinstance(value, bool) or not math.isfinite(value):
        return -math.inf, ""
    return float(value), text.format(value)


def worst_runs(records: list[dict]) -> list[dict]:
    """The failed runs among the feasible ones (and the runs that raised), worst first: by outcome
    (:data:`SEVERITY`), then by the metric that makes that outcome bad (:func:`worst_measure`), largest first.
    A run that is not feasible is no failure of the giver's (the report lists those apart)."""

    def key(r: dict) -> tuple:
        outcome = outcome_of(r)
        return (
            SEVERITY.index(outcome) if outcome in SEVERITY else len(SEVERITY),
            -worst_measure(r)[0],
            r["index"],
        )

    feasible, _ = feasibility_split(records)
    return sorted((r for r in feasible if failed(r)), key=key)


@dc.dataclass(frozen=True)
class FieldBins:
    """The bins of one drawn field over a campaign's runs.

    Attributes:
        key: the dotted field.
        labels: one per bin, in order (a numeric field: ``lo–hi`` of its deciles; else its values).
        of: run index -> its bin (runs without values are left out).
        edges: a numeric field's bin edges (len(labels) + 1, the unset bin aside), else None.
        unset: whether the last bin holds the runs that leave the field unset (None).
    """

    key: str
    labels: tuple[str, ...]
    of: dict
    edges: tuple[float, ...] | None
    unset: bool


def _is_number(v) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def field_bins(records: list[dict], key: str, bins: int = DECILES) -> FieldBins:
    """Bin each run's value of ``key``: a numeric field with more than ``bins`` values by its quantiles (its
    deciles: equal counts of runs), with fewer by value, any other field by value; unset (None) apart."""
    runs = [(r["index"], r["values"].get(key)) for r in records if r["values"] is not None]
    numbers = [v for _, v in runs if v is not None]
    unset = any(v is None for _, v in runs)
    of: dict = {}
    if numbers and all(_is_number(v) for v in numbers) and len(set(numbers)) > bins:
        edges = np.unique(np.quantile(numbers, np.linspace(0, 1, bins + 1)))
        last = len(edges) - 2
        labels = [f"{lo:.3g}–{hi:.3g}" for lo, hi in zip(edges[:-1], edges[1:], strict=True)]
        for index, v in runs:
            if v is not None:
                of[index] = int(np.clip(np.searchsorted(edges, v, side="right") - 1, 0, last))
        edge_list = tuple(float(e) for e in edges)
    else:
        values = (
            sorted(set(numbers)) if all(_is_number(v) for v in numbers) else sorted(set(map(str, numbers)))
        )
        labels = [f"{v:.3g}" if _is_number(v) else str(v) for v in values]
        position = {v: k for k, v in enumerate(values)}
        for index, v in runs:
            if v is not None:
                of[index] = position[v if v in position else str(v)]
        edge_list = None
    if unset:
        for index, v in runs:
            if v is None:
                of[index] = len(labels)
        labels.append("unset")
    return FieldBins(key=key, labels=tuple(labels), of=of, edges=edge_list, unset=unset)


def rates_by_bin(bins: FieldBins, records: list[dict], hit) -> list[tuple[int, int]]:
    """(runs that are ``hit``, runs) of ``records`` in each bin."""
    counts = [[0, 0] for _ in bins.labels]
    for r in records:
        b = bins.of.get(r["index"])
        if b is not None:
            counts[b][1] += 1
            counts[b][0] += bool(hit(r))
    return [(k, n) for k, n in counts]


def _png(fig) -> str:
    import matplotlib.pyplot as plt

    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=90, bbox_inches="tight")
    plt.close(fig)
    return base64.b64encode(buffer.getvalue()).decode()


def _img(png: str, alt: str) -> str:
    return f'<img src="data:image/png;base64,{png}" alt="{html.escape(alt)}">'


def _outcome_figure(groups: dict[str, list[dict]]) -> str:
    """Share of each outcome per group (Wilson 95 % bars), in %, each bar labelled with its count."""
    import matplotlib.pyplot as plt

    groups = {label: rs for label, rs in groups.items() if rs}  # an empty group has no shares to show
    names = sorted({outcome_of(r) for rs in groups.values() for r in rs})
    fig, ax = plt.subplots(figsize=(8, 3.2))
    width = 0.8 / max(len(groups), 1)
    top = 0.0
    for k, (label, rs) in enumerate(groups.items()):
        n = len(rs)
        counts = [sum(outcome_of(r) == name for r in rs) for name in names]
        shares = np.array([c / n for c in counts])
        ci = np.array([wilson_interval(c, n) for c in counts])
        x = np.arange(len(names)) + k * width
        err = np.maximum([shares - ci[:, 0], ci[:, 1] - shares], 0.0)
        ax.bar(x, 100 * shares, width, yerr=100 * err, capsize=3, label=f"{label} ({runs(n)})")
        for xi, share, c in zip(x, shares, counts, strict=True):
            ax.annotate(str(c), (xi, 100 * share), ha="center", va="bottom", fontsize=8,
                        xytext=(0, 2), textcoords="offset points")  # fmt: skip
        top = max(top, float(ci[:, 1].max()))
    ax.set_xticks(np.arange(len(names)) + width * (len(groups) - 1) / 2, names)
    ax.set_ylabel("share of runs [%] (Wilson 95 %)")
    ax.set_ylim(0, min(100.0, 100 * top * 1.15 + 1))
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    return _png(fig)


def _histograms(records: list[dict]) -> str:
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator

    names = [m for m in HISTOGRAM_METRICS if len(_numbers(records, m))]
    cols = 4
    rows = max(1, math.ceil(len(names) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(12, 2.6 * rows), squeeze=False)
    for ax, name in zip(axes.flat, names, strict=False):
        values = _numbers(records, name)
        ax.hist(values, bins=int(np.clip(round(2 * math.sqrt(len(values))), 5, 30)))
        ax.set_title(name, fontsize=9)
        ax.xaxis.set_major_locator(MaxNLocator(4))
        ax.yaxis.set_major_locator(MaxNLocator(4, integer=True))
        ax.tick_params(labelsize=8)
    for ax in axes.flat[len(names) :]:
        ax.axis("off")
    fig.tight_layout()
    return _png(fig)


def _rate_figure(table: list[tuple[FieldBins, list[tuple[int, int]]]], what: str) -> str:
    """One panel per drawn field: the rate of ``what`` in each of its bins [%], Wilson 95 % bars, the bars
    with runs ``k/n`` labelled; a numeric field on its own axis (bars span the decile)."""
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator

    cols = 4
    rows = max(1, math.ceil(len(table) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(12, 2.5 * rows), squeeze=False)
    for ax, (bins, counts) in zip(axes.flat, table, strict=False):
        k = np.array([c[0] for c in counts])
        n = np.array([c[1] for c in counts])
        rate = np.where(n > 0, k / np.maximum(n, 1), 0.0)
        hi = np.array([wilson_interval(int(a), int(b))[1] if b else 0.0 for a, b in zip(k, n, strict=True)])
        numeric = bins.edges is not None
        shown = len(bins.edges) - 1 if numeric else len(bins.labels)
        if numeric:
            edges = np.array(bins.edges)
            x, width = (edges[:-1] + edges[1:]) / 2, np.diff(edges) * 0.9
        else:
            x, width = np.arange(shown, dtype=float), 0.8
        ax.bar(x, 100 * rate[:shown], width, color="tab:red", alpha=0.75)
        ax.errorbar(x, 100 * rate[:shown], yerr=[np.zeros(shown), 100 * (hi - rate)[:shown]], fmt="none",
                    ecolor="grey", elinewidth=0.8, capsize=2)  # fmt: skip
        for xi, a, b in zip(x, k[:shown], n[:shown], strict=True):
            if a:  # the count of runs hit (the table beside gives k/n)
                ax.annotate(str(a), (xi, 100 * a / b), ha="center", va="bottom", fontsize=7,
                            xytext=(0, 2), textcoords="offset points")  # fmt: skip
        if not numeric:
            ax.set_xticks(x, bins.labels[:shown], fontsize=8)
        else:
            ax.xaxis.set_major_locator(MaxNLocator(4))
        title = bins.key + (f" (unset: {k[-1]}/{n[-1]})" if bins.unset else "")
        ax.set_title(title, fontsize=9)
        ax.set_ylim(0, max(5.0, 100 * float(hi[:shown].max(initial=0.0)) * 1.1))
        ax.yaxis.set_major_locator(MaxNLocator(4))
        ax.tick_params(labelsize=8)
        ax.set_ylabel(f"{what} [%]", fontsize=8)
    for ax in axes.flat[len(table) :]:
        ax.axis("off")
    fig.tight_layout()
    return _png(fig)


def _table(rows: list[list], header: list[str], *, raw: bool = False) -> str:
    """An HTML table (cells escaped unless ``raw``), or ``<p>none</p>`` without rows."""
    if not rows:
        return "<p>none</p>"
    head = "".join(f"<th>{html.escape(str(h))}</th>" for h in header)
    cell = (lambda c: str(c)) if raw else (lambda c: html.escape(str(c)))
    body = "".join("<tr>" + "".join(f"<td>{cell(c)}</td>" for c in row) + "</tr>" for row in rows)
    return f"<table><tr>{head}</tr>{body}</table>"


def outcome_rows(feasible: list[dict], infeasible: list[dict]) -> list[list]:
    """Rows of the outcomes table: outcome, feasible runs, their share of the feasible runs and its Wilson
    95 % interval (over the feasible runs alone), and the runs that are not feasible."""
    n = len(feasible)
    names = sorted({outcome_of(r) for r in (*feasible, *infeasible)}, key=_outcome_order)
    rows = []
    for name in names:
        k = sum(outcome_of(r) == name for r in feasible)
        share = f"{k / n:.1%}" if n else ""
        ci = "[{:.1%}, {:.1%}]".format(*wilson_interval(k, n)) if n else ""
        rows.append([name, k, share, ci, sum(outcome_of(r) == name for r in infeasible)])
    return rows


def _outcome_order(name: str) -> tuple:
    return (SEVERITY[::-1].index(name) if name in SEVERITY else len(SEVERITY), name)


def none_hit_line(what: str, n: int, population: str = "runs") -> str:
    """``no failures in 8 feasible runs, 95 % upper bound 32.4 %``: none of ``n`` runs is hit, and the
    Wilson 95 % upper bound of the rate (0 of n)."""
    return f"no {what} in {n} {population}, 95 % upper bound {wilson_interval(0, n)[1]:.1%}"


def _decile_table(table: list[tuple[FieldBins, list[tuple[int, int]]]]) -> str:
    """Per field (most concentrated first): its bins' ``k/n`` from the lowest values up, the bin with the
    highest rate, and its Wilson 95 % interval."""
    rows = []
    order = sorted(
        table, key=lambda e: -max((k / n for k, n in e[1] if n), default=0.0)
    )  # the field whose worst bin is worst first
    for bins, counts in order:
        cells = []
        for label, (k, n) in zip(bins.labels, counts, strict=True):
            shade = f' style="background:rgba(214,39,40,{0.15 + 0.6 * k / n:.2f})"' if k else ""
            cells.append(f'<span title="{html.escape(label)}"{shade}>{k}/{n}</span>')
        rate, best = max(((k / n if n else 0.0), i) for i, (k, n) in enumerate(counts))
        k, n = counts[best]
        worst = f"{html.escape(bins.labels[best])}: {k}/{n}, {rate:.0%} " + "[{:.0%}, {:.0%}]".format(
            *wilson_interval(k, n)
        )
        rows.append([html.escape(bins.key), " ".join(cells), worst])
    return _table(
        rows, ["field", "runs hit / runs, per bin from the lowest values up", "highest rate"], raw=True
    )


def _where_section(
    everything: list[dict],
    records: list[dict],
    keys: list[str],
    hit,
    what: tuple,
    population: tuple,
    none: str,
) -> list[str]:
    """The rate of ``what`` (singular, plural) per decile of each drawn field over ``records`` (the
    ``population``: singular, plural), in the deciles of ``everything`` (all runs, so every rate has the same
    bins), or the line ``none`` if no run is hit."""
    hits = sum(bool(hit(r)) for r in records)
    if hits == 0:
        return [f"<p>{html.escape(none)}.</p>"]
    what = what[0] if hits == 1 else what[1]
    population = population[0] if len(records) == 1 else population[1]
    table = []
    for key in keys:
        bins = field_bins(everything, key)
        if bins.labels:
            table.append((bins, rates_by_bin(bins, records, hit)))
    if not table:
        return [f"<p>{hits} {html.escape(what)} in {len(records)} {population}; no drawn field to bin.</p>"]
    return [
        f"<p>{hits} {html.escape(what)} in {len(records)} {population}: the rate in each decile of each "
        "drawn field (each bin holds about a tenth of the runs; a field with few values: per value). Fields "
        "whose worst bin is worst come first.</p>",
        _decile_table(table),
        _img(_rate_figure(table, what), f"rate of {what} per decile of each drawn field"),
    ]


def _section(key: str, title: str, parts: list[str]) -> str:
    return f'<section id="{key}"><h2>{html.escape(title)}</h2>{"".join(parts)}</section>'


def write_report(
    spec: CampaignSpec, campaign: Campaign, out: Path, *, title: str = "gripmpc campaign"
) -> dict[str, Path]:
    """Write summary.json, feasibility.json, cases/ and report.html for a finished campaign.

    report.html's sections: the outcomes (shares and Wilson intervals over the feasible runs; the runs that
    are not feasible counted apart), why runs are not feasible, the worst runs (failures only, ranked by
    what makes each bad), the most extreme runs of each :data:`EXTREME_METRICS`, where the failures and the
    runs that are not feasible fall in the drawn fields (per decile), and the metrics. A section with
    nothing to show says "none" (or, for the rates, "no failures in N runs, 95 % upper bound X %").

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
    page = report_html(spec, records, summary, feasibility, cases, title=title)
    (out / "report.html").write_text(page)
    return {
        "summary": out / "summary.json",
        "feasibility": out / "feasibility.json",
        "report": out / "report.html",
        "cases": out / "cases",
    }


def _case_link(cases: dict[int, Path], index: int) -> str:
    if index not in cases:
        return ""
    name = html.escape(cases[index].name)
    return f'<a href="cases/{name}">cases/{name}</a>'


def _summary_parts(
    spec: CampaignSpec, summary: dict, feasibility: dict, infeasible: list[dict], title: str
) -> list[str]:
    """The page's title and its two summary lines: how the campaign ran, and its feasible failure rate."""
    fs = feasibility["feasible"]
    rate = "{:.1%} [{:.1%}, {:.1%}]".format(fs["failure_rate"], *fs["failure_rate_ci95"])
    speed = f" ({summary['runs_per_s']:.2f} runs/s)" if summary["runs_per_s"] else ""
    return [
        f"<h1>{html.escape(title)}</h1>",
        f"<p>{html.escape(spec.source)}, seed {spec.seed}: {runs(summary['runs'])}, engine "
        f"{html.escape(str(summary['engine']))}, {summary['workers']} workers, {summary['wall_s']:.1f} s"
        f"{speed}.</p>",
        f"<p><b>{runs(fs['runs'], 'feasible')}; failures among them (not the expected outcome, or an error): "
        f"{fs['failures']}, {rate} (Wilson 95 %).</b> Not feasible (reported apart, never dropped): "
        f"{runs(len(infeasible))}.</p>",
    ]


def _outcomes_section(records: list[dict], feasible: list[dict], infeasible: list[dict]) -> str:
    """The outcomes table and figure: shares and Wilson intervals over the feasible runs."""
    table = outcome_rows(feasible, infeasible)
    header = ["outcome", "feasible runs", "share of feasible", "95 % interval", "not feasible runs"]
    groups = {"feasible": feasible, "not feasible": infeasible}
    return _section(
        "outcomes",
        "Outcomes",
        [_table(table, header), _img(_outcome_figure(groups), "share of each outcome")] if records else [],
    )


def _not_feasible_section(records: list[dict], infeasible: list[dict], feasibility: dict) -> str:
    """Why runs are not feasible: the rule, the reasons counted by class, and the first WORST_ROWS runs."""
    if infeasible:
        classes: dict[str, int] = {}
        for r in infeasible:
            c = reason_class(r["metrics"]["infeasible_reason"])
            classes[c] = classes.get(c, 0) + 1
        listed = [
            [r["index"], outcome_of(r), r["metrics"]["infeasible_reason"]] for r in infeasible[:WORST_ROWS]
        ]
        more = len(infeasible) - len(listed)
        why = [
            f"<p>{html.escape(feasibility['rule'])}.</p>",
            _table(sorted(([c, n] for c, n in classes.items()), key=lambda x: -x[1]), ["why", "runs"]),
            _table(listed, ["run", "outcome", "why it is not feasible"]),
        ]
        if more:
            why.append(f"<p>and {more} more: feasibility.json lists every one.</p>")
    else:
        why = [f"<p>none: every one of the {len(records)} runs is feasible.</p>"]
    return _section("not-feasible", "Runs that are not feasible", why)


def _worst_section(
    records: list[dict], feasible: list[dict], infeasible: list[dict], cases: dict[int, Path]
) -> str:
    """The failed feasible runs, worst first (:func:`worst_runs`), with their case files."""
    worst = worst_runs(records)
    rows = []
    for r in worst[:WORST_ROWS]:
        reason = r["error"].strip().splitlines()[-1] if r["error"] else r["metrics"].get("reason", "")
        rows.append(
            [
                r["index"],
                html.escape(outcome_of(r)),
                html.escape(worst_measure(r)[1]),
                html.escape(str(reason)),
                _case_link(cases, r["index"]),
            ]
        )
    apart = sum(failed(r) for r in infeasible)
    apart_line = (
        f" {runs(apart)} that {'is' if apart == 1 else 'are'} not feasible did not end as expected either: "
        "listed above, apart."
        if apart
        else ""
    )
    if worst:
        more = (
            f" The {WORST_ROWS} worst are listed; every one has a case file."
            if len(worst) > WORST_ROWS
            else ""
        )
        intro = (
            f"<p>{runs(len(worst), 'feasible')} did not end in the expected outcome, by outcome (errors, "
            "dropped, yanked, sunk, stuck, ...) and by what makes that outcome bad (how far it fell, how far "
            "it slid, how long both held). <code>gripmpc simulate --scenario CASE</code> runs one again, "
            f"alone.{more}{apart_line}</p>"
        )
        worst_parts = [intro, _table(rows, ["run", "outcome", "worst by", "reason", "case file"], raw=True)]
    else:
        worst_parts = [
            f"<p>none: every one of the {len(feasible)} feasible runs ended in its expected outcome."
            f"{apart_line}</p>"
        ]
    return _section("worst", "Worst runs", worst_parts)


def _extreme_section(records: list[dict], cases: dict[int, Path]) -> str:
    """The EXTREMES_PER_METRIC largest runs of each :data:`EXTREME_METRICS`, whatever their outcome."""
    extreme = []
    for name in EXTREME_METRICS:
        ranked = [r for r in records if r["metrics"] is not None and _is_number(r["metrics"].get(name))]
        ranked.sort(key=lambda r: r["metrics"][name], reverse=True)
        for r in ranked[:EXTREMES_PER_METRIC]:
            extreme.append(
                [
                    html.escape(name),
                    r["index"],
                    f"{r['metrics'][name]:.4g}",
                    html.escape(outcome_of(r)),
                    "yes" if not failed(r) else "no",
                    _case_link(cases, r["index"]),
                ]
            )
    return _section(
        "extreme",
        "Most extreme runs",
        [
            f"<p>The {EXTREMES_PER_METRIC} largest of each metric, whatever their outcome.</p>",
            _table(extreme, ["metric", "run", "value", "outcome", "as expected", "case file"], raw=True),
        ],
    )


def _where_failures_section(records: list[dict], feasible: list[dict], keys: list[str]) -> str:
    """The failure rate of the feasible runs per decile of each drawn field."""
    return _section(
        "where-failures",
        "Where the failures are",
        _where_section(
            records,
            feasible,
            keys,
            failed,
            ("failure", "failures"),
            ("feasible run", "feasible runs"),
            none_hit_line("failures", len(feasible), "feasible runs"),
        ),
    )


def _where_not_feasible_section(records: list[dict], keys: list[str]) -> str:
    """The rate of runs that are not feasible, over all runs, per decile of each drawn field."""
    return _section(
        "where-not-feasible",
        "Where the runs that are not feasible are",
        _where_section(
            records,
            records,
            keys,
            lambda r: r["metrics"] is not None and not r["metrics"]["feasible"],
            ("run not feasible", "runs not feasible"),
            ("run", "runs"),
            f"none: every one of the {len(records)} runs is feasible; the rate of runs that are not is "
            f"below {wilson_interval(0, len(records))[1]:.1%} (95 % upper bound)",
        ),
    )


def _metrics_section(records: list[dict], summary: dict) -> str:
    """Median, p90, p99 and max of every metric over all runs, and their histograms."""
    stats = summary["metrics"]
    metric_rows = [[k, *(f"{v[q]:.4g}" for q in ("median", "p90", "p99", "max"))] for k, v in stats.items()]
    metrics_parts = [_table(metric_rows, ["metric", "median", "p90", "p99", "max"])]
    if metric_rows:
        metrics_parts.append(_img(_histograms(records), "histograms of the metrics"))
    return _section("metrics", "Metrics (all runs)", metrics_parts)


_STYLE = (
    "body{font-family:sans-serif;max-width:1200px;margin:auto;padding:0 1em}"
    "table{border-collapse:collapse;margin:1em 0}"
    "td,th{border:1px solid #ccc;padding:2px 6px;font-size:13px;text-align:left}"
    "td span{display:inline-block;min-width:3.2em;padding:0 2px}img{max-width:100%}"
)  # the report's stylesheet


def report_html(
    spec: CampaignSpec,
    records: list[dict],
    summary: dict,
    feasibility: dict,
    cases: dict[int, Path],
    *,
    title: str = "gripmpc campaign",
) -> str:
    """The page of :func:`write_report` (see there)."""
    feasible, infeasible = feasibility_split(records)
    keys = [k for k in spec.sampled_keys if k != "random_seed"]
    parts = _summary_parts(spec, summary, feasibility, infeasible, title)
    parts.append(_outcomes_section(records, feasible, infeasible))
    parts.append(_not_feasible_section(records, infeasible, feasibility))
    parts.append(_worst_section(records, feasible, infeasible, cases))
    parts.append(_extreme_section(records, cases))
    parts.append(_where_failures_section(records, feasible, keys))
    parts.append(_where_not_feasible_section(records, keys))
    parts.append(_metrics_section(records, summary))
    page = f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>{html.escape(title)}</title>"
    page += f"<style>{_STYLE}</style></head><body>{''.join(parts)}</body></html>"
    return page
