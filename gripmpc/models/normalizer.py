"""Per-channel normalisation of the wrench input and of the grip output, fitted on training pairs only."""

from __future__ import annotations

import dataclasses as dc

import numpy as np

_MIN_STD = 1e-6
_MIN_MASS_STD = 0.1  # [kg]


@dc.dataclass
class Normalizer:
    """Affine maps x_n = (x - mean) / std for the wrench and g_n = (g - grip_mean) / grip_std for the grip.

    Attributes:
        mean: (6,) wrench mean [N, N·m] per channel (tared wrench, interaction frame I).
        std: (6,) wrench standard deviation per channel, floored at 1e-6.
        grip_mean: giver grip mean [N].
        grip_std: giver grip standard deviation [N], floored at 1e-6.
        mass_mean: held mass mean [kg] over the training handovers (0 for a model without mass input).
        mass_std: held mass standard deviation [kg], floored at 0.1 kg (one weight class: no spread).
    """

    mean: np.ndarray
    std: np.ndarray
    grip_mean: float = 0.0
    grip_std: float = 1.0
    mass_mean: float = 0.0
    mass_std: float = 1.0

    @classmethod
    def fit(cls, wrench: np.ndarray, grip: np.ndarray, masses: np.ndarray | None = None) -> Normalizer:
        """Fit on samples.

        Args:
            wrench: (N, 6) tared wrench samples [N, N·m] (the window regions of the training handovers).
            grip: (M,) giver grip samples [N] (the output regions of the training handovers).
            masses: (K,) held mass [kg] of each training handover, or None (no mass input).

        Raises:
            ValueError: if ``wrench`` is not (N, 6) with N >= 1, ``grip`` is empty, or either is non-finite.
        """
        wrench = np.asarray(wrench, dtype=float)
        grip = np.asarray(grip, dtype=float).ravel()
        if wrench.ndim != 2 or wrench.shape[1] != 6 or len(wrench) == 0:
            raise ValueError(f"wrench: expected shape (N >= 1, 6), got {wrench.shape}")
        if grip.size == 0:
            raise ValueError("grip: no samples")
        if not (np.isfinite(wrench).all() and np.isfinite(grip).all()):
            raise ValueError("wrench/grip: non-finite samples")
        mass = {}
        if masses is not None:
            masses = np.asarray(masses, dtype=float).ravel()
            if masses.size == 0 or not (np.isfinite(masses).all() and (masses > 0).all()):
                raise ValueError("masses: expected positive finite masses [kg]")
            mass = {"mass_mean": float(masses.mean()), "mass_std": float(max(masses.std(), _MIN_MASS_STD))}
        return cls(
            mean=wrench.mean(axis=0),
            std=np.maximum(wrench.std(axis=0), _MIN_STD),
            grip_mean=float(grip.mean()),
            grip_std=float(max(grip.std(), _MIN_STD)),
            **mass,
        )

    def mass(self, m: np.ndarray) -> np.ndarray:
        """Held mass [kg] -> normalised."""
        return (m - self.mass_mean) / self.mass_std

    def wrench(self, w: np.ndarray) -> np.ndarray:
        """(..., 6) wrench [N, N·m] -> normalised."""
        return (w - self.mean) / self.std

    def grip_to_newton(self, g: np.ndarray) -> np.ndarray:
        """Normalised grip -> [N]."""
        return g * self.grip_std + self.grip_mean

    def grip(self, g: np.ndarray) -> np.ndarray:
        """Grip [N] -> normalised."""
        return (g - self.grip_mean) / self.grip_std
