"""The grip-force predictor's step: tare buffer, two re-arming lanes of the learned forecaster, release latch
and the reference, as a plain function of a named state (numpy; no Drake, no torch).

:class:`gripmpc.systems.predictor.GripForcePredictor` is the 120 Hz Drake adapter of :func:`predictor_step`:
it unpacks :class:`PredictorState` from its discrete state (:meth:`PredictorState.unpack`), steps, and packs
it back (:meth:`PredictorState.pack`); its module docstring gives the design (when a lane arms, what the
reference is before and after release, faults). The forecaster is any object with the
:class:`gripmpc.models.forecaster.GripForecaster` streaming interface (``step``, ``initial_state``), so this
module imports nothing of :mod:`gripmpc.models`.
"""

import dataclasses as dc
import functools
import logging

import numpy as np

from gripmpc.control.layout import consecutive_slices
from gripmpc.data.handover import giver_hold_tare
from gripmpc.data.sensor_map import held_mass_kg

log = logging.getLogger(__name__)

MIN_HELD_MASS_KG = 0.05
"""[kg] floor on the held mass read from a tare (an empty or badly zeroed gripper)."""

_N_SCALARS = 12  # n_buf, n_valid, armed (2), age (2), released, active, scale, window, elapsed, hold_level


@dc.dataclass(frozen=True)
class LaneParams:
    """What :func:`predictor_step` needs besides its state (fixed for a predictor; rates are 120 Hz ticks).

    Attributes:
        hold_grip: [N] reference before release starts.
        min_forecast_start: [N] floor on the level the release scale divides by.
        max_scale: upper bound on the release scale.
        frozen: the forecast at the release tick is played out (else the latest one streams).
        follows: before release, follow the learned grip level (streaming with ``follow_before_release``).
        hold_gain: the hold level's exponential-average gain per tick, 1 - exp(-dt / tau).
        to_input: (6, 6) wrist wrench in G -> the forecaster's input (the middle sensor in I).
        mass_input: the forecaster also reads the held mass [kg].
        horizon: H, the forecast's length [ticks]; state_size: S, one lane's LSTM state length.
        n_tare: the tare buffer's length [samples]; arm_at: valid samples before lane A first arms;
        window_n: a lane re-arms at this window length [samples]; stagger: lane B arms this much later.
    """

    hold_grip: float
    min_forecast_start: float
    max_scale: float
    frozen: bool
    follows: bool
    hold_gain: float
    to_input: np.ndarray
    mass_input: bool
    horizon: int
    state_size: int
    n_tare: int
    arm_at: int
    window_n: int
    stagger: int


