"""Gripper actuator models: grip command [N] -> applied grip force [N], discrete time (python-control).

The controller (:class:`gripmpc.control.GripMPC`) and the simulated gripper in ``gripmpc.systems`` build their
actuator from the same function, :func:`grip_actuator`, so that plant and controller agree.
"""

from __future__ import annotations

import functools
import math

import control as ct
import numpy as np

__all__ = [
    "as_discrete_actuator",
    "dc_gain",
    "grip_actuator",
    "actuator_observer_gain",
    "steady_state",
    "state_from_grip",
]


def grip_actuator(
    dt: float,
    bandwidth_hz: float = 30.0,
    damping: float = 0.7,
    *,
    model: ct.StateSpace | ct.TransferFunction | None = None,
) -> ct.StateSpace:
    """Discrete actuator model: grip command [N] -> applied grip force [N], period ``dt``.

    By default a continuous second-order lag ``wn² / (s² + 2 ζ wn s + wn²)`` with ``wn = 2π bandwidth_hz``
    and ``ζ = damping`` (unit DC gain), discretised by zero-order hold at ``dt``. With ``model`` given, that
    SISO model is used instead (see :func:`as_discrete_actuator`); ``bandwidth_hz`` and ``damping`` are then
    ignored.

    Args:
        dt: sample period [s], finite and > 0 (the controller's or the plant's period).
        bandwidth_hz: natural frequency of the default lag [Hz], > 0.
        damping: damping ratio of the default lag [-], > 0.
        model: optional user SISO ``control.TransferFunction`` or ``control.StateSpace``, continuous
            (discretised by ZOH at ``dt``) or discrete with period ``dt`` (used as is).

    Returns:
        A discrete ``control.StateSpace`` (``sys.dt == dt``) with one input (``command`` [N]) and one output
        (``grip`` [N]).

    Raises:
        ValueError: naming ``dt``, ``bandwidth_hz``, ``damping`` or ``model`` when it is invalid.
    """
    _check_dt(dt)
    if model is not None:
        return as_discrete_actuator(model, dt, name="model")
    if not (math.isfinite(bandwidth_hz) and bandwidth_hz > 0):
        raise ValueError(f"bandwidth_hz: must be finite and > 0, got {bandwidth_hz!r}")
    if not (math.isfinite(damping) and damping > 0):
        raise ValueError(f"damping: must be finite and > 0, got {damping!r}")
    return _named(_default_lag(dt, bandwidth_hz, damping), dt)


@functools.lru_cache(maxsize=16)
def _default_lag(dt: float, bandwidth_hz: float, damping: float) -> ct.StateSpace:
    """The default second-order lag of :func:`grip_actuator`, discretised by zero-order hold at ``dt`` [s].

    Cached: the controller and the plant of every diagram a process builds ask for the same few (a campaign's
    runs), and the discretisation (a matrix exponential) is the costly part. The caller gets a fresh copy
    (:func:`_named` builds a new system from the matrices), so the cached one is never handed out.
    """
    wn = 2.0 * math.pi * bandwidth_hz  # [rad/s]
    # State x = [grip [N], grip rate / wn [N]]: the same transfer function wn² / (s² + 2ζ wn s + wn²) in
    # well-scaled coordinates (x[0] is the applied grip itself).
    continuous = ct.ss([[0.0, wn], [-wn, -2.0 * damping * wn]], [[0.0], [wn]], [[1.0, 0.0]], [[0.0]])
    return ct.c2d(continuous, dt, method="zoh")


def as_discrete_actuator(
    model: ct.StateSpace | ct.TransferFunction, dt: float, *, name: str = "actuator"
) -> ct.StateSpace:
    """A user actuator model as a discrete SISO state space with period ``dt``.

    Args:
        model: SISO ``control.TransferFunction`` or ``control.StateSpace``, command [N] -> grip [N].
            Continuous (``model.dt == 0``): discretised by zero-order hold at ``dt``. Discrete with
            ``model.dt == dt`` (to 1e-9 relative), or with an unspecified timebase (``dt=True``): used as is.
        dt: sample period [s], > 0.
        name: the argument name to put in error messages.

    Returns:
        A discrete ``control.StateSpace`` with ``sys.dt == dt``, finite matrices, one input, one output.

    Raises:
        ValueError: naming ``name`` if the model is not a python-control LTI model, not SISO, has no state,
            has a different sample period, or has non-finite matrices; naming ``dt`` if ``dt`` is invalid.
    """
    _check_dt(dt)
    if isinstance(model, ct.TransferFunction):
        if model.ninputs != 1 or model.noutputs != 1:
            raise ValueError(f"{name}: must be SISO, got {model.ninputs} inputs and {model.noutputs} outputs")
        try:
            model = ct.ss(model)
        except (ValueError, ct.ControlMIMONotImplemented) as e:  # e.g. improper transfer functions
            raise ValueError(f"{name}: cannot be realised as a state space: {e}") from e
    if not isinstance(model, ct.StateSpace):
        raise ValueError(
            f"{name}: expected a control.StateSpace or control.TransferFunction, got {type(model).__name__}"
        )
    if model.ninputs != 1 or model.noutputs != 1:
        raise ValueError(f"{name}: must be SISO, got {model.ninputs} inputs and {model.noutputs} outputs")
    if model.nstates == 0:
        raise ValueError(f"{name}: a static gain has no dynamics; give at least one state")
    if model.dt is None or model.dt == 0:  # continuous (None: python-control's unspecified = continuous)
        model = ct.c2d(model, dt, method="zoh")
    elif model.dt is True:
        model = ct.ss(model.A, model.B, model.C, model.D, dt)
    elif not math.isclose(float(model.dt), dt, rel_tol=1e-9, abs_tol=0.0):
        raise ValueError(f"{name}: discrete with period {model.dt} s, but the controller period dt is {dt} s")
    for label, matrix in (("A", model.A), ("B", model.B), ("C", model.C), ("D", model.D)):
        if not np.isfinite(matrix).all():  # python-control keeps float64 arrays
            raise ValueError(f"{name}: matrix {label} is not finite")
    return _named(model, dt)


