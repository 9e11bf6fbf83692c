"""Frame mapping shared by the grip-force systems: wrist wrench in G <-> interaction wrench in I.

Two wrenches meet here, both 6-vectors ``[fx, fy, fz, tx, ty, tz]`` [N, N·m]
(:data:`gripmpc.data.handover.WRENCH_NAMES`):

* the **wrist wrench** ``W_G`` (the ``wrench`` port of the systems, the output of the wrist F/T sensor),
  expressed in the gripper frame G (origin at the grasp centre, x_G towards the taker, y_G the squeeze axis,
  z_G up), about G's origin: the wrench the gripper applies to what it holds. A static hold of mass m reads
  f = (0, 0, +m·g). Its force part is exactly the load the jaws must supply (:func:`load_from_wrench`).
* the **interaction wrench** ``W_I`` of the data set (see :mod:`gripmpc.data.handover`), expressed in the
  interaction frame I (y up, z along the handover from giver to taker, x across), tared on the giver-only
  hold: tared f_y is the vertical load the taker has taken over, tared f_z > 0 when the taker pulls away.

When the taker takes a load F_t, the gripper's upward force drops (Δf_G,z = −F_t) while the interaction
f_y rises by F_t; when the taker pulls with P towards +x_G, Δf_G,x = −P while f_z rises by P. Hence

    W_I = −blockdiag(R_IG, R_IG) · (W_G − tare_G)

with R_IG the rotation taking G coordinates to I coordinates (v_I = R_IG v_G). The default
:data:`DEFAULT_R_IG` maps z_G → y_I, x_G → z_I and y_G → x_I (a proper rotation, det = +1). The tare is
:func:`gripmpc.data.giver_hold_tare` on the wrist wrench (never re-implemented here).
"""

from __future__ import annotations

import numpy as np

DEFAULT_R_IG = np.array(
    [
        [0.0, 1.0, 0.0],  # x_I = y_G (across the handover: the squeeze axis)
        [0.0, 0.0, 1.0],  # y_I = z_G (up)
        [1.0, 0.0, 0.0],  # z_I = x_G (along the handover, towards the taker)
    ]
)
"""(3, 3) default R_IG (v_I = R_IG v_G) for the default gripper pose (x_G towards the taker, z_G up)."""

_ROTATION_TOL = 1e-6


def as_rotation(R_IG, name: str = "R_IG") -> np.ndarray:
    """Check and return a proper rotation matrix.

    Args:
        R_IG: (3, 3) array-like (nested lists are fine, as a YAML config holds them).
        name: the argument or config field named in the error message.

    Returns:
        (3, 3) float array.

    Raises:
        ValueError: if ``R_IG`` is not a finite (3, 3) matrix with R Rᵀ = I and det R = +1 (to 1e-6).
    """
    try:
        R = np.asarray(R_IG, dtype=float)
    except (TypeError, ValueError) as e:
        raise ValueError(f"{name}: not a numeric (3, 3) matrix: {e}") from None
    if R.shape != (3, 3):
        raise ValueError(f"{name}: expected shape (3, 3), got {R.shape}")
    if not np.isfinite(R).all():
        raise ValueError(f"{name}: entries must be finite")
    if np.abs(R @ R.T - np.eye(3)).max() > _ROTATION_TOL or abs(np.linalg.det(R) - 1.0) > _ROTATION_TOL:
        raise ValueError(f"{name}: not a proper rotation (need R Rᵀ = I and det R = +1), got {R.tolist()}")
    return R


def _wrench_array(name: str, value) -> np.ndarray:
    """``value`` as a float array whose last axis is a 6-D wrench, or a ValueError naming ``name``."""
    w = np.asarray(value, dtype=float)
    if w.ndim == 0 or w.shape[-1] != 6:
        raise ValueError(f"{name}: expected shape (6,) or (..., 6), got {w.shape}")
    return w


def interaction_wrench(wrench_G, tare_G, R_IG=DEFAULT_R_IG) -> np.ndarray:
    """Tared interaction wrench in I from the wrist wrench in G: W_I = −blockdiag(R_IG, R_IG)(W_G − tare_G).

    Args:
        wrench_G: (..., 6) wrist wrench [N, N·m] in G, about G's origin.
        tare_G: (6,) or (..., 6) giver-only hold wrench [N, N·m] in G (:func:`gripmpc.data.giver_hold_tare`).
        R_IG: (3, 3) rotation from G to I coordinates (v_I = R_IG v_G).

    Returns:
        (..., 6) tared interaction wrench [N, N·m] in I (what the forecaster reads).

    Raises:
        ValueError: if the last axis of ``wrench_G`` or ``tare_G`` is not 6, or ``R_IG`` is not a rotation.
    """
    M = interaction_matrix(R_IG)
    w = _wrench_array("wrench_G", wrench_G)
    tare = _wrench_array("tare_G", tare_G)
    return (w - tare) @ M.T  # (..., 6): f_I = −R_IG f_G, t_I = −R_IG t_G


def interaction_matrix(R_IG=DEFAULT_R_IG) -> np.ndarray:
    """(6, 6) matrix −blockdiag(R_IG, R_IG): ``W_I = interaction_matrix(R_IG) @ (W_G − tare_G)``.

    The checked rotation turned into one matrix, for code that maps a wrench every tick (no re-validation).

    Raises:
        ValueError: if ``R_IG`` is not a proper rotation.
    """
    R = as_rotation(R_IG)
    out = np.zeros((6, 6))
    out[:3, :3] = -R
    out[3:, 3:] = -R
    return out


def wrist_wrench(interaction_I, hold_G, R_IG=DEFAULT_R_IG) -> np.ndarray:
    """Inverse of :func:`interaction_wrench`: W_G = hold_G − blockdiag(R_IGᵀ, R_IGᵀ) W_I.

    Used to replay a recorded handover (tared interaction wrench in I) as the wrist wrench a robot giver
    holding ``hold_G`` alone would read.

    Args:
        interaction_I: (..., 6) tared interaction wrench [N, N·m] in I.
        hold_G: (6,) wrist wrench [N, N·m] in G of the giver-only hold, e.g. (0, 0, m·g, 0, 0, 0).
        R_IG: (3, 3) rotation from G to I coordinates.

    Returns:
        (..., 6) wrist wrench [N, N·m] in G.

    Raises:
        ValueError: if a last axis is not 6 or ``R_IG`` is not a rotation.
    """
    M = interaction_matrix(R_IG)  # orthogonal: M⁻¹ = Mᵀ, and Mᵀ w is w @ M for row vectors
    w = _wrench_array("interaction_I", interaction_I)
    hold = _wrench_array("hold_G", hold_G)
    return hold + w @ M  # (..., 6): f_G = hold − R_IGᵀ f_I, t_G likewise


def load_from_wrench(wrench_G) -> np.ndarray:
    """The load [N] the giver's jaws still carry, in G: the force part of the wrist wrench.

    Args:
        wrench_G: (6,) wrist wrench [N, N·m] in G (a static hold of mass m gives (0, 0, m·g)).

    Returns:
        (3,) force [N] in G that the contacts must supply to the object (gripmpc.control's ``load``).
        NaN entries pass through unchanged (the MPC's fallback handles them).

    Raises:
        ValueError: if ``wrench_G`` is not a (6,) vector.
    """
    w = np.asarray(wrench_G, dtype=float)
    if w.shape != (6,):
        raise ValueError(f"wrench_G: expected shape (6,), got {w.shape}")
    return w[:3].copy()
