"""The giver's grip actuator as a Drake system: grip command -> applied grip -> finger joint forces; and the
geometry of its finger pads (which the grip controller needs, and the simulated gripper is built with)."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import LeafSystem

from gripmpc.control.actuator import dc_gain, grip_actuator, state_from_grip
from gripmpc.data.handover import GRIP_THRESHOLD, RATE_HZ

PAD_SPHERE_X = 0.007
"""|x| [m] of the giver's finger-pad contact spheres in the finger frame (grid +-7 mm along x, +-15 mm along
z; see ``gripmpc/sim/models/gripper.sdf``)."""

PAD_SPHERE_Z = 0.015
"""|z| [m] of the giver's finger-pad contact spheres in the finger frame."""

PAD_TORSION_RADIUS = float(np.hypot(PAD_SPHERE_X, PAD_SPHERE_Z))
"""[m] distance of every pad sphere from the pad's centre: the radius at which a pad resists a twist about
the squeeze axis (16.6 mm); the grip controller's torsion radius."""


def check_finger_options(
    *,
    open_threshold: float = GRIP_THRESHOLD,
    regrip_threshold: float,
    open_delay: float,
    open_force: float,
    prefix: str = "",
) -> None:
    """Check the finger logic's options (as :class:`GripActuator` documents them).

    Raises:
        ValueError: naming the first option out of range as ``<prefix><name>`` (e.g.
            ``prefix="scenario.controller.fingers."`` for a scenario's fields).
    """
    for name, value, low, strict in (
        ("open_threshold", open_threshold, 0.0, True),
        ("open_delay", open_delay, 0.0, False),
        ("open_force", open_force, 0.0, True),
    ):
        if not np.isfinite(value) or value < low or (strict and value == low):
            raise ValueError(
                f"{prefix}{name}: expected a finite value {'>' if strict else '>='} {low}, got {value}"
            )
    if not (np.isfinite(regrip_threshold) and regrip_threshold >= open_threshold):
        raise ValueError(
            f"{prefix}regrip_threshold: expected a finite value >= open_threshold = {open_threshold}, "
            f"got {regrip_threshold}"
        )


