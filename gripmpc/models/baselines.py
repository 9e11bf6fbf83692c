"""Baselines the LSTM is compared against, fitted on training pairs only (the paper's future-work comparison).

Common interface: ``fit(segments) -> self`` on the training handovers' :class:`Segments`, then
``predict_windows(segments, index, e, o) -> (B, horizon)`` giver grip [N] for the windows (index, e, o) of
:func:`gripmpc.models.windows.draw_windows` (the LSTM's windows: input t_o..t_e, output from t_e on).
"""

from __future__ import annotations

import dataclasses as dc
from typing import Protocol

import numpy as np

from gripmpc.data.sensor_map import GRAVITY, MiddleSensorMap
from gripmpc.models.windows import Segments, horizon_wrench

FY = 1  # index of f_y in a wrench [fx, fy, fz, tx, ty, tz]


def _giver_load(segments: Segments, index: np.ndarray, fy: np.ndarray) -> np.ndarray:
    """Load [N] the giver still carries, in middle-sensor units: kappa m g - f_y (-f_y for an unknown mass).

    kappa is the share of the weight the middle sensor sees
    (:class:`gripmpc.data.sensor_map.MiddleSensorMap`); ``fy`` (B, ...) is tared f_y of the windows of
    handovers ``index`` (B,).
    """
    masses = segments.masses[index] if len(segments.masses) else np.zeros(len(index))
    full = MiddleSensorMap().vertical_share * GRAVITY * masses  # (B,) tared f_y once the taker holds all
    return full.reshape((-1,) + (1,) * (fy.ndim - 1)) - fy


def _mass_design(masses: np.ndarray, varied: bool) -> np.ndarray:
    """(B, 1 or 2) design rows [1] or [1, m] of a fit linear in the held mass [kg]."""
    ones = np.ones((len(masses), 1))
    return np.column_stack([ones, masses]) if varied else ones


class Baseline(Protocol):
    """What :func:`gripmpc.models.evaluate` needs of a baseline."""

    name: str

    def fit(self, segments: Segments) -> Baseline: ...

    def predict_windows(
        self, segments: Segments, index: np.ndarray, e: np.ndarray, o: np.ndarray
    ) -> np.ndarray: ...


def _check_fitted(value, name: str) -> None:
    if value is None:
        raise ValueError(f"{name}: call fit() before predict_windows()")


def _check_train(segments: Segments, name: str) -> None:
    if len(segments) == 0:
        raise ValueError(f"{name}.fit: segments: no training handovers")


@dc.dataclass
class LoadShareBaseline:
    """Chan-style reactive law: giver grip = max(0, a + b · giver load), driven by the ACTUAL wrench over the
    horizon (an oracle on the future load, so a strong baseline).

    The load the giver still carries is L0 - f_y, with f_y the tared vertical interaction force in frame I
    (the load the taker has taken over; 0 in the giver-only hold) and L0 = kappa m g the load of the
    giver-only hold as the middle sensor sees it (kappa: :class:`gripmpc.data.sensor_map.MiddleSensorMap`), so
    the law holds across object weights. For handovers of unknown mass L0 is taken as 0: with one baton the
    intercept absorbs b L0.

    Fitted by least squares on every sample of the training handovers' output regions (offsets e_min ..
    e_max + horizon - 1 around t = 0).

    Attributes:
        a: intercept [N] (None until fitted).
        b: slope [N of grip per N of load] (None until fitted).
    """

    name: str = "loadshare"
    a: float | None = None
    b: float | None = None

    def fit(self, segments: Segments) -> LoadShareBaseline:
        """Least-squares fit on the training segments; returns self."""
        _check_train(segments, self.name)
        bd = segments.bounds
        cols = slice(bd.e_min - bd.o_min, bd.after - bd.o_min)
        load = _giver_load(segments, np.arange(len(segments)), segments.wrench[:, cols, FY]).ravel()
        grip = segments.grip[:, cols].ravel()
        design = np.column_stack([np.ones_like(load), load])
        (self.a, self.b), *_ = np.linalg.lstsq(design, grip, rcond=None)
        self.a, self.b = float(self.a), float(self.b)
        return self

    def predict_load(self, fy: np.ndarray, mass_kg: np.ndarray | float = 0.0) -> np.ndarray:
        """Giver grip [N] for tared vertical interaction forces ``fy`` [N] (any shape) of an object of
        ``mass_kg`` [kg] (broadcast against ``fy``; 0 = unknown: the intercept holds the hold load)."""
        _check_fitted(self.a, self.name)
        load = MiddleSensorMap().vertical_share * GRAVITY * np.asarray(mass_kg, dtype=float) - np.asarray(fy)
        return np.maximum(0.0, self.a + self.b * load)

    def predict_windows(
        self, segments: Segments, index: np.ndarray, e: np.ndarray, o: np.ndarray
    ) -> np.ndarray:
        """(B, horizon) grip [N] from the actual f_y at offsets e .. e + horizon - 1 (``o`` is not used)."""
        fy = horizon_wrench(segments, index, e)[..., FY]  # (B, horizon)
        masses = segments.masses[index] if len(segments.masses) else np.zeros(len(index))
        return self.predict_load(fy, masses[:, None])


