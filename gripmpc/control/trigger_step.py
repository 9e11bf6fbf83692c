"""The release trigger's step: calibration on the giver-only hold, then the latched detection, as a plain
function of a named state (numpy; no Drake).

:class:`gripmpc.systems.release.ReleaseTrigger` is the 120 Hz Drake adapter of :func:`trigger_step`: every
tick it unpacks :class:`TriggerState` from its three discrete-state groups (:meth:`TriggerState.unpack`),
steps, and packs it back (:meth:`TriggerState.pack_memory`); its module docstring gives the design (the tare,
the threshold, the persistence, dropped samples).
"""

from __future__ import annotations

import dataclasses as dc
import logging
import math

import numpy as np

from gripmpc.data.handover import giver_hold_tare

log = logging.getLogger(__name__)

N_SCALARS = 5
"""The scalars packed after the samples and the tare: n_valid, n_cal, calibrated, threshold, count."""


@dc.dataclass(frozen=True)
class TriggerParams:
    """What :func:`trigger_step` needs besides its state (fixed for a trigger; see
    :class:`gripmpc.systems.release.ReleaseTriggerConfig` for the meaning of the settings).

    Attributes:
        skip: valid samples skipped before calibrating (``calibration_start`` × 120 Hz, rounded).
        n_cal: samples recorded for calibration (``calibration_duration`` × 120 Hz, rounded, >= 1).
        k, weight_fraction: the threshold's multiple of the largest deviation and its cap's fraction of the
            held load's magnitude.
        threshold_floor: [N] the smallest threshold.
        persistence: consecutive valid samples above the threshold before release starts (>= 1).
    """

    skip: int
    n_cal: int
    k: float
    weight_fraction: float
    threshold_floor: float
    persistence: int


@dc.dataclass
class TriggerState:
    """The trigger's memory between ticks, named: three vectors for Drake (the release flag, the detection
    statistics and :meth:`pack_memory`).

    Attributes:
        release: 0.0 until the interaction is detected, then 1.0 for good (the ``release`` output).
        detection: (3,) [deviation ‖f − f_tare‖ of the last valid sample [N], threshold [N] (0 until
            calibrated), calibrated (0/1)] (the ``detection`` output).
        samples: (n_cal, 6) the calibration samples [N, N·m] in G, in the order recorded (zeros not yet).
        tare: (6,) the calibrated tare [N, N·m] in G (zeros until calibrated).
        n_valid: valid samples seen; n_cal: samples recorded for calibration.
        calibrated: 0/1; threshold: [N] on ‖f − f_tare‖ (0 until calibrated).
        count: consecutive valid samples above the threshold.
    All numbers are float64, as in the packed vectors (the counters hold whole numbers).
    """

    release: float
    detection: np.ndarray
    samples: np.ndarray
    tare: np.ndarray
    n_valid: float
    n_cal: float
    calibrated: float
    threshold: float
    count: float

    @classmethod
    def initial(cls, params: TriggerParams) -> TriggerState:
        """Nothing seen yet: not calibrated, no release."""
        return cls(
            release=0.0,
            detection=np.zeros(3),
            samples=np.zeros((params.n_cal, 6)),
            tare=np.zeros(6),
            n_valid=0.0,
            n_cal=0.0,
            calibrated=0.0,
            threshold=0.0,
            count=0.0,
        )

    def pack_memory(self) -> np.ndarray:
        """(6 n_cal + 6 + :data:`N_SCALARS`,) the memory as one vector (fewer Python-Drake crossings per
        tick): the samples (row by row), the tare, then n_valid, n_cal, calibrated, threshold, count."""
        scalars = [self.n_valid, self.n_cal, self.calibrated, self.threshold, self.count]
        return np.concatenate([self.samples.ravel(), self.tare, scalars])

    @classmethod
    def unpack(cls, release: float, detection, memory, params: TriggerParams) -> TriggerState:
        """The inverse of :attr:`release`, :attr:`detection` and :meth:`pack_memory` (copies: the result
        shares nothing with the vectors).

        Raises:
            ValueError: if ``memory``'s length is not the packed length for ``params``.
        """
        v = np.array(memory, dtype=float)
        n = 6 * params.n_cal
        if v.shape != (n + 6 + N_SCALARS,):
            raise ValueError(f"release trigger memory: expected {n + 6 + N_SCALARS} values, got {v.size}")
        n_valid, n_cal, calibrated, threshold, count = v[n + 6 :].tolist()
        return cls(
            release=float(release),
            detection=np.array(detection, dtype=float),
            samples=v[:n].reshape(params.n_cal, 6),
            tare=v[n : n + 6],
            n_valid=n_valid,
            n_cal=n_cal,
            calibrated=calibrated,
            threshold=threshold,
            count=count,
        )

    def copy(self) -> TriggerState:
        """A deep copy (the arrays too; one constructor call, no field lookups: this runs every tick)."""
        return TriggerState(
            self.release,
            self.detection.copy(),
            self.samples.copy(),
            self.tare.copy(),
            self.n_valid,
            self.n_cal,
            self.calibrated,
            self.threshold,
            self.count,
        )


