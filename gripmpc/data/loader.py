"""One entry point for every data source: :func:`load_handovers` and its :class:`LoadReport`."""

from __future__ import annotations

import dataclasses as dc
import logging
from collections import Counter
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from gripmpc.data.crossing import SkipHandover, make_handover
from gripmpc.data.handover import RATE_HZ, DataError, Handover
from gripmpc.data.rpl import SETTING_MASS_KG, iter_sources, read_signals

log = logging.getLogger(__name__)

BAD_FILE = "unreadable file"
"""Skip reason of a handover whose files are missing or malformed (the detail names file, line, column)."""

DIRECTIONS = ("both", "forward", "reverse")


@dc.dataclass
class LoadReport:
    """What :func:`load_handovers` found.

    Attributes:
        handovers: the usable handovers, each centred on its grip crossing and at :data:`RATE_HZ`.
        skipped: (source, reason) of every unusable handover; the reason starts with one of the keys of
            ``skipped_reasons`` and may add a detail after ``": "``.
        skipped_reasons: reason -> count (e.g. ``"no valid grip crossing"``, ``"unreadable file"``).
        rate_hz: sample rate [Hz] of ``handovers``.
        path: what was loaded.
    """

    handovers: list[Handover] = dc.field(default_factory=list)
    skipped: list[tuple[str, str]] = dc.field(default_factory=list)
    skipped_reasons: dict[str, int] = dc.field(default_factory=dict)
    rate_hz: float = RATE_HZ
    path: str = ""

    def skip(self, source: str, reason: str, detail: str = "") -> None:
        """Record one unusable handover (and log a warning)."""
        self.skipped.append((source, f"{reason}: {detail}" if detail else reason))
        self.skipped_reasons[reason] = self.skipped_reasons.get(reason, 0) + 1
        log.warning("skipped %s: %s%s", source, reason, f": {detail}" if detail else "")

    def summary(self) -> dict:
        """JSON-ready summary (the object ``gripmpc data info --json`` prints).

        Keys: ``path``, ``pairs`` (sorted ints), ``handovers``, ``skipped``, ``skipped_reasons``, ``rate_hz``,
        ``settings`` (setting -> handovers), ``directions`` (forward/reverse counts), ``per_pair``
        (pair -> handovers, keys as strings), ``duration_s`` (min/median/max of the handovers' lengths [s]),
        ``before_s`` / ``after_s`` (min/median of the span before and after t = 0 [s]) and the medians of
        ``grip_giver_hold_n`` (giver's grip at the tare [N]) and ``grip_at_crossing_n`` [N].
        """
        hs = self.handovers
        durations = np.array([h.t[-1] - h.t[0] for h in hs]) if hs else np.zeros(0)
        before = np.array([-h.t[0] for h in hs]) if hs else np.zeros(0)
        after = np.array([h.t[-1] for h in hs]) if hs else np.zeros(0)

        def stats(x: np.ndarray) -> dict | None:
            if len(x) == 0:
                return None
            return {"min": float(x.min()), "median": float(np.median(x)), "max": float(x.max())}

        grip_hold = [float(h.grip_giver[max(0, h.hold_end_index - 12) : h.hold_end_index].mean()) for h in hs]
        at_zero = [float(h.grip_giver[h.zero_index]) for h in hs]
        per_pair = Counter(h.pair for h in hs)
        settings = Counter(h.setting for h in hs)
        return {
            "path": self.path,
            "pairs": sorted(per_pair),
            "handovers": len(hs),
            "skipped": len(self.skipped),
            "skipped_reasons": dict(sorted(self.skipped_reasons.items())),
            "rate_hz": float(self.rate_hz),
            "settings": {str(k): v for k, v in sorted(settings.items())},
            "baton_mass_kg": {str(k): SETTING_MASS_KG[k] for k in sorted(settings) if k in SETTING_MASS_KG},
            "directions": {"forward": sum(not h.reverse for h in hs), "reverse": sum(h.reverse for h in hs)},
            "per_pair": {str(k): v for k, v in sorted(per_pair.items())},
            "duration_s": stats(durations),
            "before_s": stats(before),
            "after_s": stats(after),
            "grip_giver_hold_n": float(np.median(grip_hold)) if hs else None,
            "grip_at_crossing_n": float(np.median(at_zero)) if hs else None,
        }

    def format_summary(self) -> str:
        """Human-readable table of :meth:`summary`."""
        s = self.summary()
        lines = [
            f"data        {s['path']}",
            f"pairs       {', '.join(str(p) if p else '0 (unknown)' for p in s['pairs']) or '-'}",
            f"handovers   {s['handovers']} loaded ({s['directions']['forward']} forward, "
            f"{s['directions']['reverse']} reverse), {s['skipped']} skipped",
        ]
        for reason, count in s["skipped_reasons"].items():
            lines.append(f"  skipped   {count:6d}  {reason}")
        if s["settings"]:
            parts = []
            for k, v in s["settings"].items():
                mass = s["baton_mass_kg"].get(k)
                parts.append(f"{k} ({mass} kg): {v}" if mass else f"{k} (unknown): {v}")
            lines.append(f"settings    {', '.join(parts)}")
        lines.append(f"rate        {s['rate_hz']:g} Hz")
        if s["duration_s"]:
            d, b, a = s["duration_s"], s["before_s"], s["after_s"]
            lines.append(
                f"duration    {d['min']:.2f} / {d['median']:.2f} / {d['max']:.2f} s (min / median / max)"
            )
            lines.append(f"around t=0  {b['min']:.2f} s before, {a['min']:.2f} s after (shortest)")
            lines.append(
                f"grip        giver hold {s['grip_giver_hold_n']:.1f} N, "
                f"at crossing {s['grip_at_crossing_n']:.1f} N (medians)"
            )
        if s["per_pair"]:
            lines.append("per pair    " + ", ".join(f"{k}: {v}" for k, v in s["per_pair"].items()))
        return "\n".join(lines)