def steady_state(actuator: ct.StateSpace, command: float) -> np.ndarray:
    """Actuator state (nx,) at rest under a constant ``command`` [N]: ``x = (I - A)^-1 B u``.

    Raises:
        ValueError: naming ``actuator`` if it has an integrator (I - A singular).
    """
    a, b = actuator.A, actuator.B[:, 0]  # python-control's matrices are float64 arrays
    try:
        return np.linalg.solve(np.eye(a.shape[0]) - a, b * float(command))
    except np.linalg.LinAlgError as e:
        raise ValueError("actuator: has a pole at z = 1 (integrator); no steady state exists") from e


def dc_gain(actuator: ct.StateSpace) -> float:
    """Steady-state grip [N] per N of constant command."""
    x = steady_state(actuator, 1.0)
    return float(actuator.C[0] @ x + actuator.D[0, 0])


def state_from_grip(actuator: ct.StateSpace, grip: float) -> np.ndarray:
    """The actuator state (nx,) at rest with applied grip ``grip`` [N] (command = grip / DC gain).

    Raises:
        ValueError: naming ``actuator`` if its DC gain is zero or it has an integrator.
    """
    gain = dc_gain(actuator)
    if abs(gain) < 1e-12:
        raise ValueError("actuator: DC gain is zero; a measured grip does not determine a steady state")
    return steady_state(actuator, float(grip) / gain)


def actuator_observer_gain(
    actuator: ct.StateSpace, process_noise: float = 1.0, measurement_noise: float = 0.01
) -> np.ndarray:
    """Steady-state Kalman gain L (nx,) for estimating the actuator state from the measured grip.

    Model: ``x[k+1] = A x[k] + B (u[k] + w[k])``, ``y[k] = C x[k] + D u[k] + v[k]`` with white ``w``
    (variance ``process_noise`` [N²], a disturbance on the command) and ``v`` (variance
    ``measurement_noise`` [N²]). ``L`` is ``control.dlqe``'s predictor-form gain
    ``L = A P Cᵀ (C P Cᵀ + R)⁻¹``: each period, with command ``u`` and measured grip ``y``,
    ``x̂ ← A x̂ + B u + L (y - C x̂ - D u)`` is the estimate of the state at the next sample.

    Raises:
        ValueError: naming ``process_noise`` or ``measurement_noise`` when not finite and > 0.
    """
    for label, value in (("process_noise", process_noise), ("measurement_noise", measurement_noise)):
        if not (math.isfinite(value) and value > 0):
            raise ValueError(f"{label}: must be finite and > 0, got {value!r}")
    matrices = tuple(_frozen(m) for m in (actuator.A, actuator.B, actuator.C))
    return _kalman_gain(*matrices, float(process_noise), float(measurement_noise)).copy()


@functools.lru_cache(maxsize=16)
def _kalman_gain(a, b, c, process_noise: float, measurement_noise: float) -> np.ndarray:
    """``control.dlqe``'s gain (nx,) of :func:`actuator_observer_gain` for the matrices ``a``, ``b``, ``c``
    (nested tuples of floats, see :func:`_frozen`), cached: every controller a process builds for the same
    actuator and noises (a campaign's runs) shares one Riccati solve. Callers get a copy."""
    gain, _, _ = ct.dlqe(
        np.array(a), np.array(b), np.array(c), np.array([[process_noise]]), np.array([[measurement_noise]])
    )
    return gain[:, 0]


def _frozen(matrix: np.ndarray) -> tuple[tuple[float, ...], ...]:
    """A 2-D float matrix as nested tuples of floats: hashable, and exactly the same numbers."""
    return tuple(tuple(row) for row in np.asarray(matrix, dtype=float).tolist())


def _check_dt(dt: float) -> None:
    if isinstance(dt, bool) or not isinstance(dt, int | float) or not (math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt: must be a finite period > 0 [s], got {dt!r}")


def _named(model: ct.StateSpace, dt: float) -> ct.StateSpace:
    return ct.ss(
        model.A,
        model.B,
        model.C,
        model.D,
        dt,
        inputs=["command"],
        outputs=["grip"],
        name="grip_actuator",
    )
