"""The verdict of one handover: its outcome class and its metrics, from the raw signals of the run.

numpy only (and the no-slip floor of :mod:`gripmpc.control.grasp`): no pydrake, no torch, nothing from
``gripmpc.systems``. The input is a mapping of named arrays, the ``signals.npz`` schema (an ``np.load`` result
works as it is), so the same code judges a simulated run, a recorded one, or signals built by hand::

    from gripmpc.outcome import judge
    verdict = judge(np.load("signals.npz"))
    print(verdict.outcome, verdict.reason)          # e.g. "yanked", "baton slid 36.2 mm through the ..."

Frames: W world (z up), G the giver's grasp frame (y_G its squeeze axis), H the taker's grasp frame (it only
translates; its squeeze axis is y_W). B is the baton's body frame (origin at its centre of mass).

Terms (all thresholds are :class:`JudgeConfig` fields):
    rest window: the samples with t >= t[-1] - rest_window.
    a hand touches throughout / not at all: its contact flag is set on every / no sample of the rest window.
    share carried by a hand: the vertical component of the force its fingers apply to the baton, in W,
        divided by the baton's weight m g (:func:`giver_load_share`, :func:`taker_load_share`), averaged over
        the rest window.
    at rest relative to a hand: over the rest window, the speed relative to that hand's frame (G or H) of the
        baton's centre and of the baton's material points at that hand's grasp points (the giver's pad points;
        the origin of H), all taken at the start of the rest window, stays <= rest_speed. Speeds are the
        derivatives (below) of the relative positions. Rotation counts: a baton swinging about the grasp is
        not at rest. The window is the last rest_window seconds by the time stamps, not the final sample: a
        baton that slid until just before the end is not at rest.
    derivative, smoothed: every derivative (the speeds "at rest", the baton's acceleration and jerk) and every
        moving average (also the taker's pull) is taken on a uniform time grid. The signal is interpolated
        linearly at t[0] + k dt, dt the median step of ``t`` (at least half the mean step), smoothed by a
        centred moving average over the odd number of grid samples nearest filter_window / dt (shrunk
        symmetrically at the ends, so it never lags), differentiated by central differences
        (``np.gradient``, one-sided at the ends), and interpolated back at the time stamps. Why resample
        rather than difference the samples: the samples are values of a continuous motion at their real
        time stamps, and linear interpolation is that motion to first order, so a derivative on the grid is
        a real change over a real time dt. A sample a rounding error after another (a repeated publish)
        changes nothing on the grid, and stamps jittered by a fraction of a step change it by that fraction
        of one step's change: neither can turn one step's change into a near-infinite rate, as a difference
        over the near-zero step would. The moving average spans filter_window seconds whatever the sampling,
        where one over a fixed number of raw samples would span a time that depends on it. An evenly sampled
        run's grid is its own time stamps: nothing is interpolated.

Outcome classes, decided in this order (the first that applies is the outcome):
    1. ``dropped``: ``lowest_baton_drop_m`` > drop_height (the centre went that far below its height at the
       first sample at ANY time, even if it was caught later), or in the rest window the baton touches neither
       hand (no contact flag set on any sample), or ``free_fall_mm`` > free_fall_mm (it fell that far while it
       touched neither hand: let go before anyone held it, then caught lower down).
    2. ``yanked``: ``max_slip_mm`` > yank_slip_mm (dragged through the giver's fingers).
    3. ``sunk``: ``taker_slip_mm`` > sink_slip_mm (slid in the taker's hand), or at the end the taker touches
       throughout, the giver not at all, and the baton is not at rest relative to H (sliding out).
    4. ``transferred``: the taker touches throughout, the giver not at all, the taker carries at least
       carry_fraction of the weight, and the baton is at rest relative to H.
    5. ``kept``: the giver touches throughout, the taker not at all, the giver carries at least carry_fraction
       of the weight, and the baton is at rest relative to G (the giver still holds it, e.g. after an abort).
    6. ``stuck``: the fallback for every other run in which the baton is still held: both hands still touch
       (no transfer), a lone holder that does not carry the weight, a baton still moving in the giver's hand,
       or contacts that come and go in the rest window. Its ``reason`` says which, and that it is the
       fallback.
A baton still moving relative to its holder at the end is never ``transferred`` or ``kept``.

Metrics (``Verdict.metrics``, JSON-ready; judged over the whole run unless stated; None = not applicable):
    outcome; transferred, dropped (bools: outcome == "transferred" / "dropped").
    max_slip_mm: largest tangential (x_G, z_G) displacement in G, rotation included, of the baton's material
        points that lay at the giver's pad points (``giver_pad_points_G``) at the reference sample, over the
        later samples at which the giver holds it [mm]; "holds" = contact flag set, ``giver_squeeze`` >=
        slip_min_squeeze (0.5 N: a pad that merely brushes the baton as the fingers open drags nothing), and
        ``grip_command`` and ``grip_applied`` >= slip_min_squeeze (once the giver commands less, its fingers
        are opening: the baton leaving them is the release, not a drag; once its fingers apply less, a larger
        pad force is the baton pressing into an open finger as the taker lifts or turns it, not the giver's
        grip). The reference sample is the first such sample from
        settle_time after the first sample on. Motion along y_G is pad compression, not slip.
    taker_slip_mm: the same in H for the material point at H's origin at the taker's reference sample, over
        the later samples at which the taker touches while the giver no longer holds the baton (its squeeze
        below slip_min_squeeze), tangential to y_W [mm]. The reference is the first such sample after the
        taker has touched without a break for settle_time. A taker's fingers sliding along a baton the giver
        still holds (a weak taker tugging) is not the baton sinking in the taker's hand.
    final_relative_speed: the largest speed [m/s] in the rest window relative to the lone holder (see "at
        rest"); None unless exactly one hand touches throughout and the other not at all.
    min_no_slip_margin_n: min of ``giver_squeeze - min_no_slip_grip(F_G, mu, 1)`` [N] over the samples at
        which the giver carries load (``||giver_force_on_baton_W|| > load_fraction m g``), F_G the giver's
        force on the baton in G; the plant's own squeeze, not the actuator's model. After release starts the
        giver lowers its grip on purpose (it yields to the taker's pull or lift, and lets go once the taker
        carries the baton), so the margin may then go negative by design;
        min_no_slip_margin_before_release_n is the same over the samples before release starts, while the
        giver must hold.
    release_start_s: time of the first sample with ``release >= 0.5``.
    release_duration_ms: from release_start_s to the last sample at which the giver touches (None if the giver
        touches at the last sample, or lost the baton before the release fired).
    first_taker_contact_s, last_giver_contact_s: times of those samples.
    transfer_time_ms: first taker contact to last giver contact (None unless the giver lets go after the taker
        first touched).
    shared_hold_ms: total time both hands touch (each sample counts until the next one).
    taker_pull_peak_n: over the samples at which both hands touch, the largest
        ``||(F_x, F_y, max(F_z - m g, 0))||`` [N] of F = taker_force_on_baton_W smoothed (see "derivative"
        above): the taker's tug beyond carrying the weight (horizontal
        pull, plus any lift beyond m g). A tug lasts; the few-millisecond impact of a finger that closes on
        the baton, which a sample may or may not catch, is not one.
    baton_accel_peak [m/s^2], baton_jerk_peak [m/s^3]: ``baton_velocity_W`` smoothed and differentiated on
        the uniform grid (see "derivative" above); the acceleration smoothed the same way before the second
        difference; both interpolated back at the time stamps. Peak of the norm over the handover: the
        samples from settle_time on,
        from the taker's first contact to ``aftermath`` after the giver's last contact (the whole run after
        settle_time if the taker never touches), so the taker's own carrying motion afterwards does not count.
    giver_load_share_final, taker_load_share_final: share of the weight carried, mean over the rest window.
    final_baton_height_m: baton centre z_W at the last sample; lowest_baton_drop_m: its height at the first
        sample minus its lowest height [m].
    free_fall_mm: how far the baton fell while it touched neither hand, summed over every run of samples
        with no contact flag set that follows a sample with one set: its height at that last touching sample
        minus its lowest height from the run's first sample to the next touching sample (the end, if none),
        when that is positive [mm]. A baton nobody touches is in free fall, whatever its height against the
        start: this counts the fall of a baton let go before the taker held it and caught lower down, which
        ``lowest_baton_drop_m`` misses when the catch comes within drop_height, or after a lift. A contact
        that chatters for a sample loses about g dt^2 / 2 (0.34 mm at 120 Hz).
    baton_mass [kg], mu [-]: as given in the signals.
"""