@dc.dataclass
class PredictorState:
    """The predictor's memory between ticks, named (packed for Drake by :meth:`pack`, in this order).

    Attributes:
        lstm: (2, S) the LSTM states of lanes A and B.
        tare: (2, 6) the tare [N, N·m] in G each lane last armed with.
        buffer: (n, 6) the trailing tare buffer of valid wrist samples in G, oldest first.
        n_buf: valid samples in the buffer (<= n); n_valid: valid wrist samples since the start.
        armed: (2,) each lane armed (0/1); age: (2,) samples in each lane's window (this one included).
        released: release has started (latched, 0/1); active: the lane followed after release, -1 before.
        scale: the frozen reference scale (0 before release); window: the active lane's window length at
            release [samples]; elapsed: ticks since release started; hold_level: f_hold [N] (0 before any
            lane is armed).
        profile: (H,) the forecast frozen when release started (unscaled).
    All numbers are float64, as in the packed vector (the counters hold whole numbers).
    """

    lstm: np.ndarray
    tare: np.ndarray
    buffer: np.ndarray
    n_buf: float
    n_valid: float
    armed: np.ndarray
    age: np.ndarray
    released: float
    active: float
    scale: float
    window: float
    elapsed: float
    hold_level: float
    profile: np.ndarray

    @classmethod
    def initial(cls, initial_lstm: np.ndarray, params: LaneParams) -> "PredictorState":
        """Nothing seen yet: both lanes at ``initial_lstm`` (S,), unarmed, no release."""
        lstm = np.stack([np.asarray(initial_lstm, float)] * 2)
        return cls(
            lstm=lstm,
            tare=np.zeros((2, 6)),
            buffer=np.zeros((params.n_tare, 6)),
            n_buf=0.0,
            n_valid=0.0,
            armed=np.zeros(2),
            age=np.zeros(2),
            released=0.0,
            active=-1.0,
            scale=0.0,
            window=0.0,
            elapsed=0.0,
            hold_level=0.0,
            profile=np.zeros(params.horizon),
        )

    def pack(self) -> np.ndarray:
        """The state as one vector: lstm (2 S), tare (12), buffer (n 6), the 12 scalars, profile (H)."""
        lstm, tare, buffer, scalars, profile = _layout(
            self.lstm.shape[1], len(self.buffer), len(self.profile)
        )
        v = np.empty(profile.stop)
        v[lstm] = self.lstm.ravel()
        v[tare] = self.tare.ravel()
        v[buffer] = self.buffer.ravel()
        v[scalars] = (
            self.n_buf,
            self.n_valid,
            *self.armed,
            *self.age,
            self.released,
            self.active,
            self.scale,
            self.window,
            self.elapsed,
            self.hold_level,
        )
        v[profile] = self.profile
        return v

    @classmethod
    def unpack(cls, vector: np.ndarray, params: LaneParams) -> "PredictorState":
        """The inverse of :meth:`pack` (copies: the result shares nothing with ``vector``).

        Raises:
            ValueError: if ``vector``'s length is not the packed length for ``params``.
        """
        v = np.array(vector, dtype=float)
        S, n, H = params.state_size, params.n_tare, params.horizon
        lstm, tare, buffer, scalars, profile = _layout(S, n, H)
        if v.size != profile.stop:
            raise ValueError(f"predictor state: expected {profile.stop} values, got {v.size}")
        s = v[scalars].tolist()
        return cls(
            lstm=v[lstm].reshape(2, S),
            tare=v[tare].reshape(2, 6),
            buffer=v[buffer].reshape(n, 6),
            n_buf=s[0],
            n_valid=s[1],
            armed=np.array(s[2:4]),
            age=np.array(s[4:6]),
            released=s[6],
            active=s[7],
            scale=s[8],
            window=s[9],
            elapsed=s[10],
            hold_level=s[11],
            profile=v[profile],
        )

    def copy(self) -> "PredictorState":
        """A deep copy (the arrays too; one constructor call, not dc.replace: this runs every tick)."""
        return PredictorState(
            self.lstm.copy(),
            self.tare.copy(),
            self.buffer.copy(),
            self.n_buf,
            self.n_valid,
            self.armed.copy(),
            self.age.copy(),
            self.released,
            self.active,
            self.scale,
            self.window,
            self.elapsed,
            self.hold_level,
            self.profile.copy(),
        )


@functools.cache
def _layout(state_size: int, n_tare: int, horizon: int) -> tuple[slice, slice, slice, slice, slice]:
    """Where :meth:`PredictorState.pack` puts lstm (2 S), tare (12), buffer (n 6), the scalars and profile
    (H): one slice each, in that order (the last one's stop is the packed length); worked out once per
    size."""
    return consecutive_slices((2 * state_size, 12, 6 * n_tare, _N_SCALARS, horizon))


def played(profile: np.ndarray, scale: float, elapsed: float, horizon: int) -> np.ndarray:
    """(H,) the frozen ``profile`` ``elapsed`` ticks in, times ``scale``, zeros past its horizon, >= 0."""
    j = min(int(elapsed), horizon)
    out = np.zeros(horizon)
    out[: horizon - j] = profile[j:]
    return np.maximum(scale * out, 0.0)


