"""Baselines the LSTM is compared against, fitted on training pairs only (the paper's future-work comparison).

Common interface: ``fit(segments) -> self`` on the training handovers' :class:`Segments`, then
``predict_windows(segments, index, e, o) -> (B, horizon)`` giver grip [N] for the windows (index, e, o) of
:func:`gripmpc.models.windows.draw_windows` (the LSTM's windows: input t_o..t_e, output from t_e on).
"""

from __future__ import annotations

import dataclasses as dc
from typing import Protocol

import numpy as np

from gripmpc.models.windows import Segments, horizon_wrench

FY = 1  # index of f_y in a wrench [fx, fy, fz, tx, ty, tz]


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
    (the load the taker has taken over; 0 in the giver-only hold) and L0 the load of the giver-only hold. L0
    is the same for every handover with one baton, so a + b (L0 - f_y) = a' + b (-f_y): the fit uses the
    feature ``-f_y`` and the intercept absorbs b L0. (With mixed baton masses the intercept is their average.)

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
        load = -segments.wrench[:, cols, FY].ravel()
        grip = segments.grip[:, cols].ravel()
        design = np.column_stack([np.ones_like(load), load])
        (self.a, self.b), *_ = np.linalg.lstsq(design, grip, rcond=None)
        self.a, self.b = float(self.a), float(self.b)
        return self

    def predict_load(self, fy: np.ndarray) -> np.ndarray:
        """Giver grip [N] for tared vertical interaction forces ``fy`` [N] (any shape)."""
        _check_fitted(self.a, self.name)
        return np.maximum(0.0, self.a + self.b * (-np.asarray(fy, dtype=float)))

    def predict_windows(
        self, segments: Segments, index: np.ndarray, e: np.ndarray, o: np.ndarray
    ) -> np.ndarray:
        """(B, horizon) grip [N] from the actual f_y at offsets e .. e + horizon - 1 (``o`` is not used)."""
        return self.predict_load(horizon_wrench(segments, index, e)[..., FY])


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

    Attributes:
        aligned: per end offset (oracle timing) or the plain mean (default).
        table: (e_max - e_min + 1, horizon) mean trajectory per end offset [N] (None until fitted; all rows
            equal when not aligned).
    """

    name: str = "constant"
    aligned: bool = False
    table: np.ndarray | None = None
    e_min: int = 0

    def fit(self, segments: Segments) -> ConstantBaseline:
        """Average the training segments; returns self."""
        _check_train(segments, self.name)
        bd = segments.bounds
        mean = segments.grip.mean(axis=0)  # (S,) mean grip per offset
        ends = np.arange(bd.e_min, bd.e_max + 1) - bd.o_min
        self.table = mean[ends[:, None] + np.arange(bd.horizon)]  # (n_ends, horizon)
        if not self.aligned:
            self.table = np.broadcast_to(self.table.mean(axis=0), self.table.shape).copy()
        self.e_min = bd.e_min
        return self

    def predict_windows(
        self, segments: Segments, index: np.ndarray, e: np.ndarray, o: np.ndarray
    ) -> np.ndarray:
        """(B, horizon) the mean trajectory for each window's end offset."""
        _check_fitted(self.table, self.name)
        return self.table[np.asarray(e) - self.e_min]