import dataclasses as dc
import math
from collections.abc import Mapping

import numpy as np

from gripmpc.control.grasp import no_slip_floor, parallel_jaw

__all__ = [
    "OUTCOMES",
    "SAMPLED_SIGNALS",
    "CONSTANT_SIGNALS",
    "OPTIONAL_SIGNALS",
    "JudgeConfig",
    "Verdict",
    "judge",
    "validate_signals",
    "giver_load_share",
    "taker_load_share",
]

OUTCOMES = ("transferred", "kept", "dropped", "yanked", "stuck", "sunk")
"""Every outcome class :func:`judge` can return."""

SAMPLED_SIGNALS = {
    "t": (),
    "baton_position_W": (3,),
    "baton_rotation_W": (3, 3),
    "baton_velocity_W": (3,),
    "gripper_position_W": (3,),
    "gripper_rotation_W": (3, 3),
    "taker_hand_position_W": (3,),
    "giver_in_contact": (),
    "taker_in_contact": (),
    "giver_force_on_baton_W": (3,),
    "taker_force_on_baton_W": (3,),
    "giver_squeeze": (),
    "grip_command": (),
    "grip_applied": (),
    "taker_grip": (),
    "wrench_G": (6,),
    "release": (),
}
"""Signals sampled at the times ``t``: key -> shape of one sample (the array is ``(n, *shape)``)."""