def _check_options(settings: Sequence[int], directions: str) -> tuple[set[int], str]:
    if directions not in DIRECTIONS:
        raise ValueError(f"directions: expected one of {DIRECTIONS}, got {directions!r}")
    try:
        wanted = {int(s) for s in settings}
    except (TypeError, ValueError):
        raise ValueError(f"settings: expected integers, got {settings!r}") from None
    return wanted, directions


def load_handovers(
    path: str | Path,
    *,
    settings: Sequence[int] = (1,),
    directions: str = "both",
    exclude: Sequence[str] = (),
    strict: bool = False,
    rate_hz: float = RATE_HZ,
) -> LoadReport:
    """Load handovers from a Handovers@RPL tree, a zip, one handover folder, or a long-form CSV.

    Each handover is centred on its grip crossing (:func:`gripmpc.data.find_crossing`, to a fraction of a
    sample) and resampled to :data:`RATE_HZ`. Handovers without a valid crossing, too short for the learning
    windows (1.25 s before and 583.33 ms after t = 0) or with malformed files are skipped, logged and counted.

    Args:
        path: a ``dataset_pairwise/`` tree (zips or extracted folders), one ``handovers_*.zip``, one handover
            folder (holding ``Wrench_interaction_saved.csv``), or a long-form ``.csv``.
        settings: Handovers@RPL settings to keep (1: 0.8 kg, 2: 1.8 kg, 3: 0.8 kg, vision impaired).
            Handovers whose path names no setting (a lone folder, a CSV) are always kept.
        directions: "both", "forward" (``handovers_*``, participant 1 gives) or "reverse"
            (``handovers_reverse_*``).
        exclude: glob patterns; a folder, zip or handover whose path, or any component of it, matches is
            skipped silently (e.g. ``"Pair3"``, ``"*/Setting2/*"``).
        strict: raise on the first unusable handover instead of skipping it.
        rate_hz: sample rate [Hz] of the Handovers@RPL CSVs, which carry no time column (the CSV form has its
            own ``t``). The loaded handovers are always at RATE_HZ.

    Returns:
        A LoadReport.

    Raises:
        DataError: ``path`` missing, holding no handover data, a bad top-level zip or CSV; with ``strict``,
            the first unusable handover.
        ValueError: bad ``settings`` or ``directions``.
    """
    wanted, directions = _check_options(settings, directions)
    if not rate_hz > 0:
        raise ValueError(f"rate_hz: must be > 0, got {rate_hz}")
    path = Path(path)
    if not path.exists():
        raise DataError(f"{path}: no such file or directory")
    report = LoadReport(path=str(path))
    if path.is_file() and path.suffix.lower() == ".csv":
        from gripmpc.data.longform import _read_csv

        report.handovers = _read_csv(path, strict, report.skip)
        return report

    def bad_zip(zip_path: Path, error: DataError) -> None:
        if strict:
            raise error
        report.skip(str(zip_path), BAD_FILE, str(error))

    found = 0
    for src in iter_sources(path, exclude, on_bad_zip=bad_zip):
        found += 1
        if src.setting and src.setting not in wanted:
            continue
        if (directions == "forward" and src.reverse) or (directions == "reverse" and not src.reverse):
            continue
        try:
            wrench, grip_giver, grip_taker = read_signals(src)
            h = make_handover(
                wrench,
                grip_giver,
                grip_taker,
                rate_hz=rate_hz,
                pair=src.pair,
                source=src.source,
                setting=src.setting,
                reverse=src.reverse,
            )
        except DataError as e:
            if strict:
                raise
            report.skip(src.source, BAD_FILE, str(e))
            continue
        except SkipHandover as e:
            if strict:
                raise DataError(f"{src.source}: {e}") from None
            report.skip(src.source, e.reason, e.detail)
            continue
        report.handovers.append(h)
    if found == 0 and not report.skipped:
        raise DataError(
            f"{path}: no handover data found (expected a Handovers@RPL tree, a handovers_*.zip, a folder "
            "with Wrench_interaction_saved.csv, or a long-form .csv)"
        )
    return report
