"""From the robot's wrist sensor to the baton's middle sensor the forecaster was trained on (numpy only).

The training wrench is the Handovers@RPL baton's *middle* sensor (frame I, :mod:`gripmpc.data.handover`),
mounted between the giver's and the taker's halves. It does not see the object's weight the way a robot's
wrist sensor does:

* **Share of the weight.** In the giver-only hold the middle sensor carries only the taker's half and reads
  f_y = -0.28·m·g; in the taker-only hold it carries the giver's half and reads +0.52·m·g (hold means of
  the real recording; the raw readings, before any tare). A full transfer of the weight m·g therefore moves
  the tared f_y by only kappa = 0.28 + 0.52 = 0.80 of m·g: the rest of the weight (the sensor's own body
  between its flanges, the hands' overlap) never passes through the sensor. The wrist sensor holds the whole
  object: when the taker takes a load F_t, the tared wrist force (mapped into I by
  ``gripmpc.systems.frames.interaction_wrench``) moves by all of F_t.
* **Another point.** The wrist's torques are about G's origin (the robot's grasp centre); the middle sensor's
  about its own centre S. Moving a wrench from G to S: tau_S = tau_G - r_GS x f, with r_GS the position of S
  relative to G, in I. In the recording the transferred load acts almost through S: at the full transfer the
  tared torques moved by Tx = 0.010 m · f_y and Tz = -0.014 m · f_y, i.e. the load's line of action lies at
  r_SP = (-0.014, ·, -0.010) m from S. For a wrist load through the grasp axis (tau_G = 0) the map gives the
  same torques with r_GS = -r_SP = (0.014, 0, 0.010) m, the default.
* **Horizontal forces** between the hands (a pull along z_I, a lateral push along x_I) pass through the
  sensor whole (share 1): nothing else connects the two halves.

The map (:func:`wrist_to_middle_sensor`, a (6, 6) matrix from :func:`middle_sensor_matrix`) is linear:

    f_S = diag(s_x, kappa, s_z) · f_I,      tau_S = kappa · (tau_I - r_GS x f_I)

for a tared wrist wrench ``[f_I, tau_I]`` already expressed in I. ``tests/data/test_sensor_map.py`` checks
kappa, the lever and the mapped full transfer against the real recording.
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np

GRAVITY = 9.81
"""Gravitational acceleration [m/s²] (as the synthetic generator's)."""


@dc.dataclass
class MiddleSensorMap:
    """How the baton's middle sensor sees a load that the robot's wrist sensor sees in full.

    Defaults are measured on the real Handovers@RPL recording (``tests/fixtures``, 0.8 kg baton).
    """

    giver_hold_share: float = 0.28  # [-] -f_y / (m g) of the middle sensor in the giver-only hold (raw)
    taker_hold_share: float = 0.52  # [-] +f_y / (m g) of the middle sensor in the taker-only hold (raw)
    horizontal_share: float = 1.0  # [-] share of a horizontal force between the hands (x_I, z_I) it reads
    r_GS: list[float] = dc.field(default_factory=lambda: [0.014, 0.0, 0.010])  # [m] S from G's origin, in I

    @property
    def vertical_share(self) -> float:
        """kappa [-]: the share of a vertical load passed from giver to taker that the middle sensor reads."""
        return self.giver_hold_share + self.taker_hold_share


def _validate(m: MiddleSensorMap) -> np.ndarray:
    for name in ("giver_hold_share", "taker_hold_share", "horizontal_share"):
        value = getattr(m, name)
        if not (isinstance(value, int | float) and 0.0 <= value <= 2.0):
            raise ValueError(f"MiddleSensorMap.{name}: expected a share in [0, 2], got {value!r}")
    r = np.asarray(m.r_GS, dtype=float)
    if r.shape != (3,) or not np.isfinite(r).all():
        raise ValueError(f"MiddleSensorMap.r_GS: expected a finite (3,) vector [m], got {m.r_GS!r}")
    return r


def middle_sensor_matrix(sensor_map: MiddleSensorMap | None = None) -> np.ndarray:
    """(6, 6) matrix M with ``W_S = M @ W_I``: tared middle-sensor wrench from the tared wrist wrench in I.

    Args:
        sensor_map: the map's parameters (default: measured on the real recording).

    Raises:
        ValueError: naming the field of ``sensor_map`` that is out of range.
    """
    m = sensor_map or MiddleSensorMap()
    r = _validate(m)
    kappa = m.vertical_share
    cross = np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])  # r x f = cross @ f
    out = np.zeros((6, 6))
    out[:3, :3] = np.diag([m.horizontal_share, kappa, m.horizontal_share])
    out[3:, :3] = -kappa * cross
    out[3:, 3:] = kappa * np.eye(3)
    return out


def wrist_to_middle_sensor(wrench_I, sensor_map: MiddleSensorMap | None = None) -> np.ndarray:
    """The tared wrench the baton's middle sensor would read, from the robot's tared wrist wrench in I.

    Args:
        wrench_I: (..., 6) tared wrist wrench [N, N·m] in the interaction frame I, torques about G's origin
            (``gripmpc.systems.frames.interaction_wrench`` of the wrist port): f_y = the vertical load the
            taker has taken over.
        sensor_map: the map's parameters (default: measured on the real recording).

    Returns:
        (..., 6) tared middle-sensor wrench [N, N·m] in I, torques about the sensor's centre: the forecaster's
        input.

    Raises:
        ValueError: if the last axis of ``wrench_I`` is not 6, or a ``sensor_map`` field is out of range.
    """
    w = np.asarray(wrench_I, dtype=float)
    if w.ndim == 0 or w.shape[-1] != 6:
        raise ValueError(f"wrench_I: expected shape (6,) or (..., 6), got {w.shape}")
    return w @ middle_sensor_matrix(sensor_map).T


def held_mass_kg(hold_wrench, gravity: float = GRAVITY) -> float:
    """Mass [kg] of the held object from the wrist wrench of a static hold: |f| / g.

    Args:
        hold_wrench: (6,) wrist wrench [N, N·m] while the robot holds the object alone and still (e.g. the
            giver-only hold tare, :func:`gripmpc.data.giver_hold_tare` of the wrist samples), any frame.
        gravity: [m/s²], > 0.

    Raises:
        ValueError: if ``hold_wrench`` is not a finite (6,) vector or ``gravity`` <= 0.
    """
    w = np.asarray(hold_wrench, dtype=float)
    if w.shape != (6,) or not np.isfinite(w).all():
        raise ValueError(f"hold_wrench: expected a finite (6,) wrench, got {w.tolist()}")
    if not gravity > 0:
        raise ValueError(f"gravity: expected > 0, got {gravity}")
    return float(np.linalg.norm(w[:3]) / gravity)