CONSTANT_SIGNALS = {"giver_pad_points_G": (None, 3), "baton_mass": (), "mu": (), "gravity": ()}
"""Constants of the run: key -> shape (None = any length >= 1)."""

OPTIONAL_SIGNALS = ("taker_phase", "grip_reference", "giver_load_share", "controller_status")
"""Signals a recorded run may add, sampled at ``t``: not judged, but one sample per time stamp if present."""

_FLAGS = ("giver_in_contact", "taker_in_contact")
_NAN_ALLOWED = ("wrench_G",)  # the wrist sensor may drop samples
_ROTATIONS = ("baton_rotation_W", "gripper_rotation_W")
_ROTATION_TOL = 1e-4  # |R^T R - I| and |det R - 1| allowed (float32 recordings)
_TIME_TOL = 1e-9  # [s] rounding allowance at the edges of time windows


@dc.dataclass(frozen=True)
class JudgeConfig:
    """Thresholds of the outcome classes and metrics (see the module docstring for how each is used)."""

    yank_slip_mm: float = 2.0  # [mm] dragged more than this through the giver's fingers -> yanked
    sink_slip_mm: float = 10.0  # [mm] slid more than this in the taker's hand -> sunk
    drop_height: float = 0.1  # [m] centre more than this below its start height at any time -> dropped
    # [mm] fell more than this in all while touching neither hand -> dropped: as far as a slide in the taker's
    # hand that is sunk (sink_slip_mm), and some 20 times the sub-millimetre fall of a contact that chatters
    free_fall_mm: float = 10.0
    rest_speed: float = 0.01  # [m/s] faster than this relative to the holding hand at the end = not at rest
    rest_window: float = 0.1  # [s] the end state is judged over the last this-many seconds, > 0
    carry_fraction: float = 0.5  # [-] at the end the lone holder carries at least this share of the weight
    settle_time: float = 0.1  # [s] initial settling: giver slip from t[0] + this, taker's after this contact
    filter_window: float = 0.025  # [s] moving-average width before each differentiation (accel, jerk)
    load_fraction: float = 0.05  # [-] the giver carries load while ||its force on the baton|| > this * m g
    aftermath: float = 0.25  # [s] accel/jerk are judged up to this long after the giver's last contact
    # [N] giver slip counts only while giver_squeeze and grip_command are >= this: a pad that brushes the
    # baton with less (its fingers opening) can exert at most mu times as much friction, and drags nothing;
    # taker slip (sinking) counts only while the giver squeezes less
    slip_min_squeeze: float = 0.5


@dc.dataclass(frozen=True)
class Verdict:
    """The judged outcome of one run.

    Attributes:
        outcome: one of :data:`OUTCOMES`.
        metrics: JSON-ready dict (floats, None, bools, the outcome string); see the module docstring.
        reason: one sentence saying why, with the numbers.
    """

    outcome: str
    metrics: dict
    reason: str


def validate_signals(signals: Mapping) -> None:
    """Check that ``signals`` follows the schema (keys, shapes, lengths, finiteness, rotations, constants).

    Args:
        signals: mapping of key -> array (a dict, or an ``np.load("signals.npz")`` result); extra keys are
            ignored. See :data:`SAMPLED_SIGNALS` and :data:`CONSTANT_SIGNALS`.

    Raises:
        ValueError: naming the key and what is wrong: missing, not numeric, wrong shape or length (against
            ``t``; also an :data:`OPTIONAL_SIGNALS` key that is present), NaN or inf (NaN is allowed in
            ``wrench_G`` only), a flag that is not 0/1, a matrix that is not a rotation, a constant that is
            not > 0, or ``t`` not strictly increasing (a repeated time stamp included).
    """
    _read(signals, (*SAMPLED_SIGNALS, *CONSTANT_SIGNALS, *OPTIONAL_SIGNALS))


def giver_load_share(signals: Mapping) -> np.ndarray:
    """(n,) share of the baton's weight the giver's fingers carry: ``giver_force_on_baton_W[:, 2] / (m g)``.

    Raises:
        ValueError: if one of ``giver_force_on_baton_W``, ``baton_mass``, ``gravity`` (or ``t``) is unusable.
    """
    s = _read(signals, ("giver_force_on_baton_W", "baton_mass", "gravity"))
    return s["giver_force_on_baton_W"][:, 2] / (s["baton_mass"] * s["gravity"])


