"""The giver's let-go: when it stops holding an object that the taker carries (numpy only, no Drake).

:class:`gripmpc.systems.controller.GripController` runs these steps every tick once release has started;
they are pure functions of named state, so they can be tried on a synthetic load stream without a diagram::

    config, dt = LetGoConfig(), 1 / 120
    held = held_load(recent_loads, lift_axis=(0, 0, 1), window=12)     # before release, every tick
    state, gain = LetGoState(), filter_gain(config, dt)
    for load in loads_after_release:                                   # (3,) [N] in G each
        state, carries = let_go_step(state, load, held, command, config, period=dt, gain=gain)
        let_go = state.let_go(config)

Loads are the wrist wrench's force part in the gripper frame G: the force the jaws supply to the object (a
static hold of mass m reads ``m g`` along the lift axis, up in G).
"""

from __future__ import annotations

import dataclasses as dc
import math
from typing import ClassVar

import numpy as np

from gripmpc.data.handover import GRIP_THRESHOLD

HELD_LOAD_LEAD = 0.1
"""[s] the held load is the mean load over a window this long that ended at least this long before release
starts: a taker who takes or lifts the load while the trigger waits for its persistence (or a noisy sample)
does not move it."""

HELD_LOAD_HISTORY = 1.0
"""[s] how far back before release the held load's window may lie (see :func:`held_load`): a light object on a
noisy sensor fires the trigger only once the taker has taken most of it, up to a slow take's rise time after
the take began."""