def trigger_step(
    state: TriggerState, wrench: np.ndarray, params: TriggerParams, *, logger: logging.Logger = log
) -> TriggerState:
    """One 120 Hz tick of the release trigger.

    Args:
        state: the memory after the last tick (not modified).
        wrench: (6,) the tared wrist wrench [fx, fy, fz, tx, ty, tz] [N, N·m] in G; a non-finite entry marks
            a dropped sample (skipped; it resets the persistence count).
        params: the fixed settings (:class:`TriggerParams`).
        logger: where the calibration and the release are logged (the system's own).

    Returns:
        The memory after this tick (``state`` itself when nothing changes).
    """
    w = np.asarray(wrench, dtype=float)
    if not np.isfinite(w).all():
        if not state.count:
            return state
        s = state.copy()
        s.count = 0.0  # a dropout is no evidence of contact
        return s
    s = state.copy()
    s.n_valid += 1
    if not s.calibrated:
        if s.n_valid > params.skip:
            _record(s, w, params, logger)
        return s
    _detect(s, w, params, logger)
    return s


def _record(s: TriggerState, w: np.ndarray, params: TriggerParams, logger: logging.Logger) -> None:
    """Record a calibration sample into ``s`` (in place); the last one calibrates the tare and threshold."""
    s.samples[int(s.n_cal)] = w
    s.n_cal += 1
    if s.n_cal < params.n_cal:
        return
    tare = giver_hold_tare(s.samples)
    d_max = float(np.linalg.norm(s.samples[:, :3] - tare[:3], axis=1).max())
    cap = params.weight_fraction * float(np.linalg.norm(tare[:3]))
    s.threshold = max(params.threshold_floor, min(params.k * d_max, cap))
    s.calibrated = 1.0
    s.tare = tare
    s.detection = np.array([0.0, s.threshold, 1.0])
    logger.info(
        "release trigger calibrated: tare %s, threshold %.3f N (largest deviation %.3f N)",
        np.round(tare, 3).tolist(),
        s.threshold,
        d_max,
    )


def _detect(s: TriggerState, w: np.ndarray, params: TriggerParams, logger: logging.Logger) -> None:
    """Compare a valid sample's tared force with the threshold and latch the release (``s`` in place)."""
    fx, fy, fz = w[:3].tolist()
    tx, ty, tz = s.tare[:3].tolist()
    deviation = math.sqrt((fx - tx) ** 2 + (fy - ty) ** 2 + (fz - tz) ** 2)  # ||f - f_tare|| [N]
    latched = s.release >= 0.5
    s.count = s.count + 1 if deviation > s.threshold else 0.0
    if s.count >= params.persistence and not latched:
        s.release = 1.0
        logger.info("release: tared force %.3f N > %.3f N for %d samples", deviation, s.threshold, s.count)
    s.detection[0] = deviation


__all__ = ["N_SCALARS", "TriggerParams", "TriggerState", "trigger_step"]