def taker_load_share(signals: Mapping) -> np.ndarray:
    """(n,) share of the baton's weight the taker's fingers carry: ``taker_force_on_baton_W[:, 2] / (m g)``.

    Raises:
        ValueError: if one of ``taker_force_on_baton_W``, ``baton_mass``, ``gravity`` (or ``t``) is unusable.
    """
    s = _read(signals, ("taker_force_on_baton_W", "baton_mass", "gravity"))
    return s["taker_force_on_baton_W"][:, 2] / (s["baton_mass"] * s["gravity"])


def judge(signals: Mapping, config: JudgeConfig = JudgeConfig()) -> Verdict:
    """Judge one run: its outcome class, the reason and the metrics (see the module docstring).

    Args:
        signals: the run's signals (the ``signals.npz`` schema; see :func:`validate_signals`).
        config: thresholds.

    Raises:
        ValueError: naming the key of a bad signal, or the field of a bad ``config``.
    """
    _check_config(config)
    s = _read(signals, (*SAMPLED_SIGNALS, *CONSTANT_SIGNALS, *OPTIONAL_SIGNALS))
    t, giver, taker = s["t"], s["giver_in_contact"], s["taker_in_contact"]
    weight = s["baton_mass"] * s["gravity"]
    z = s["baton_position_W"][:, 2]
    end = t >= t[-1] - config.rest_window - _TIME_TOL  # (n,) the rest window
    giver_share = giver_load_share(s)[end].mean()
    taker_share = taker_load_share(s)[end].mean()

    max_slip = _giver_slip_mm(s, config)
    taker_slip = _taker_slip_mm(s, config)
    release = _release_and_transfer(s)
    accel, jerk = _accel_jerk_peaks(s, config)
    both = giver & taker
    pull = _taker_pull(s, config, weight)

    giver_holds = bool(giver[end].all() and not taker[end].any())
    taker_holds = bool(taker[end].all() and not giver[end].any())
    speed = _holder_speed(s, end, config, giver_holds=giver_holds, taker_holds=taker_holds)

    metrics = {
        "outcome": None,
        "transferred": None,
        "dropped": None,
        "max_slip_mm": max_slip,
        "taker_slip_mm": taker_slip,
        "final_relative_speed": speed,
        "min_no_slip_margin_n": _min_no_slip_margin(s, config),
        "min_no_slip_margin_before_release_n": _min_no_slip_margin(s, config, before_release=True),
        **release,
        "shared_hold_ms": float(np.sum(np.diff(t)[both[:-1]]) * 1e3),
        "taker_pull_peak_n": float(pull[both].max()) if both.any() else None,
        "baton_accel_peak": accel,
        "baton_jerk_peak": jerk,
        "giver_load_share_final": float(giver_share),
        "taker_load_share_final": float(taker_share),
        "final_baton_height_m": float(z[-1]),
        "lowest_baton_drop_m": float(z[0] - z.min()),
        "free_fall_mm": _free_fall_mm(z, giver | taker),
        "baton_mass": float(s["baton_mass"]),
        "mu": float(s["mu"]),
    }
    outcome, reason = _classify(
        metrics,
        config,
        touches_nothing=not (giver[end].any() or taker[end].any()),
        both_touch=bool(giver[end].all() and taker[end].all()),
        giver_holds=giver_holds,
        taker_holds=taker_holds,
        lowest_at=float(t[np.argmin(z)]),
    )
    metrics.update(outcome=outcome, transferred=outcome == "transferred", dropped=outcome == "dropped")
    return Verdict(outcome=outcome, metrics=metrics, reason=reason)


def _taker_pull(s: dict, c: JudgeConfig, weight: float) -> np.ndarray:
    """(n,) the taker's pull on the baton [N]: its smoothed force in W, less the weight ``weight`` [N] it
    may lift (horizontal parts and the upward part beyond the weight)."""
    F_t = _smoothed(s["taker_force_on_baton_W"], s["t"], c.filter_window)
    return np.linalg.norm(np.c_[F_t[:, :2], np.maximum(F_t[:, 2] - weight, 0.0)], axis=1)  # (n,)


def _holder_speed(
    s: dict, end: np.ndarray, c: JudgeConfig, *, giver_holds: bool, taker_holds: bool
) -> float | None:
    """The baton's speed [m/s] relative to the hand that alone holds it in the rest window ``end`` (None:
    no single holder)."""
    if taker_holds:
        return _speed_relative_to(s, "H", end, c)
    if giver_holds:
        return _speed_relative_to(s, "G", end, c)
    return None