@dc.dataclass
class LetGoConfig:
    """When the giver lets go of an object the taker carries (builtins only, so a scenario can nest it).

    **Held load and share.** Before release starts, the giver keeps the *held load*: the load it carried
    alone, the mean over a :data:`HELD_LOAD_LEAD` window that ended at least that long before release starts
    and lies within :data:`HELD_LOAD_HISTORY` of it — of those windows, the one in which the giver carried the
    most weight (its load's largest component along the lift axis, :func:`held_load`). A taker's take only
    lowers the weight the giver carries, so that window is the giver-only hold even when the trigger fires
    late (a light object on a noisy sensor: the taker has then taken most of the weight before release
    starts). The spread of the same window's samples along the lift axis is the sensor's noise. Once release
    has started, the giver's *share* is the weight it still carries relative to the held weight,
    ``σ = (L · z) / (L_hold · z)`` (``z`` the lift axis, up in G; the taker's pull, push and twist, across it,
    are no weight), low-pass filtered with ``share_time_constant``.

    **Carrying.** The taker carries the object while the filtered share is at most the *let-go threshold*:
    ``share``, raised for an object so light that ``offset`` (the wrist sensor's offset along the lift axis,
    which it cannot tell from a load) is a larger part of its held weight, to ``offset / (L_hold · z)``, but
    never above ``regrip_share``; plus the filtered share's noise band, ``noise_band`` standard deviations of
    the sensor's noise through the filter (again at most ``regrip_share``). Without the band the filtered
    share of a light object, whose samples are noisy by a tenth of its weight, would cross the threshold on
    noise and restart the dwell again and again; without the offset a +1 N offset on a 0.3 kg object (a
    reading of 25 % of its weight once the taker carries all of it) would keep the fingers on it until the
    taker lifts it out of them. While the
    taker carries the object, the giver holds only the weight not yet taken, not what the taker pulls, pushes
    or lifts (``yield_to_taker``; a lift is never held against once release started). It yields so on any
    tick whose own, unfiltered share is at most the threshold (without the band) too: as a lift takes the
    object out of the fingers of a giver whose grip already fell, the filtered share lags, and one sample's
    push and twist, read as the fingers lose and regain contact, would otherwise close them again on an object
    the taker is lifting away.

    **Let-go.** Once the taker has carried the object for ``dwell`` s the giver lets go: it stops enforcing
    the no-slip floor, and if the release policy is releasing (its reference falls more than
    ``RELEASING_MARGIN`` below the hold grip within the horizon) it completes the release at once (command 0:
    the fingers open); a policy that holds (``hold``) is still tracked. The dwell is cut short once the
    release has run its course: while the taker carries the object, a command below ``opened_grip`` (the
    actuator's open threshold: the fingers no longer press on it) lets go at once. Otherwise a biased wrist
    sensor's offset, read as a last bit of load, would make the no-slip floor close the opening fingers again
    for the rest of the dwell, onto an object the taker is already lifting away.

    **Re-grip.** Once let go, a filtered share above ``regrip_share`` that has also risen by ``regrip_share -
    share`` above its lowest since the let-go restores the floor at once (the taker let go again; the
    hysteresis keeps sensor noise and the opening fingers' last touches from re-closing them, and the rise
    keeps a share that is still falling after an early let-go from re-closing them at once). A lift, a pull
    or a twist is no weight, so none of them re-grips.

    This lets go of an object with a residual load left on the giver (a taker carrying 90 % of it), or with a
    biased wrist sensor; it never lets go of a taker who does not carry the object (the share stays above the
    threshold: a taker carrying 60 % of the study's 0.8 kg baton leaves 3.1 N, against a threshold of 1.6 N),
    and never yields it a pull that the jaws can hold against, so a taker too weak to carry it cannot drag it
    out of the giver's hand. Only on a light object can a residual of up to ``offset`` (and the sensor's own
    offset in the other direction) be let go: a wrist sensor cannot tell it from its offset.

    Two takers are let go at once, without dwell. One lifts the object beyond its weight (unfiltered share
    <= ``lifted_share`` for ``lifted_samples`` ticks in a row: a lone sample of contact chatter does not
    count). The other pulls it out of the giver's hand harder than the jaws can hold against, and already
    supplies a force larger than the held load by the safety factor: for ``overpowered_samples`` ticks in a
    row the load holds the object back against a pull, its no-slip floor (twist included) exceeds
    ``grip_max``, and ``‖L_hold − L‖ >= s ‖L_hold‖`` (``s`` the MPC's ``safety_factor``, the margin the
    giver keeps for itself). Holding on could not keep the object from sliding through the fingers (it
    would be yanked out of them), and a hand whose friction already carries a force that much larger than
    the weight can carry the weight (a taker too weak to, pulling at the limit of its grip, supplies less).
    """

    share: float = 0.2  # [-] the giver lets go once it carries at most this share of the held weight
    dwell: float = 0.1  # [s] the share must stay at or below the let-go threshold this long
    regrip_share: float = 0.5  # [-] once let go, the floor returns only when the share exceeds this
    lifted_share: float = -0.1  # [-] an unfiltered share at or below this (the taker lifts the object out of
    # the giver's hand: the jaws would have to hold it down) for lifted_samples ticks in a row lets go at once
    lifted_samples: int = 3
    overpowered_samples: int = 3  # ticks in a row the taker pulls harder than the gripper can hold against
    opened_grip: float = GRIP_THRESHOLD  # [N] while the taker carries it, a command below this lets go now
    share_time_constant: float = 0.03  # [s] first-order low-pass of the share (sensor noise)
    # [N] the wrist sensor's offset along the lift axis that the giver cannot tell from a load: on an object
    # whose held weight is under offset / share, a weight up to this left on the giver reads as carried
    offset: float = 1.0
    # [-] standard deviations of the filtered share's noise (the sensor's, from the held load's window) by
    # which the filtered share may exceed the let-go threshold and still count as at or below it
    noise_band: float = 3.0


def validate_let_go(config: LetGoConfig) -> LetGoConfig:
    """A checked copy of ``config``.

    Raises:
        ValueError: naming the field (``let_go.<field>``) that is not an integer >= 1 (the sample counts) or
            not a finite number >= 0 (``lifted_share``: any finite number).
    """
    if not isinstance(config, LetGoConfig):
        raise ValueError(f"let_go: expected a LetGoConfig, got {type(config).__name__}")
    for name in ("lifted_samples", "overpowered_samples"):
        value = getattr(config, name)
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ValueError(f"let_go.{name}: expected an integer >= 1, got {value!r}")
    for name in (
        "share",
        "dwell",
        "share_time_constant",
        "regrip_share",
        "lifted_share",
        "opened_grip",
        "offset",
        "noise_band",
    ):
        value = getattr(config, name)
        low = -math.inf if name == "lifted_share" else 0.0
        if (
            isinstance(value, bool)
            or not isinstance(value, int | float)
            or not (math.isfinite(value) and value >= low)
        ):
            raise ValueError(f"let_go.{name}: expected a finite number >= {low}, got {value!r}")
    return dc.replace(config)