@dc.dataclass
class ConstantBaseline:
    """The mean training grip trajectory over the horizon: one forecast for every window.

    Default (``aligned=False``): the plain mean over all window ends, i.e. the training grip averaged over
    offsets e .. e + horizon - 1 and over e in [e_min, e_max]. This is what a robot could use online: it
    knows nothing about the handover at hand.

    ``aligned=True``: the mean trajectory for the window's own end offset e (t_e = e / rate_hz relative to the
    crossing). That forecast knows where t = 0 lies, and t = 0 is the giver/taker grip crossing, fixed by the
    grip being forecast: it leaks the release timing, which no online predictor has, so it is an oracle
    reference, not the ``constant`` row of :func:`gripmpc.models.evaluate`.

    Across object weights (training handovers of two or more masses) the trajectory is linear in the held
    mass, fitted by least squares per step (the robot knows the mass, as the mass-conditioned LSTM does):
    ``table + mass_slope * m``.

    Attributes:
        aligned: per end offset (oracle timing) or the plain mean (default).
        table: (e_max - e_min + 1, horizon) mean trajectory per end offset [N] (None until fitted; all rows
            equal when not aligned); at mass 0 when ``mass_slope`` is set.
        mass_slope: (e_max - e_min + 1, horizon) change of the trajectory per kg [N/kg], or None (one mass).
    """

    name: str = "constant"
    aligned: bool = False
    table: np.ndarray | None = None
    e_min: int = 0
    mass_slope: np.ndarray | None = None

    def fit(self, segments: Segments) -> ConstantBaseline:
        """Average the training segments; returns self."""
        _check_train(segments, self.name)
        bd = segments.bounds
        masses = segments.masses if len(segments.masses) else np.zeros(len(segments))
        varied = len({round(float(m), 6) for m in masses}) > 1
        coef, *_ = np.linalg.lstsq(_mass_design(masses, varied), segments.grip, rcond=None)  # (1|2, S)
        ends = np.arange(bd.e_min, bd.e_max + 1) - bd.o_min
        cols = ends[:, None] + np.arange(bd.horizon)  # (n_ends, horizon)
        tables = [c[cols] for c in coef]
        if not self.aligned:
            tables = [np.broadcast_to(t.mean(axis=0), t.shape).copy() for t in tables]
        self.table = tables[0]
        self.mass_slope = tables[1] if varied else None
        self.e_min = bd.e_min
        return self

    def predict_windows(
        self, segments: Segments, index: np.ndarray, e: np.ndarray, o: np.ndarray
    ) -> np.ndarray:
        """(B, horizon) the mean trajectory for each window's end offset (and held mass)."""
        _check_fitted(self.table, self.name)
        rows = np.asarray(e) - self.e_min
        out = self.table[rows]
        if self.mass_slope is not None:
            out = out + self.mass_slope[rows] * segments.masses[np.asarray(index)][:, None]
        return out