def _classify(
    m: dict,
    c: JudgeConfig,
    *,
    touches_nothing: bool,
    both_touch: bool,
    giver_holds: bool,
    taker_holds: bool,
    lowest_at: float,
) -> tuple[str, str]:
    """The outcome class and its reason, in the order of the module docstring.

    Args:
        m: the metrics so far.
        c: thresholds.
        touches_nothing: no contact flag is set in the rest window.
        both_touch: both hands touch throughout the rest window.
        giver_holds, taker_holds: that hand touches throughout the rest window, the other not at all.
        lowest_at: time [s] of the baton's lowest height.
    """
    drop, speed = m["lowest_baton_drop_m"], m["final_relative_speed"]
    window = f"in the last {c.rest_window:g} s"
    if drop > c.drop_height:
        return "dropped", (
            f"baton centre fell {drop:.3f} m below its starting height (lowest at t = {lowest_at:.3f} s; "
            f"> {c.drop_height:g} m)"
        )
    if touches_nothing:
        return "dropped", f"{window} the baton touches neither hand"
    if m["free_fall_mm"] > c.free_fall_mm:
        return "dropped", (
            f"baton fell {m['free_fall_mm']:.1f} mm while it touched neither hand (> {c.free_fall_mm:g} mm), "
            "though it was caught"
        )
    if m["max_slip_mm"] is not None and m["max_slip_mm"] > c.yank_slip_mm:
        return (
            "yanked",
            f"baton slid {m['max_slip_mm']:.1f} mm through the giver's fingers (> {c.yank_slip_mm:g} mm)",
        )
    if m["taker_slip_mm"] is not None and m["taker_slip_mm"] > c.sink_slip_mm:
        return "sunk", f"baton slid {m['taker_slip_mm']:.1f} mm in the taker's hand (> {c.sink_slip_mm:g} mm)"
    moving = speed is not None and speed > c.rest_speed
    if taker_holds and moving:
        return "sunk", (
            f"{window} the taker alone holds the baton but it still moves at {speed:.3f} m/s relative to the "
            f"hand (its centre or its point at the grasp; > {c.rest_speed:g} m/s)"
        )
    for holds, hand, share, outcome in (
        (taker_holds, "taker", m["taker_load_share_final"], "transferred"),
        (giver_holds, "giver", m["giver_load_share_final"], "kept"),
    ):
        if not holds:
            continue
        if moving:
            return "stuck", (
                f"fallback: {window} the {hand} alone holds the baton but it still moves at {speed:.3f} m/s "
                f"relative to the hand (> {c.rest_speed:g} m/s)"
            )
        if share < c.carry_fraction:
            return "stuck", (
                f"fallback: {window} the {hand} alone touches the baton but carries {share:.0%} of its "
                f"weight (< {c.carry_fraction:.0%})"
            )
        return outcome, (
            f"{window} the {hand} alone holds the baton, carries {share:.0%} of its weight "
            f"(>= {c.carry_fraction:.0%}), at rest ({speed:.4f} m/s <= {c.rest_speed:g} m/s)"
        )
    if both_touch:
        return "stuck", f"fallback: {window} both hands still touch the baton (no transfer)"
    return "stuck", f"fallback: {window} the hands' contacts with the baton come and go (no single holder)"


def _check_config(c: JudgeConfig) -> None:
    for field in dc.fields(c):
        value = getattr(c, field.name)
        if (
            isinstance(value, bool)
            or not isinstance(value, int | float)
            or not math.isfinite(value)
            or value < 0
        ):
            raise ValueError(f"JudgeConfig.{field.name}: must be a finite number >= 0, got {value!r}")
    if c.rest_window <= 0:
        raise ValueError(f"JudgeConfig.rest_window: must be > 0 [s], got {c.rest_window!r}")
    if c.carry_fraction > 1:
        raise ValueError(f"JudgeConfig.carry_fraction: must be <= 1, got {c.carry_fraction!r}")