@dc.dataclass(frozen=True)
class HeldLoad:
    """The load the giver carried alone before release (see :func:`held_load`).

    Attributes:
        load: (3,) mean load [N] in G over the held window.
        weight: its component [N] along the lift axis (the held weight).
        noise: standard deviation [N] of one sample's component along the lift axis over the same window (the
            sensor's noise; 0 from a single sample).
    """

    load: np.ndarray
    weight: float
    noise: float

    SIZE: ClassVar[int] = 5
    """Length of ``to_vector()``: load (3), weight, noise."""

    def to_list(self) -> list[float]:
        """The packed layout (:attr:`SIZE` floats) as a list: load (3), weight, noise."""
        return [*self.load.tolist(), self.weight, self.noise]

    def to_vector(self) -> np.ndarray:
        return np.array(self.to_list(), dtype=float)

    @classmethod
    def from_vector(cls, vector: np.ndarray) -> HeldLoad:
        v = np.asarray(vector, dtype=float)
        return cls(load=v[:3].copy(), weight=float(v[3]), noise=float(v[4]))


def held_load(recent: np.ndarray, lift_axis, window: int) -> HeldLoad:
    """The held load as of now, from the recent valid loads ``recent`` (n, 3) [N] in G, oldest first.

    Among the windows of ``window`` consecutive samples that end at least ``window`` samples before the newest
    (a :data:`HELD_LOAD_LEAD` window that ended that long ago or earlier), the one whose mean has the largest
    component along ``lift_axis`` (the oldest of equals): the giver-only hold, before the taker took any of
    the weight. With fewer than ``2 · window`` samples (the start of a run), the mean of the older half of
    them.

    Args:
        recent: (n, 3) loads [N] in G, n >= 1, oldest first.
        lift_axis: (3,) unit vector, up in G.
        window: samples per window, >= 1.
    """
    recent = np.asarray(recent, dtype=float)
    lift = np.asarray(lift_axis, dtype=float)
    n = len(recent)
    if n < 2 * window:
        samples = recent[: max(1, n // 2)]
    else:
        running = np.cumsum(recent[: n - window] @ lift)  # (n - window,) the weight, summed from the oldest
        # sums of the windows [j, j + window), j = 0 .. n - 2 window (each ends >= window before the newest)
        totals = running[window - 1 :].copy()
        totals[1:] -= running[: n - 2 * window]
        start = int(np.argmax(totals))
        samples = recent[start : start + window]
    # samples.mean(axis=0) and up.std(ddof=1) spelt as the ufunc calls numpy's own _mean and _var make (the
    # same sums and divisions, bit for bit), without their Python overhead (the 120 Hz update)
    count = len(samples)
    load = np.add.reduce(samples, axis=0) / count
    up = samples @ lift
    noise = 0.0
    if count > 1:
        deviation = up - np.add.reduce(up, keepdims=True) / count
        noise = math.sqrt(float(np.add.reduce(deviation * deviation)) / (count - 1))
    return HeldLoad(load=load, weight=float(load @ lift), noise=noise)


def weight_share(load: np.ndarray, held: HeldLoad, lift_axis) -> float:
    """The giver's share [-] of the held weight in ``load`` (3,) [N] in G: its component along ``lift_axis``
    over the held weight; 1 (all still the giver's) if no held weight is known (<= 1e-12 N)."""
    if held.weight <= 1e-12:
        return 1.0
    return float(np.asarray(load, dtype=float) @ np.asarray(lift_axis, dtype=float)) / held.weight


def filter_gain(config: LetGoConfig, period: float) -> float:
    """Per-tick gain of the share's first-order low-pass (1 without one)."""
    tau = float(config.share_time_constant)
    return 1.0 if tau == 0 else 1.0 - math.exp(-float(period) / tau)


def let_go_thresholds(held: HeldLoad, config: LetGoConfig, gain: float) -> tuple[float, float]:
    """The let-go thresholds [-] of a share (see :class:`LetGoConfig`): (for one tick's own share, for the
    filtered share).

    The first is ``share``, raised to ``offset / weight`` but not above ``regrip_share`` (never below
    ``share``). The second adds ``noise_band`` standard deviations of the filtered share's noise,
    ``noise · sqrt(gain / (2 − gain)) / weight`` (white noise through the first-order filter of ``gain``),
    again not above ``regrip_share`` (never below the first).
    """
    if held.weight <= 1e-12:
        return config.share, config.share
    raw = max(config.share, min(config.offset / held.weight, config.regrip_share))
    spread = held.noise * math.sqrt(gain / (2.0 - gain)) / held.weight
    filtered = max(raw, min(raw + config.noise_band * spread, config.regrip_share))
    return raw, filtered


@dc.dataclass
class LetGoState:
    """The let-go bookkeeping after release started (see :class:`LetGoConfig`).

    Attributes:
        share: filtered share of the held weight (1 before release).
        dwell: time [s] the taker has carried the object (reset when it stops; >= ``config.dwell``: let go).
        lifted: ticks in a row with the unfiltered share at or below ``lifted_share``.
        overpowered: ticks in a row the taker pulled harder than the gripper can hold against.
        lowest: lowest filtered share since the let-go (the filtered share until then).
    """

    share: float = 1.0
    dwell: float = 0.0
    lifted: int = 0
    overpowered: int = 0
    lowest: float = 1.0

    SIZE: ClassVar[int] = 5
    """Length of ``to_vector()``."""

    def let_go(self, config: LetGoConfig) -> bool:
        """Whether the giver has let go (the taker carried the object for ``config.dwell``)."""
        return self.dwell >= config.dwell - 1e-9

    def to_list(self) -> list[float]:
        """The packed layout (:attr:`SIZE` floats) as a list: share, dwell, lifted, overpowered, lowest."""
        return [self.share, self.dwell, float(self.lifted), float(self.overpowered), self.lowest]

    def to_vector(self) -> np.ndarray:
        return np.array(self.to_list(), dtype=float)

    @classmethod
    def from_list(cls, values: list[float]) -> LetGoState:
        """The inverse of :meth:`to_list`."""
        share, dwell, lifted, overpowered, lowest = values
        return cls(float(share), float(dwell), int(lifted), int(overpowered), float(lowest))

    @classmethod
    def from_vector(cls, vector: np.ndarray) -> LetGoState:
        return cls.from_list(np.asarray(vector, dtype=float).tolist())


def let_go_step(
    state: LetGoState,
    load: np.ndarray,
    held: HeldLoad,
    command: float,
    config: LetGoConfig,
    *,
    period: float,
    gain: float,
    lift_axis=(0.0, 0.0, 1.0),
) -> tuple[LetGoState, bool]:
    """One tick of the let-go after release started (:class:`LetGoConfig`).

    Args:
        state: the bookkeeping as of the last tick.
        load: (3,) this tick's valid load [N] in G.
        held: the held load, as of the tick release started.
        command: the last grip command [N].
        config: a checked config (:func:`validate_let_go`).
        period: the tick [s].
        gain: the share filter's per-tick gain (:func:`filter_gain`).
        lift_axis: (3,) unit vector, up in G.

    Returns:
        The new state, and whether the taker carries the object now (the giver yields to its pull, lift and
        twist).
    """
    raw = weight_share(load, held, lift_axis)
    threshold, band = let_go_thresholds(held, config, gain)
    share = state.share + gain * (raw - state.share)
    let_go = state.let_go(config)
    lowest = min(state.lowest, share) if let_go else share
    lifted = state.lifted + 1 if raw <= config.lifted_share else 0
    new = LetGoState(share, state.dwell, lifted, state.overpowered, lowest)  # dc.replace, without its cost
    if lifted >= config.lifted_samples:
        # the taker lifts it out of the giver's hand (not one sample of contact chatter): let go now
        new.dwell = max(new.dwell, config.dwell)
        return new, True
    if share <= band:
        new.dwell += period
        if command < config.opened_grip:  # the release has run its course: let go now
            new.dwell = max(new.dwell, config.dwell)
        return new, True
    rise = config.regrip_share - config.share
    if let_go and share <= max(config.regrip_share, lowest + rise):
        return new, True  # let go, and the share has not risen again (hysteresis)
    new.dwell = 0.0
    # This tick's own sample says the taker carries it (the filtered share lags an object that leaves the
    # fingers fast): yield now, without counting the dwell.
    return new, raw <= threshold


__all__ = [
    "HELD_LOAD_HISTORY",
    "HELD_LOAD_LEAD",
    "HeldLoad",
    "LetGoConfig",
    "LetGoState",
    "filter_gain",
    "held_load",
    "let_go_step",
    "let_go_thresholds",
    "validate_let_go",
    "weight_share",
]
