"""The giver's wrist force/torque sensor: the wrist weld's reaction at 120 Hz, zeroed, with faults.

A real F/T sensor samples its strain gauges far faster than it reports and low-pass filters at that internal
rate (the ATI Axia manual, "Sample Rate" and "Low-Pass Filter": 0.5–8 kHz internally; its filters run at the
internal rate, so a report at a slower data rate does not alias higher frequencies). The sensor here does the
same with a box-car: each report is the mean of the internal samples taken since the previous one. Without
it, a 120 Hz report of the instantaneous reaction catches or misses a contact transient of a few ms by
chance (a taker's touch), and what the release trigger sees changes with the plant's time step.
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import ModelInstanceIndex, WeldJoint
from pydrake.systems.framework import LeafSystem

from gripmpc.data.handover import RATE_HZ

_BLOCK = 1024  # samples per block of random numbers (see WristForceTorqueSensor._draws)


def reaction_to_wrist_wrench(
    reaction_coeffs: np.ndarray, gripper_weight_G: np.ndarray, p_GScm_G: np.ndarray
) -> np.ndarray:
    """Turn the wrist weld's reaction into the wrench the gripper applies to what it holds.

    This is the ONE place where Drake's ``[tau, f]`` order becomes gripmpc's ``[f, tau]``.

    The weld's reaction ``F_CJc_Jc`` is the spatial force the world applies to the palm (the child), at the
    joint's child frame Jc = G, expressed in G. For a gripper at rest, Newton-Euler on the gripper gives
    the wrench on the held object about G: f = f_world + w, tau = tau_world + p_GScm x w, where w (3,) is the
    gripper's weight [N] in G and p_GScm its centre of mass in G [m]. A static hold of mass m thus reads
    f = (0, 0, +m g) with z_G up (a real robot zeroes its sensor with the empty gripper the same way).

    Args:
        reaction_coeffs: (6,) ``SpatialForce.get_coeffs()`` of the weld reaction: [tx, ty, tz, fx, fy, fz]
            [N m, N], in G, about G's origin.
        gripper_weight_G: (3,) the gripper's weight m_G g [N], expressed in G.
        p_GScm_G: (3,) the gripper's centre of mass [m], in G.

    Returns:
        (6,) wrench [fx, fy, fz, tx, ty, tz] [N, N m] applied by the gripper to the object, in G, about G.
    """
    tau_world, f_world = reaction_coeffs[:3], reaction_coeffs[3:]
    (px, py, pz), (wx, wy, wz) = p_GScm_G, gripper_weight_G
    p_cross_w = np.array([py * wz - pz * wy, pz * wx - px * wz, px * wy - py * wx])  # (np.cross is slow)
    return np.concatenate([f_world + gripper_weight_G, tau_world + p_cross_w])


class WristForceTorqueSensor(LeafSystem):
    """A wrist force/torque sensor on the giver's palm weld, sampled at 120 Hz with optional faults.

    Input ports:
        reaction_forces: abstract, the plant's ``reaction_forces`` output (std::vector<SpatialForce>).
    Output ports:
        wrench: (6,) [fx, fy, fz, tx, ty, tz] [N, N m], the wrench the gripper applies to what it holds,
            in G about G's origin (a static hold of mass m reads (0, 0, m g, 0, 0, 0)), zeroed for the empty
            gripper with the plant's gripper mass and centre of mass. Held (zero-order hold) between samples;
            it is state, so it never feeds through. A dropped sample is NaN in all six entries.

    Each sample k (at t = k * period) is the true wrench (the mean of the internal samples taken in
    ``[(k-1) * period, k * period)`` when ``internal_period`` is set, else the wrench at that instant)
    + bias + N(0, noise_std^2) noise, then quantised;
    torque entries use ``torque_scale`` [m] times the force figures. The noise and dropout of sample k come
    from ``numpy.random.default_rng([seed, k // 1024])`` (row k % 1024), with k a state counter, so cloned
    contexts and replays give identical samples.

    State (discrete): the held sample (6), the sample counter (1); with ``internal_period``, the running sum
    of the internal samples and their count (7), and that sum and count at the last report (7).
    """

    def __init__(
        self,
        plant: MultibodyPlant,
        weld: WeldJoint,
        gripper: ModelInstanceIndex,
        *,
        period: float = 1.0 / RATE_HZ,
        internal_period: float | None = None,
        noise_std: float = 0.0,
        bias: float = 0.0,
        drift_rate: float = 0.0,
        quantization: float = 0.0,
        dropout_probability: float = 0.0,
        torque_scale: float = 0.05,
        seed: int = 0,
    ):
        """Make the sensor for a finalized plant.

        Args:
            plant: the finalized plant holding ``weld``.
            weld: the wrist weld (parent: world, child: the gripper palm, child frame = G).
            gripper: the gripper's model instance; its mass and centre of mass (default context) are zeroed.
            period: sample period [s], > 0 (default 1/120 s).
            internal_period: internal sampling period [s] (0 < internal_period <= period), e.g. the plant's
                time step; each report is the mean of the internal samples since the previous report. None:
                each report samples the wrench at its own instant.
            noise_std: standard deviation [N] of white noise on each force entry (torques: x torque_scale).
            bias: constant offset [N] on each force entry (torques: x torque_scale).
            drift_rate: rate [N/s] at which the offset of each force entry drifts from ``bias``
                (torques: x torque_scale): at time t the offset is ``bias + drift_rate * t``.
            quantization: resolution [N] of the force entries (torques: x torque_scale); 0 = none.
            dropout_probability: chance in [0, 1) that a sample is dropped (NaN in all six entries).
            torque_scale: length [m] that turns the force figures into torque figures [N m], > 0.
            seed: seed of the noise and dropout streams.

        Raises:
            ValueError: if the plant is not finalized, the weld's child frame is not its body frame, or an
                option is out of range.
        """
        super().__init__()
        if not plant.is_finalized():
            raise ValueError("plant: must be finalized before making a WristForceTorqueSensor")
        for name, value in (("noise_std", noise_std), ("quantization", quantization)):
            if not (np.isfinite(value) and value >= 0):
                raise ValueError(f"{name}: expected a finite value >= 0, got {value}")
        if not (np.isfinite(period) and period > 0):
            raise ValueError(f"period: expected a finite value > 0, got {period}")
        if internal_period is not None and not (
            np.isfinite(internal_period) and 0 < internal_period <= period
        ):
            raise ValueError(
                f"internal_period: expected None or a value in (0, period = {period}], got {internal_period}"
            )
        for name, value in (("bias", bias), ("drift_rate", drift_rate)):
            if not np.isfinite(value):
                raise ValueError(f"{name}: expected a finite value, got {value}")
        if not (0.0 <= dropout_probability < 1.0):
            raise ValueError(f"dropout_probability: expected a value in [0, 1), got {dropout_probability}")
        if not (np.isfinite(torque_scale) and torque_scale > 0):
            raise ValueError(f"torque_scale: expected a finite value > 0, got {torque_scale}")
        child = weld.frame_on_child()
        if not child.GetFixedPoseInBodyFrame().IsExactlyIdentity():
            raise ValueError("weld: its child frame must be the gripper's body frame G")

        self._weld_index = int(weld.index())
        self._period = float(period)
        scale = np.array([1.0, 1.0, 1.0, torque_scale, torque_scale, torque_scale])
        self._noise = noise_std * scale
        self._bias = bias * scale
        self._drift = drift_rate * scale
        self._quantum = quantization * scale
        self._dropout = float(dropout_probability)
        self._seed = int(seed)
        self._random = bool(self._dropout > 0.0 or np.any(self._noise > 0))
        self._block_index, self._block = -1, None  # cache of _draws (see there)

        context = plant.CreateDefaultContext()
        X_WG: RigidTransform = child.CalcPoseInWorld(context)
        mass = plant.CalcTotalMass(context, [gripper])
        p_WScm = plant.CalcCenterOfMassPositionInWorld(context, [gripper])
        g_W = plant.gravity_field().gravity_vector()
        R_GW = X_WG.rotation().inverse()
        self._weight_G = R_GW.multiply(mass * g_W)  # (3,) [N], in G
        self._p_GScm = X_WG.inverse().multiply(p_WScm)  # (3,) [m], in G
        self.gripper_mass = float(mass)
        """Mass [kg] of the empty gripper that the sensor zeroes."""

        self._reaction = self.DeclareAbstractInputPort(
            "reaction_forces",
            AbstractValue.Make(plant.get_reaction_forces_output_port().Allocate().get_value()),
        )
        self._sample = self.DeclareDiscreteState(6)
        self._count = self.DeclareDiscreteState(1)
        self._internal_period = None if internal_period is None else float(internal_period)
        if self._internal_period is not None:
            # Two events write disjoint groups, so their order at a common instant does not matter: the
            # internal one adds to the running sum, the report takes the difference since its last report.
            self._running = self.DeclareDiscreteState(7)  # [sum of the raw reactions (6), their count]
            self._reported = self.DeclareDiscreteState(7)  # the running sum and count at the last report
            self.DeclarePeriodicDiscreteUpdateEvent(self._internal_period, 0.0, self._accumulate)
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self._update)
        self.DeclareStateOutputPort("wrench", self._sample)

    @property
    def period(self) -> float:
        """Sample period [s]."""
        return self._period

    @property
    def internal_period(self) -> float | None:
        """Internal sampling period [s] of the box-car filter (None: none)."""
        return self._internal_period

    def true_wrench(self, context) -> np.ndarray:
        """(6,) the fault-free wrench [N, N m] in G that the current input gives (no state change)."""
        reaction = self._reaction.Eval(context)[self._weld_index]
        return reaction_to_wrist_wrench(reaction.get_coeffs(), self._weight_G, self._p_GScm)

    def _draws(self, k: int) -> np.ndarray:
        """The random numbers of sample k: block k // _BLOCK of default_rng([seed, block]), cached.

        The cache (the last block) changes no result: sample k's numbers depend on (seed, k) only.
        """
        block = k // _BLOCK
        if self._block_index != block:
            rng = np.random.default_rng([self._seed, block])
            self._block = np.column_stack([rng.standard_normal((_BLOCK, 6)), rng.random(_BLOCK)])
            self._block_index = block
        return self._block[k % _BLOCK]

    def _accumulate(self, context, discrete_state):
        # The raw reaction coefficients are summed: the map to the wrist wrench is affine, so the mean of the
        # mapped samples is the map of their mean (one map per report, not per internal sample).
        coeffs = self._reaction.Eval(context)[self._weld_index].get_coeffs()
        running = discrete_state.get_mutable_vector(self._running).get_mutable_value()  # starts as the state
        running[:6] += coeffs
        running[6] += 1.0

    def _measured_wrench(self, context, discrete_state) -> np.ndarray:
        """(6,) the fault-free wrench of this report: the box-car mean, or the wrench at this instant."""
        if self._internal_period is None:
            return self.true_wrench(context)
        running = context.get_discrete_state(self._running).get_value()
        reported = context.get_discrete_state(self._reported).get_value()
        count = running[6] - reported[6]
        mean = (running[:6] - reported[:6]) / count if count > 0.5 else None
        discrete_state.get_mutable_vector(self._reported).SetFromVector(running)
        if mean is None:  # no internal sample yet (the first report, at t = 0)
            return self.true_wrench(context)
        return reaction_to_wrist_wrench(mean, self._weight_G, self._p_GScm)

    def _update(self, context, discrete_state):
        k = int(context.get_discrete_state(self._count).GetAtIndex(0))
        wrench = (
            self._measured_wrench(context, discrete_state) + self._bias + self._drift * (k * self._period)
        )
        if self._random:
            draws = self._draws(k)  # (7,): six standard normals and one uniform, fixed by (seed, k)
            wrench = wrench + self._noise * draws[:6]
            if draws[6] < self._dropout:
                wrench = np.full(6, np.nan)
        if np.any(self._quantum > 0):
            quantum = np.where(self._quantum > 0, self._quantum, 1.0)
            wrench = np.where(self._quantum > 0, np.round(wrench / quantum) * quantum, wrench)
        discrete_state.get_mutable_vector(self._sample).SetFromVector(wrench)
        discrete_state.get_mutable_vector(self._count).SetAtIndex(0, k + 1)


__all__ = ["WristForceTorqueSensor", "reaction_to_wrist_wrench"]