def _read(signals: Mapping, keys) -> dict:
    """Validated float (or bool, for the flags) arrays of ``keys`` and of ``t``; see validate_signals."""
    t = _array(signals, "t")
    if t.ndim != 1 or t.shape[0] < 2:
        raise ValueError(f"t: expected shape (n,) with n >= 2, got {t.shape}")
    _require_finite("t", t)
    steps = np.diff(t)
    if not (steps > 0).all():
        k = int(np.argmax(steps <= 0)) + 1
        raise ValueError(
            f"t: must increase strictly, but t[{k}] = {float(t[k])!r} <= t[{k - 1}] = {float(t[k - 1])!r}"
        )
    n = t.shape[0]
    out = {"t": t}
    for key in keys:
        if key == "t":
            continue
        if key in OPTIONAL_SIGNALS:
            if key in signals and np.shape(signals[key])[:1] != (n,):
                raise ValueError(f"{key}: has shape {np.shape(signals[key])} but t has {n} samples")
            continue
        value = _array(signals, key)
        if key in SAMPLED_SIGNALS:
            expected = (n, *SAMPLED_SIGNALS[key])
            if value.ndim >= 1 and value.shape[0] != n:
                raise ValueError(f"{key}: has {value.shape[0]} samples but t has {n}")
            if value.shape != expected:
                raise ValueError(f"{key}: expected shape {expected}, got {value.shape}")
        else:
            expected = CONSTANT_SIGNALS[key]
            if value.ndim != len(expected) or any(
                e is not None and e != v for e, v in zip(expected, value.shape, strict=True)
            ):
                raise ValueError(f"{key}: expected shape {expected} (None = any), got {value.shape}")
            if value.size == 0:
                raise ValueError(f"{key}: is empty")
        if key in _FLAGS:
            value = _flag(key, value)
        else:
            _require_finite(key, value, nan_ok=key in _NAN_ALLOWED)
        if key in _ROTATIONS:
            _require_rotations(key, value)
        if key in ("baton_mass", "mu", "gravity") and not value > 0:
            raise ValueError(f"{key}: must be > 0, got {float(value)!r}")
        out[key] = value
    return out


def _array(signals: Mapping, key: str) -> np.ndarray:
    if key not in signals:
        raise ValueError(f"{key}: missing from the signals")
    value = np.asarray(signals[key])
    if value.dtype == bool:
        return value
    try:
        return value.astype(float)
    except (TypeError, ValueError) as e:
        raise ValueError(f"{key}: not numeric (dtype {value.dtype})") from e


def _require_finite(key: str, value: np.ndarray, *, nan_ok: bool = False) -> None:
    bad = ~np.isfinite(value)
    if nan_ok:
        bad &= ~np.isnan(value)
    if bad.any():
        where = np.argwhere(bad)[0]
        kind = "inf" if nan_ok else "NaN or inf"
        raise ValueError(f"{key}: contains {kind} (first at index {tuple(int(i) for i in where)})")


def _flag(key: str, value: np.ndarray) -> np.ndarray:
    if value.dtype == bool:
        return value
    if not np.isin(value, (0.0, 1.0)).all():
        raise ValueError(f"{key}: must be boolean (0/1), got values {np.unique(value)[:5]}")
    return value.astype(bool)


def _require_rotations(key: str, R: np.ndarray) -> None:
    error = np.abs(np.einsum("nki,nkj->nij", R, R) - np.eye(3)).max(axis=(1, 2))
    det = np.linalg.det(R)
    bad = (error > _ROTATION_TOL) | (np.abs(det - 1.0) > _ROTATION_TOL)
    if bad.any():
        k = int(np.argmax(bad))
        raise ValueError(
            f"{key}: sample {k} is not a rotation matrix (|R^T R - I| = {error[k]:.2g}, det {det[k]:.4g})"
        )


def _baton_in(s: dict, frame: str) -> tuple[np.ndarray, np.ndarray]:
    """(n, 3) position and (n, 3, 3) rotation of the baton B in ``frame``: "G" (gripper) or "H" (hand).

    G: R_GB = R_WG^T R_WB, p_GB = R_WG^T (p_WB - p_WG). H only translates: R_HB = R_WB, p_HB = p_WB - p_WH.
    """
    p_WB, R_WB = s["baton_position_W"], s["baton_rotation_W"]
    if frame == "H":
        return p_WB - s["taker_hand_position_W"], R_WB
    R_WG = s["gripper_rotation_W"]
    p_GB = np.einsum("nji,nj->ni", R_WG, p_WB - s["gripper_position_W"])
    return p_GB, np.einsum("nji,njk->nik", R_WG, R_WB)


def _material_points(p_FB: np.ndarray, R_FB: np.ndarray, k: int, points_F: np.ndarray) -> np.ndarray:
    """(n, m, 3) positions in F over time of the baton's material points that lay at ``points_F`` (m, 3) at k.

    Each point is fixed in B at sample k, p_B = R_FB[k]^T (p_F - p_FB[k]), then moved with the baton's pose.
    """
    p_B = (points_F - p_FB[k]) @ R_FB[k]  # (m, 3): rows of R^T (p - p_FB)
    return p_FB[:, None, :] + np.einsum("nij,mj->nmi", R_FB, p_B)


def _tangential_slip_mm(p_FB, R_FB, k: int, points_F: np.ndarray, touching: np.ndarray) -> float:
    """Largest displacement [mm], without its y component, of the material points at ``points_F`` at k,
    over the samples from k on at which ``touching``."""
    moved = _material_points(p_FB, R_FB, k, points_F) - points_F  # (n, m, 3)
    slip = np.linalg.norm(moved[..., [0, 2]], axis=-1).max(axis=1)  # (n,) worst point, y (normal) dropped
    judged = touching & (np.arange(len(touching)) >= k)
    return float(slip[judged].max() * 1e3)