def _arms(state: PredictorState, lane: int, release_now: bool, nothing_armed: bool, p: LaneParams) -> bool:
    """Lane ``lane`` (re-)arms this sample: first after its delay, again when its window is full (not after
    release), and lane A at once on a release that finds nothing armed."""
    first_arm = p.arm_at + lane * p.stagger
    return bool(
        (not state.armed[lane] and state.n_valid >= max(1, first_arm))
        or (not state.released and state.armed[lane] and state.age[lane] >= p.window_n)
        or (lane == 0 and release_now and nothing_armed)
    )


def predictor_step(
    state: PredictorState,
    reference: np.ndarray,
    forecast: np.ndarray,
    wrench: np.ndarray,
    release: float,
    params: LaneParams,
    forecaster,
    *,
    logger: logging.Logger = log,
) -> tuple[PredictorState, np.ndarray, np.ndarray]:
    """One 120 Hz tick of the grip-force predictor.

    Args:
        state: the memory after the last tick (not modified).
        reference, forecast: (H,) the last tick's outputs [N] (returned as they are when nothing changes).
        wrench: (6,) wrist wrench [fx, fy, fz, tx, ty, tz] [N, N·m] in G; a non-finite entry marks a dropped
            sample (skipped: only a frozen profile's clock moves on).
        release: the release flag (>= 0.5 set, NaN reads 0).
        params: the fixed settings (:class:`LaneParams`).
        forecaster: the learned forecaster's streaming step, ``step(lstm_state, x[, held_mass_kg=]) ->
            (lstm_state, forecast)``, and ``initial_state()``.
        logger: where the release and a forecaster's non-finite output are logged (the system's own).

    Returns:
        (state, reference, forecast) after this tick: reference (H,) the grip reference [N], forecast (H,)
        the older (after release: the active) lane's raw forecast [N]. A forecaster that returns a non-finite
        value leaves all three as they were.
    """
    p = params
    w = np.asarray(wrench, dtype=float)
    if not np.isfinite(w).all():  # dropped sample: hold every state but the clock of a frozen profile
        return _dropped(state, reference, forecast, p)
    release_now = float(release) >= 0.5  # NaN >= 0.5 is False
    s = state.copy()
    _buffer(s, w, p)
    released = bool(s.released)
    lane_forecast = _stream_lanes(s, w, release_now, released, p, forecaster)
    if lane_forecast is None:
        logger.warning("forecaster returned non-finite values; sample skipped")
        return state, reference, forecast  # never let a NaN into the state or the reference
    lead = _lead(s, released)
    new_forecast = lane_forecast[lead] if lead >= 0 else np.array(forecast, dtype=float)
    following = _following(s, new_forecast, lead, released, p)
    if release_now and not released and lead >= 0:
        _start_release(s, lead, new_forecast, following, p, logger)
        released = True
    if released:
        s.elapsed += 1
    return s, _reference(s, new_forecast, released, following, p), new_forecast


def _dropped(
    state: PredictorState, reference: np.ndarray, forecast: np.ndarray, p: LaneParams
) -> tuple[PredictorState, np.ndarray, np.ndarray]:
    """A dropped sample: every state held, except the clock of a frozen profile after release."""
    if state.released and p.frozen:
        s = state.copy()
        s.elapsed += 1
        return s, played(s.profile, s.scale, s.elapsed, p.horizon), forecast
    return state, reference, forecast


def _buffer(s: PredictorState, w: np.ndarray, p: LaneParams) -> None:
    """Push a valid sample (6,) into the trailing 100 ms tare buffer (oldest first) and count it."""
    s.buffer[:-1] = s.buffer[1:]
    s.buffer[-1] = w
    s.n_buf = min(s.n_buf + 1, p.n_tare)
    s.n_valid += 1


