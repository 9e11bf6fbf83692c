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
        not_selected: what the ``settings``/``masses``/``directions`` options left out, handovers per group
            (``"setting 2 (1.8 kg)"``, ``"weight class 1.4 kg"``, ``"reverse"``, ...): found but not read.
        include_hint: the options that would read what ``not_selected`` counts ("" when nothing was left out).
    """

    handovers: list[Handover] = dc.field(default_factory=list)
    skipped: list[tuple[str, str]] = dc.field(default_factory=list)
    skipped_reasons: dict[str, int] = dc.field(default_factory=dict)
    rate_hz: float = RATE_HZ
    path: str = ""
    not_selected: dict[str, int] = dc.field(default_factory=dict)
    include_hint: str = ""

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
        ``grip_giver_hold_n`` (giver's grip at the tare [N]) and ``grip_at_crossing_n`` [N], ``masses_kg``
        (object mass -> handovers, keys as ``"0.8"``; ``"0"`` = unknown), ``not_selected`` and
        ``include_hint`` (see the attributes).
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
        masses = Counter(round(h.mass_kg, 6) for h in hs)
        return {
            "path": self.path,
            "pairs": sorted(per_pair),
            "handovers": len(hs),
            "skipped": len(self.skipped),
            "skipped_reasons": dict(sorted(self.skipped_reasons.items())),
            "rate_hz": float(self.rate_hz),
            "settings": {str(k): v for k, v in sorted(settings.items())},
            "baton_mass_kg": {str(k): SETTING_MASS_KG[k] for k in sorted(settings) if k in SETTING_MASS_KG},
            "masses_kg": {f"{k:g}": v for k, v in sorted(masses.items())},
            "not_selected": dict(self.not_selected),
            "include_hint": self.include_hint,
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
        numbered = [str(p) for p in s["pairs"] if p]
        unnumbered = s["per_pair"].get("0", 0)
        pairs = ", ".join(numbered)
        if unnumbered:
            pairs += (", and " if pairs else "") + (
                f"{unnumbered} handover(s) whose path names no pair (a lone folder or file; pair 0)"
            )
        lines = [
            f"data        {s['path']}",
            f"pairs       {pairs or '-'}",
            f"handovers   {s['handovers']} loaded ({s['directions']['forward']} forward, "
            f"{s['directions']['reverse']} reverse), {s['skipped']} skipped",
        ]
        for reason, count in s["skipped_reasons"].items():
            lines.append(f"  skipped   {count:6d}  {reason}")
        for group, count in s["not_selected"].items():
            lines.append(f"  not read  {count:6d}  {group}")
        if s["include_hint"]:
            lines.append(f"  to read them as well: {s['include_hint']}")
        if s["settings"]:
            parts = []
            for k, v in s["settings"].items():
                mass = s["baton_mass_kg"].get(k)
                name = "none (a weight class or a lone folder)" if k == "0" else k
                parts.append(f"{name} ({mass} kg): {v}" if mass else f"{name}: {v}")
            lines.append(f"settings    {', '.join(parts)}")
        if s["masses_kg"]:
            parts = [f"{'unknown' if k == '0' else k + ' kg'}: {v}" for k, v in s["masses_kg"].items()]
            lines.append(f"masses      {', '.join(parts)}")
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


def _check_options(
    settings: Sequence[int], directions: str, masses: Sequence[float] | None
) -> tuple[set[int], str, set[float] | None]:
    if directions not in DIRECTIONS:
        raise ValueError(f"directions: expected one of {DIRECTIONS}, got {directions!r}")
    try:
        wanted = {int(s) for s in settings}
    except (TypeError, ValueError):
        raise ValueError(f"settings: expected integers, got {settings!r}") from None
    if masses is None:
        return wanted, directions, None
    try:
        kg = {round(float(m), 6) for m in masses}
    except (TypeError, ValueError):
        raise ValueError(f"masses: expected numbers [kg], got {masses!r}") from None
    if not kg or not all(m > 0 for m in kg):
        raise ValueError(f"masses: expected positive masses [kg], got {list(masses)!r}")
    return wanted, directions, kg


def _group(src) -> str:
    """The not-selected group of a handover folder: its setting or weight class."""
    if src.setting:
        return f"setting {src.setting} ({SETTING_MASS_KG.get(src.setting, '?')} kg)"
    return f"weight class {src.mass_kg:g} kg"


def _selected(src, settings: set[int], masses: set[float] | None) -> bool:
    """Whether the settings/masses options keep a handover folder (see :func:`load_handovers`)."""
    mass = round(src.mass_kg, 6)
    if masses is not None and mass and mass not in masses:
        return False
    if src.setting:
        return src.setting in settings
    return not mass or masses is not None  # a weight-class folder only when masses are asked for


def _include_hint(not_selected: Counter, settings: set[int], masses: set[float] | None) -> str:
    """The ``gripmpc`` options that would also read the groups in ``not_selected``."""
    hints = []
    more_settings = sorted({int(g.split()[1]) for g in not_selected if g.startswith("setting ")})
    if more_settings:
        hints.append("--settings " + ",".join(str(k) for k in sorted(settings | set(more_settings))))
    classes = sorted({float(g.split()[2]) for g in not_selected if g.startswith("weight class ")})
    setting_masses = {SETTING_MASS_KG[k] for k in settings | set(more_settings) if k in SETTING_MASS_KG}
    if classes or (masses is not None and more_settings):
        every = sorted(set(masses or ()) | set(classes) | setting_masses)
        hints.append("--masses " + ",".join(f"{m:g}" for m in every))
    if "forward" in not_selected or "reverse" in not_selected:
        hints.append("--directions both")
    return " ".join(hints)


def _read_long_form(path: Path, strict: bool, report: LoadReport, unknown_mass_kg: float) -> list[Handover]:
    """The handovers of a long-form CSV; those of unknown mass get ``unknown_mass_kg`` [kg]."""
    from gripmpc.data.longform import _read_csv

    return [dc.replace(h, mass_kg=h.mass_kg or unknown_mass_kg) for h in _read_csv(path, strict, report.skip)]


def _read_handover(
    src, rate_hz: float, unknown_mass_kg: float, strict: bool, report: LoadReport
) -> Handover | None:
    """One Handovers@RPL source, centred on its crossing; None if it is skipped (counted in ``report``).

    Raises:
        DataError: with ``strict``, if the source is unusable.
    """
    try:
        wrench, grip_giver, grip_taker = read_signals(src)
        return make_handover(
            wrench,
            grip_giver,
            grip_taker,
            rate_hz=rate_hz,
            pair=src.pair,
            source=src.source,
            setting=src.setting,
            reverse=src.reverse,
            mass_kg=src.mass_kg or (0.0 if src.setting else unknown_mass_kg),
        )
    except DataError as e:
        if strict:
            raise
        report.skip(src.source, BAD_FILE, str(e))
    except SkipHandover as e:
        if strict:
            raise DataError(f"{src.source}: {e}") from None
        report.skip(src.source, e.reason, e.detail)
    return None


def load_handovers(
    path: str | Path,
    *,
    settings: Sequence[int] = (1,),
    masses: Sequence[float] | None = None,
    directions: str = "both",
    exclude: Sequence[str] = (),
    strict: bool = False,
    rate_hz: float = RATE_HZ,
    unknown_mass_kg: float = 0.0,
) -> LoadReport:
    """Load handovers from a Handovers@RPL tree, a zip, one handover folder, or a long-form CSV.

    Each handover is centred on its grip crossing (:func:`gripmpc.data.find_crossing`, to a fraction of a
    sample) and resampled to :data:`RATE_HZ`. Handovers without a valid crossing, too short for the learning
    windows (1.25 s before and 583.33 ms after t = 0) or with malformed files are skipped, logged and counted.

    Args:
        path: a ``dataset_pairwise/`` tree (zips or extracted folders), one ``handovers_*.zip``, one handover
            folder (holding ``Wrench_interaction_saved.csv``), or a long-form ``.csv``.
        settings: Handovers@RPL settings to keep (1: 0.8 kg, 2: 1.8 kg, 3: 0.8 kg, vision impaired).
            Handovers whose path names neither a setting nor a weight class (a lone folder, a CSV) are
            always kept.
        masses: object masses [kg] to keep, or None. None reads the published settings only (``settings``),
            never a weight-class folder (``MassX.Ykg``, the synthetic 1.0-2.0 kg batons). Given, it keeps the
            handovers of these masses: weight-class folders and the settings in ``settings`` whose mass is
            listed (``settings=(1, 2), masses=(0.8, 1.4, 1.8)`` reads settings 1 and 2 and ``Mass1.4kg``).
            What the options leave out is counted in ``LoadReport.not_selected``.
        directions: "both", "forward" (``handovers_*``, participant 1 gives) or "reverse"
            (``handovers_reverse_*``).
        exclude: glob patterns; a folder, zip or handover whose path, or any component of it, matches is
            skipped silently (e.g. ``"Pair3"``, ``"*/Setting2/*"``).
        strict: raise on the first unusable handover instead of skipping it.
        rate_hz: sample rate [Hz] of the Handovers@RPL CSVs, which carry no time column (the CSV form has its
            own ``t``). The loaded handovers are always at RATE_HZ.
        unknown_mass_kg: object mass [kg] given to handovers whose path names neither a setting nor a weight
            class (a lone folder such as the real sample, a CSV); 0 leaves it unknown.

    Returns:
        A LoadReport.

    Raises:
        DataError: ``path`` missing, holding no handover data, a bad top-level zip or CSV; with ``strict``,
            the first unusable handover.
        ValueError: bad ``settings`` or ``directions``.
    """
    wanted, directions, kg = _check_options(settings, directions, masses)
    if not unknown_mass_kg >= 0:
        raise ValueError(f"unknown_mass_kg: expected >= 0 kg, got {unknown_mass_kg}")
    if not rate_hz > 0:
        raise ValueError(f"rate_hz: must be > 0, got {rate_hz}")
    path = Path(path)
    if not path.exists():
        raise DataError(f"{path}: no such file or directory")
    report = LoadReport(path=str(path))
    if path.is_file() and path.suffix.lower() == ".csv":
        report.handovers = _read_long_form(path, strict, report, unknown_mass_kg)
        return report

    def bad_zip(zip_path: Path, error: DataError) -> None:
        if strict:
            raise error
        report.skip(str(zip_path), BAD_FILE, str(error))

    found = 0
    not_selected: Counter = Counter()
    for src in iter_sources(path, exclude, on_bad_zip=bad_zip):
        found += 1
        if not _selected(src, wanted, kg):
            not_selected[_group(src)] += 1
            continue
        if (directions == "forward" and src.reverse) or (directions == "reverse" and not src.reverse):
            not_selected["reverse" if src.reverse else "forward"] += 1
            continue
        h = _read_handover(src, rate_hz, unknown_mass_kg, strict, report)
        if h is not None:
            report.handovers.append(h)
    report.not_selected = dict(sorted(not_selected.items()))
    report.include_hint = _include_hint(not_selected, wanted, kg)
    if found == 0 and not report.skipped:
        raise DataError(
            f"{path}: no handover data found (expected a Handovers@RPL tree, a handovers_*.zip, a folder "
            "with Wrench_interaction_saved.csv, or a long-form .csv)"
        )
    return report