class GripActuator(LeafSystem):
    """The MPC's python-control actuator model (:func:`gripmpc.control.actuator.grip_actuator`) as discrete
    state, driving the two finger joints of a parallel-jaw gripper.

    Input ports:
        grip_force_command: (1,) commanded grip [N] (held between the controller's ticks). A non-finite
            command is ignored (the last finite one is kept).
    Output ports:
        grip_force: (1,) applied grip force [N] = C x, the normal force each finger presses with.
        finger_forces: (2,) generalized forces [N] on the (left, right) finger joints, whose axes are +y_G:
            squeezing, (-g, +g) with g = max(grip_force, 0); open, (+open_force, -open_force).
    Both outputs come from state only (no direct feedthrough).

    Opening after a release: once the command has spent ``open_delay`` [s] in total below ``open_threshold``
    [N] since it last reached ``regrip_threshold`` [N] (the handover's release is complete and the controller
    no longer asks for grip), the fingers are driven open with ``open_force`` against their joint limits, so
    the giver's fingers come off the baton. A command at or above ``regrip_threshold`` resets that time and
    closes the fingers again at once (re-grip, e.g. when the taker aborts). Commands between the two
    thresholds neither count nor reset (hysteresis: the no-slip floor of a noisy, nearly zero load flickers
    around GRIP_THRESHOLD and must neither keep the fingers on the baton nor close them again).

    State (discrete, period ``dt``): the actuator state x (nx), the last finite command (1), and the time [s]
    the command has spent below the threshold since it last reached the re-grip threshold (1); and the two
    outputs as of that state (1, 2), so that they are state output ports.
    """

    def __init__(
        self,
        *,
        dt: float = 1.0 / RATE_HZ,
        bandwidth_hz: float = 30.0,
        damping: float = 0.7,
        initial_grip: float = 0.0,
        open_threshold: float = GRIP_THRESHOLD,
        regrip_threshold: float = 2.0 * GRIP_THRESHOLD,
        open_delay: float = 0.1,
        open_force: float = 2.0,
    ):
        """Make the actuator.

        Args:
            dt: update period [s], > 0; the model is discretised (ZOH) at dt. The default, 1/120 s, is the
                MPC's own period, so the MPC's actuator model and this one are the same discrete system (and
                the finger forces, a zero-order hold between updates, cost no Python per plant step).
            bandwidth_hz: natural frequency [Hz] of the actuator lag (the MPC config's actuator_bandwidth_hz).
            damping: damping ratio of the lag (the MPC config's actuator_damping).
            initial_grip: grip [N] at rest at t = 0 (the state starts at its steady state), >= 0.
            open_threshold: command [N] below which the fingers count as released, > 0.
            regrip_threshold: command [N] at or above which the fingers (re)close, >= open_threshold.
            open_delay: time [s] below the threshold after which the fingers open, >= 0.
            open_force: force [N] per finger that opens the fingers, > 0.

        Raises:
            ValueError: naming the argument that is out of range.
        """
        super().__init__()
        self._model = grip_actuator(dt, bandwidth_hz, damping)  # ValueError naming dt/bandwidth/damping
        if not (np.isfinite(initial_grip) and initial_grip >= 0):
            raise ValueError(f"initial_grip: expected a finite value >= 0.0, got {initial_grip}")
        check_finger_options(
            open_threshold=open_threshold,
            regrip_threshold=regrip_threshold,
            open_delay=open_delay,
            open_force=open_force,
        )
        self._A = np.asarray(self._model.A, float)
        self._B = np.asarray(self._model.B, float)[:, 0]
        self._C = np.asarray(self._model.C, float)[0]
        if np.any(np.asarray(self._model.D, float) != 0):
            raise ValueError("actuator model: must be strictly proper (D = 0) so its output is state")
        self._dt = float(dt)
        self._open_threshold = float(open_threshold)
        self._regrip_threshold = float(regrip_threshold)
        self._open_delay = float(open_delay)
        self._open_force = float(open_force)

        self._command = self.DeclareVectorInputPort("grip_force_command", 1)
        # One state group (fewer Python-Drake crossings per 1 ms tick): [x (nx), last command, time below].
        self._nx = nx = self._A.shape[0]
        x0 = state_from_grip(self._model, initial_grip)
        self._state = self.DeclareDiscreteState(
            np.concatenate([x0, [initial_grip / dc_gain(self._model), 0.0]])
        )
        self._i_last, self._i_below = nx, nx + 1
        # The outputs are state too, written by the update from the new actuator state: the plant reads the
        # finger forces at every step, and no Python runs for it (a state output port is Drake's C++).
        grip0 = self._grip_of(x0)
        self._grip = self.DeclareDiscreteState(np.array([grip0]))
        self._fingers = self.DeclareDiscreteState(self._fingers_of(grip0, 0.0))
        self.DeclarePeriodicDiscreteUpdateEvent(self._dt, 0.0, self._update)
        self.DeclareStateOutputPort("grip_force", self._grip)
        self.DeclareStateOutputPort("finger_forces", self._fingers)

    @property
    def model(self):
        """The discrete python-control model (command [N] -> grip [N]) at period dt."""
        return self._model

    def _is_open(self, below: float) -> bool:
        return below > 0.0 and below >= self._open_delay - 1e-9

    def is_open(self, context) -> bool:
        """Whether the fingers are being driven open (the command stayed below the threshold long enough)."""
        return self._is_open(context.get_discrete_state(self._state).GetAtIndex(self._i_below))

    def _update(self, context, discrete_state):
        u = self._command.Eval(context)[0]
        old = context.get_discrete_state(self._state).get_value()
        new = old.copy()
        if not np.isfinite(u):
            u = old[self._i_last]
        nx = self._nx
        new[:nx] = self._A @ old[:nx] + self._B * u
        new[self._i_last] = u
        if u >= self._regrip_threshold:
            new[self._i_below] = 0.0
        elif u < self._open_threshold:
            new[self._i_below] = old[self._i_below] + self._dt
        # set_value: one pybind call per group (get_mutable_vector + SetFromVector are two)
        discrete_state.set_value(self._state, new)
        grip = self._grip_of(new[:nx])
        discrete_state.set_value(self._grip, [grip])
        discrete_state.set_value(self._fingers, self._fingers_of(grip, new[self._i_below]))

    def _grip_of(self, x: np.ndarray) -> float:
        """Applied grip [N] = C x of the actuator state x (nx,)."""
        return float(self._C @ x)

    def _fingers_of(self, grip: float, below: float) -> np.ndarray:
        """(2,) finger joint forces [N] at applied ``grip`` [N] after ``below`` [s] below the threshold."""
        if self._is_open(below):
            return np.array([self._open_force, -self._open_force])
        grip = max(grip, 0.0)
        return np.array([-grip, grip])