def _giver_slip_mm(s: dict, c: JudgeConfig) -> float | None:
    """max_slip_mm (module docstring); None if the giver never touches from settle_time on."""
    t = s["t"]
    giver = (
        s["giver_in_contact"]
        & (s["giver_squeeze"] >= c.slip_min_squeeze)
        & (s["grip_command"] >= c.slip_min_squeeze)
        & (s["grip_applied"] >= c.slip_min_squeeze)
    )
    candidates = np.flatnonzero(giver & (t >= t[0] + c.settle_time - _TIME_TOL))
    if candidates.size == 0:
        return None
    p_GB, R_GB = _baton_in(s, "G")
    return _tangential_slip_mm(p_GB, R_GB, int(candidates[0]), s["giver_pad_points_G"], giver)


def _taker_slip_mm(s: dict, c: JudgeConfig) -> float | None:
    """taker_slip_mm (module docstring); None if the taker never touches for settle_time without a break."""
    t, taker = s["t"], s["taker_in_contact"]
    index = np.arange(len(t))
    starts = np.where(taker & ~np.r_[False, taker[:-1]], index, 0)
    run_start = np.maximum.accumulate(starts)  # (n,) start of the current contact run, where touching
    alone = taker & (s["giver_squeeze"] < c.slip_min_squeeze)  # the giver no longer holds it
    candidates = np.flatnonzero(alone & (t - t[run_start] >= c.settle_time - _TIME_TOL))
    if candidates.size == 0:
        return None
    p_HB, R_HB = _baton_in(s, "H")
    return _tangential_slip_mm(p_HB, R_HB, int(candidates[0]), np.zeros((1, 3)), alone)


def _speed_relative_to(s: dict, frame: str, end: np.ndarray, c: JudgeConfig) -> float:
    """Largest speed [m/s] in the rest window ``end`` relative to ``frame`` ("G" or "H") of the baton's centre
    and of its material points at the hand's grasp points (see "at rest" in the module docstring)."""
    p_FB, R_FB = _baton_in(s, frame)
    k = int(np.argmax(end))
    grasp = s["giver_pad_points_G"] if frame == "G" else np.zeros((1, 3))
    points = _material_points(p_FB, R_FB, k, np.vstack([grasp, p_FB[k]]))  # (n, m, 3)
    velocity = _smoothed(points, s["t"], c.filter_window, derivatives=1)[0]
    return float(np.linalg.norm(velocity, axis=-1)[end].max())


def _grid(t: np.ndarray) -> tuple[np.ndarray, float]:
    """The uniform time grid t[0] + k dt [s] of the derivatives (module docstring) and its step dt [s].

    dt is the median step of ``t``, at least half the mean step (so the grid has at most about 2 n points
    however many samples lie a rounding error apart); the last grid point is the one nearest t[-1].
    """
    n = len(t)
    span = float(t[-1] - t[0])
    dt = max(float(np.median(np.diff(t))), 0.5 * span / (n - 1))
    return t[0] + dt * np.arange(max(1, round(span / dt)) + 1), dt


def _interpolate(x: np.ndarray, t: np.ndarray, at: np.ndarray) -> np.ndarray:
    """``x`` (n, ...) sampled at ``t`` (n,), strictly increasing) linearly interpolated at times ``at`` (m,);
    held constant outside [t[0], t[-1]]."""
    i = np.clip(np.searchsorted(t, at, side="right") - 1, 0, len(t) - 2)
    w = np.clip((at - t[i]) / (t[i + 1] - t[i]), 0.0, 1.0).reshape((-1,) + (1,) * (x.ndim - 1))
    return x[i] * (1.0 - w) + x[i + 1] * w


def _smooth(x: np.ndarray, dt: float, window: float) -> np.ndarray:
    """Centred moving average along axis 0 of ``x`` sampled every ``dt`` [s], over the odd number of samples
    nearest ``window`` / dt [s].

    Near the ends the window shrinks symmetrically (the first and last samples stay as they are), so the
    average never lags.
    """
    length = max(1, round(window / dt))
    half = length // 2  # an even length grows by one sample to stay centred
    n = x.shape[0]
    index = np.arange(n)
    width = np.minimum(half, np.minimum(index, n - 1 - index))  # (n,) half-width at each sample
    total = np.concatenate([np.zeros((1, *x.shape[1:])), np.cumsum(x, axis=0)])
    shape = (n,) + (1,) * (x.ndim - 1)
    return (total[index + width + 1] - total[index - width]) / (2 * width + 1).reshape(shape)


