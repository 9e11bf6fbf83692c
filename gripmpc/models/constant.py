"""The constant-mean forecaster: the mean training grip trajectory, whatever the wrench says.

It streams like :class:`~gripmpc.models.forecaster.GripForecaster` (``step``, ``initial_state``,
``state_size``, ``horizon``, ``rate_hz``, ``mass_input``), so the same
:class:`~gripmpc.systems.predictor.GripForcePredictor` and MPC run it in closed loop in place of the trained
model (``release_policy: constant_forecast``): the ablation that shows whether the learned model matters.
Its forecast is :class:`~gripmpc.models.baselines.ConstantBaseline`'s (the plain mean over the training
windows, not aligned on t_e; linear in the held mass across object weights), fitted on the training pairs
of the trained model's data with its windows (:func:`fit_constant_forecaster`). Stored as plain arrays
(``.npz``, loaded without pickle).
"""

from __future__ import annotations

import dataclasses as dc
import json
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from gripmpc.models.baselines import ConstantBaseline

DEFAULT_CONSTANT = Path(__file__).parent / "checkpoints" / "constant_mean.npz"
"""The constant-mean forecaster of the shipped checkpoint's training data."""

_DEFAULT_MASS_KG = 0.8  # the held mass when none is given, as GripForecaster


@dc.dataclass(frozen=True)
class ConstantMeanForecaster:
    """One forecast for every window: ``profile + mass_slope * m`` [N] over the horizon.

    Attributes:
        profile: (horizon,) mean giver grip [N] from the window's end on (at mass 0 when ``mass_slope``
            is set).
        mass_slope: (horizon,) its change per kg of held mass [N/kg], or None (one object weight).
        rate_hz: sample rate [Hz] of the profile.
        fitted_on: what it was fitted on (free text, kept with the arrays).
    """

    profile: np.ndarray
    mass_slope: np.ndarray | None = None
    rate_hz: float = 120.0
    fitted_on: str = ""

    def __post_init__(self):
        profile = np.asarray(self.profile, dtype=float)
        if profile.ndim != 1 or profile.size == 0 or not np.isfinite(profile).all():
            raise ValueError(f"profile: expected a finite (horizon,) array, got shape {profile.shape}")
        if self.mass_slope is not None:
            slope = np.asarray(self.mass_slope, dtype=float)
            if slope.shape != profile.shape or not np.isfinite(slope).all():
                raise ValueError(
                    f"mass_slope: expected a finite {profile.shape} array, got shape {slope.shape}"
                )
            object.__setattr__(self, "mass_slope", slope)
        object.__setattr__(self, "profile", profile)

    @property
    def horizon(self) -> int:
        """Forecast length [samples]."""
        return self.profile.size

    @property
    def mass_input(self) -> bool:
        """Whether the forecast depends on the held mass."""
        return self.mass_slope is not None

    @property
    def state_size(self) -> int:
        """It remembers nothing."""
        return 0

    def initial_state(self) -> np.ndarray:
        return np.zeros(0)

    def forecast(self, held_mass_kg: float | None = None) -> np.ndarray:
        """(horizon,) the forecast [N] for an object of ``held_mass_kg`` (None = 0.8 kg)."""
        if self.mass_slope is None:
            return self.profile.copy()
        mass = _DEFAULT_MASS_KG if held_mass_kg is None else float(held_mass_kg)
        return self.profile + self.mass_slope * mass

    def step(self, state, wrench, held_mass_kg: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """GripForecaster's step: the wrench is read by nobody. Returns (state, forecast)."""
        return np.zeros(0), self.forecast(held_mass_kg)

    # -- files --------------------------------------------------------------------------------------------
    def save(self, path: str | Path) -> Path:
        """Write the arrays to ``path`` (.npz)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        arrays = {"profile": self.profile, "rate_hz": np.array(self.rate_hz)}
        if self.mass_slope is not None:
            arrays["mass_slope"] = self.mass_slope
        arrays["fitted_on"] = np.array(json.dumps(self.fitted_on))
        with open(path, "wb") as f:
            np.savez(f, **arrays)
        return path

    @classmethod
    def load(cls, path: str | Path | None = None) -> ConstantMeanForecaster:
        """Read a file :meth:`save` wrote (None = the shipped one); no pickle is executed.

        Raises:
            ValueError: naming the file when it cannot be read or a field is missing or malformed.
        """
        path = Path(DEFAULT_CONSTANT if path is None else path)
        try:
            with np.load(path, allow_pickle=False) as z:
                fields = {name: z[name] for name in z.files}
            return cls(
                profile=fields["profile"],
                mass_slope=fields.get("mass_slope"),
                rate_hz=float(fields["rate_hz"]),
                fitted_on=json.loads(str(fields.get("fitted_on", '""'))),
            )
        except (OSError, KeyError, ValueError, TypeError, json.JSONDecodeError) as e:
            raise ValueError(f"{path}: not a constant-mean forecaster file: {e}") from e


def fit_constant_forecaster(
    model_path: str | Path, handovers: Sequence, *, test_pairs: Sequence[int] | None = None
) -> ConstantMeanForecaster:
    """The constant-mean forecaster of a trained model's data: :class:`ConstantBaseline` fitted on the
    handovers of every pair but the test pairs, cut into the checkpoint's windows.

    Args:
        model_path: the trained forecaster (.npz or .pt, or the folder ``gripmpc train --out`` wrote).
        handovers: the data it was trained on (load it with the same ``--masses``).
        test_pairs: held-out pairs; None = the checkpoint's.

    Raises:
        ValueError: as :func:`gripmpc.models.evaluate` for the checkpoint and the pairs.
    """
    from gripmpc.models.evaluation import training_split

    split = training_split(model_path, handovers, test_pairs=test_pairs)
    baseline = ConstantBaseline().fit(split.train)
    return ConstantMeanForecaster(
        profile=baseline.table[0],
        mass_slope=None if baseline.mass_slope is None else baseline.mass_slope[0],
        rate_hz=split.rate_hz,
        fitted_on=(
            f"{len(split.train)} training handovers (pairs {sorted(set(split.train.pairs.tolist()))}) of the "
            f"data of {Path(split.checkpoint).name}, its windows"
        ),
    )