def _stream_lanes(
    s: PredictorState, w: np.ndarray, release_now: bool, released: bool, p: LaneParams, forecaster
) -> list | None:
    """(Re-)arm the lanes that arm this sample and step every armed one (after release only the active
    lane streams), in place on ``s``.

    Returns:
        Each lane's forecast (H,) [N], None for a lane that did not step; None instead if a lane's forecaster
        returned a non-finite value (then ``s`` is not to be used).
    """
    nothing_armed = not (s.armed[0] or s.armed[1])
    lane_forecast = [None, None]
    for lane in (0, 1):
        if released and lane != int(s.active):
            continue  # after release only the active lane streams
        if _arms(s, lane, release_now, nothing_armed, p):
            n = int(s.n_buf)
            s.tare[lane] = giver_hold_tare(s.buffer[p.n_tare - n :])
            s.lstm[lane] = forecaster.initial_state()
            s.armed[lane] = 1.0
            s.age[lane] = 0.0
        if not s.armed[lane]:
            continue
        x = p.to_input @ (w - s.tare[lane])  # tared, as the middle sensor would read it, in I
        if p.mass_input:  # the mass it holds, from the hold it tared on
            mass = max(held_mass_kg(s.tare[lane]), MIN_HELD_MASS_KG)
            new_lstm, f = forecaster.step(s.lstm[lane], x, held_mass_kg=mass)
        else:
            new_lstm, f = forecaster.step(s.lstm[lane], x)
        s.lstm[lane] = new_lstm
        s.age[lane] += 1.0
        lane_forecast[lane] = np.asarray(f, dtype=float)
        if not (np.isfinite(new_lstm).all() and np.isfinite(f).all()):
            return None
    return lane_forecast


def _lead(s: PredictorState, released: bool) -> int:
    """The lane whose forecast is used: the active one after release, else the older armed one (-1: none)."""
    if released:
        return int(s.active)
    armed = [lane for lane in (0, 1) if s.armed[lane]]
    return max(armed, key=lambda lane: s.age[lane]) if armed else -1


def _following(s: PredictorState, forecast: np.ndarray, lead: int, released: bool, p: LaneParams) -> bool:
    """Whether the reference follows the learned hold level f_hold; before release, update f_hold (in place)
    with the lead lane's forecast (H,) [N]."""
    following = p.follows and lead >= 0
    if following and not released:  # f_hold: the forecast's own level on the hold
        f0 = float(forecast[0])
        s.hold_level = f0 if s.hold_level <= 0.0 else s.hold_level + p.hold_gain * (f0 - s.hold_level)
    # a forecaster whose own hold level is below min_forecast_start gives no level to follow
    return following and s.hold_level >= p.min_forecast_start


def _start_release(
    s: PredictorState,
    lead: int,
    forecast: np.ndarray,
    following: bool,
    p: LaneParams,
    logger: logging.Logger,
) -> None:
    """Latch the release on lane ``lead`` (in place): its window, the scale, the frozen profile."""
    s.released = 1.0
    s.active = float(lead)
    s.window = float(s.age[lead])
    level = float(s.hold_level) if following else float(forecast[0])
    start = max(level, p.min_forecast_start)
    s.scale = min(max(p.hold_grip / start, 0.0), p.max_scale)
    s.elapsed = -1.0  # +1 in predictor_step: 0 on the release tick
    s.profile = np.array(forecast, dtype=float)
    logger.info("release starts: lane %s, window %d samples, scale %.3f", "AB"[lead], s.window, s.scale)


def _reference(
    s: PredictorState, forecast: np.ndarray, released: bool, following: bool, p: LaneParams
) -> np.ndarray:
    """(H,) the grip reference [N] for the updated state and the lead lane's ``forecast`` (H,) [N]."""
    if released:
        if p.frozen:
            return played(s.profile, s.scale, s.elapsed, p.horizon)
        return np.maximum(s.scale * forecast, 0.0)
    if following:  # the learned grip level, never above the hold grip
        level = max(float(forecast[0]), 0.0) / float(s.hold_level)
        return np.full(p.horizon, p.hold_grip * min(1.0, level))
    return np.full(p.horizon, p.hold_grip)