def _smoothed(x: np.ndarray, t: np.ndarray, window: float, *, derivatives: int = 0):
    """``x`` (n, ...) sampled at ``t`` smoothed on the uniform grid (module docstring, "derivative").

    With ``derivatives`` = 0: the smoothed signal at ``t``, (n, ...). With k > 0: a list of its first k
    time derivatives at ``t`` (each of the last smoothed again before the next difference), [x units / s^i].
    """
    grid, dt = _grid(t)
    if len(grid) == len(t) and np.allclose(grid, t, rtol=0.0, atol=1e-9 * dt):
        grid = t  # evenly sampled: the grid is the samples themselves (nothing is interpolated)
    y = _smooth(x if grid is t else _interpolate(x, t, grid), dt, window)
    if derivatives == 0:
        return y if grid is t else _interpolate(y, grid, t)
    out = []
    for _ in range(derivatives):
        y = np.gradient(y, dt, axis=0)
        out.append(y if grid is t else _interpolate(y, grid, t))
        y = _smooth(y, dt, window)
    return out


def _accel_jerk_peaks(s: dict, c: JudgeConfig) -> tuple[float, float]:
    """baton_accel_peak [m/s^2] and baton_jerk_peak [m/s^3] (module docstring)."""
    t, giver, taker = s["t"], s["giver_in_contact"], s["taker_in_contact"]
    accel, jerk = _smoothed(s["baton_velocity_W"], t, c.filter_window, derivatives=2)
    judged = t >= t[0] + c.settle_time - _TIME_TOL
    if taker.any():  # the handover: from the taker's first touch to the aftermath of the giver's last one
        start = t[np.argmax(taker)]
        end = t[len(giver) - 1 - np.argmax(giver[::-1])] if giver.any() else start
        judged &= (t >= start - _TIME_TOL) & (t <= max(end, start) + c.aftermath + _TIME_TOL)
    if not judged.any():
        judged = t >= t[-1]
    return (
        float(np.linalg.norm(accel, axis=1)[judged].max()),
        float(np.linalg.norm(jerk, axis=1)[judged].max()),
    )


def _min_no_slip_margin(s: dict, c: JudgeConfig, *, before_release: bool = False) -> float | None:
    """min_no_slip_margin_n, or min_no_slip_margin_before_release_n (module docstring); None if the giver
    never carries load (then)."""
    F_W = s["giver_force_on_baton_W"]
    carrying = np.linalg.norm(F_W, axis=1) > c.load_fraction * s["baton_mass"] * s["gravity"]
    if before_release:
        carrying &= s["release"] < 0.5
    if not carrying.any():
        return None
    F_G = np.einsum("nji,nj->ni", s["gripper_rotation_W"][carrying], F_W[carrying])  # R_WG^T F_W
    floor = no_slip_floor(F_G, parallel_jaw(mu=float(s["mu"])), 1.0)  # ||(F_x, F_z)|| / (2 mu) per sample
    return float((s["giver_squeeze"][carrying] - floor).min())


def _free_fall_mm(z: np.ndarray, touching: np.ndarray) -> float:
    """free_fall_mm (module docstring) of the centre heights ``z`` (n,) [m] given ``touching`` (n,): either
    hand's contact flag."""
    fall = 0.0
    free = np.flatnonzero(~touching[1:] & touching[:-1]) + 1  # (r,) first sample of each run after a touch
    touches = np.flatnonzero(touching)
    for a, k in zip(free, np.searchsorted(touches, free), strict=True):
        stop = int(touches[k]) + 1 if k < touches.size else len(z)  # up to and with the next touching sample
        fall += max(float(z[a - 1] - z[a:stop].min()), 0.0)
    return fall * 1e3


def _release_and_transfer(s: dict) -> dict:
    """release_start_s, release_duration_ms, first_taker_contact_s, last_giver_contact_s, transfer_time_ms."""
    t, giver, taker = s["t"], s["giver_in_contact"], s["taker_in_contact"]
    fired = np.flatnonzero(s["release"] >= 0.5)
    release_start = float(t[fired[0]]) if fired.size else None
    first_taker = float(t[np.argmax(taker)]) if taker.any() else None
    last_giver = float(t[len(t) - 1 - np.argmax(giver[::-1])]) if giver.any() else None
    let_go = last_giver is not None and not giver[-1]
    duration = None
    if let_go and release_start is not None and last_giver >= release_start:
        duration = (last_giver - release_start) * 1e3
    transfer = None
    if let_go and first_taker is not None and last_giver >= first_taker:
        transfer = (last_giver - first_taker) * 1e3
    return {
        "release_start_s": release_start,
        "release_duration_ms": duration,
        "first_taker_contact_s": first_taker,
        "last_giver_contact_s": last_giver,
        "transfer_time_ms": transfer,
    }
