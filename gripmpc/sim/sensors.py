"""The giver's wrist force/torque sensor: the wrist weld's reaction at 120 Hz, zeroed, with faults.

A real F/T sensor samples its strain gauges far faster than it reports and low-pass filters at that internal
rate (the ATI Axia manual, "Sample Rate" and "Low-Pass Filter": 0.5–8 kHz internally; its filters run at the
internal rate, so a report at a slower data rate does not alias higher frequencies). The sensor here does the
same with a box-car: each report is the mean of the internal samples taken since the previous one. Without
it, a 120 Hz report of the instantaneous reaction catches or misses a contact transient of a few ms by
chance (a taker's touch), and what the release trigger sees changes with the plant's time step.

The internal samples cost no Python per plant step: a chain of Drake ``ZeroOrderHold`` systems (C++) holds
the reaction forces of the last few internal ticks, and each 120 Hz report adds up the ones taken since the
previous report.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import ModelInstanceIndex, WeldJoint
from pydrake.systems.framework import Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ZeroOrderHold

from gripmpc.data.handover import RATE_HZ

_BLOCK = 1024  # samples per block of random numbers (see WristForceTorqueSensor._draws)


def reaction_to_wrist_wrench(
    reaction_coeffs: np.ndarray, gripper_weight_G: np.ndarray, p_GScm_G: np.ndarray
) -> np.ndarray:
    """Turn the wrist weld's reaction into the wrench the gripper applies to what it holds.

    This (through ``_wrist_wrench``, its form on Python floats, which the sensor's report calls too) is the
    ONE place where Drake's ``[tau, f]`` order becomes gripmpc's ``[f, tau]``.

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
    coeffs = np.asarray(reaction_coeffs, dtype=float).tolist()
    return np.array(_wrist_wrench(coeffs, _zeroing(gripper_weight_G, p_GScm_G).tolist()))


def _wrist_wrench(coeffs: list[float], zeroing: list[float]) -> list[float]:
    """:func:`reaction_to_wrist_wrench` on Python floats: (6,) [tau, f] reordered, plus :func:`_zeroing`."""
    tx, ty, tz, fx, fy, fz = coeffs
    return [
        fx + zeroing[0],
        fy + zeroing[1],
        fz + zeroing[2],
        tx + zeroing[3],
        ty + zeroing[4],
        tz + zeroing[5],
    ]


def _zeroing(gripper_weight_G: np.ndarray, p_GScm_G: np.ndarray) -> np.ndarray:
    """(6,) what :func:`reaction_to_wrist_wrench` adds to the reordered reaction: [w, p_GScm x w] [N, N m]."""
    (px, py, pz), (wx, wy, wz) = p_GScm_G, gripper_weight_G
    p_cross_w = np.array([py * wz - pz * wy, pz * wx - px * wz, px * wy - py * wx])  # (np.cross is slow)
    return np.concatenate([gripper_weight_G, p_cross_w])


class WristForceTorqueSensor(Diagram):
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

    A Diagram of the report (a LeafSystem, ``wrist_sampler``: state the held sample (6), the sample counter
    (1); with ``internal_period``, the running sum of the internal samples and their count (7) and the number
    of internal ticks at the last report (1)) and, with ``internal_period``, a chain of
    ``ceil(period / internal_period) + 2`` abstract ``ZeroOrderHold`` systems at ``internal_period``
    (``internal_sample_<i>``: the reaction forces of i internal ticks ago), so that no Python runs per tick.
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
        step_sampled: bool = False,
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
            step_sampled: with ``internal_period``, whether ``reaction_forces`` changes in an unrestricted
                update at each internal tick: a discrete MultibodyPlant with sampled output ports
                (``plant.has_sampled_output_ports()``) stepping at ``internal_period``. Each internal sample
                is the input as a discrete update at the tick sees it: after such a step (the reactions of
                the step that starts at the tick), else before the tick's updates.

        Raises:
            ValueError: if the plant is not finalized, the weld's child frame is not its body frame, or an
                option is out of range.
        """
        super().__init__()
        sampler = _WristSampler(
            plant,
            weld,
            gripper,
            period=period,
            internal_period=internal_period,
            noise_std=noise_std,
            bias=bias,
            drift_rate=drift_rate,
            quantization=quantization,
            dropout_probability=dropout_probability,
            torque_scale=torque_scale,
            seed=seed,
            step_sampled=step_sampled,
        )
        self._sampler = sampler
        self.gripper_mass = sampler.gripper_mass
        """Mass [kg] of the empty gripper that the sensor zeroes."""
        builder = DiagramBuilder()
        builder.AddNamedSystem("wrist_sampler", sampler)
        builder.ExportInput(sampler.GetInputPort("reaction_forces"), "reaction_forces")
        if sampler.internal_period is not None:
            model = plant.get_reaction_forces_output_port().Allocate()
            holds = [
                builder.AddNamedSystem(f"internal_sample_{i}", ZeroOrderHold(sampler.internal_period, model))
                for i in range(1, sampler.n_held + 1)
            ]
            builder.ConnectInput("reaction_forces", holds[0].get_input_port())
            for i, hold in enumerate(holds, start=1):
                if i > 1:
                    builder.Connect(holds[i - 2].get_output_port(), hold.get_input_port())
                builder.Connect(hold.get_output_port(), sampler.GetInputPort(f"reaction_forces_{i}"))
        builder.ExportOutput(sampler.GetOutputPort("wrench"), "wrench")
        builder.BuildInto(self)

    @property
    def period(self) -> float:
        """Sample period [s]."""
        return self._sampler.period

    @property
    def internal_period(self) -> float | None:
        """Internal sampling period [s] of the box-car filter (None: none)."""
        return self._sampler.internal_period

    def true_wrench(self, context) -> np.ndarray:
        """(6,) the fault-free wrench [N, N m] in G that the current input gives (no state change).

        Args:
            context: this sensor's context.
        """
        return self._sampler.true_wrench(self.GetSubsystemContext(self._sampler, context))


def check_sensor_faults(
    *,
    noise_std: float,
    bias: float,
    drift_rate: float,
    quantization: float,
    dropout_probability: float,
    torque_scale: float,
    prefix: str = "",
) -> None:
    """Check the wrist sensor's fault options (as :class:`WristForceTorqueSensor` documents them).

    Raises:
        ValueError: naming the first option out of range as ``<prefix><name>`` (e.g.
            ``prefix="scenario.sensor."`` for a scenario's fields).
    """
    for name, value in (("noise_std", noise_std), ("quantization", quantization)):
        if not (np.isfinite(value) and value >= 0):
            raise ValueError(f"{prefix}{name}: expected a finite value >= 0, got {value}")
    for name, value in (("bias", bias), ("drift_rate", drift_rate)):
        if not np.isfinite(value):
            raise ValueError(f"{prefix}{name}: expected a finite value, got {value}")
    if not (0.0 <= dropout_probability < 1.0):
        raise ValueError(
            f"{prefix}dropout_probability: expected a value in [0, 1), got {dropout_probability}"
        )
    if not (np.isfinite(torque_scale) and torque_scale > 0):
        raise ValueError(f"{prefix}torque_scale: expected a finite value > 0, got {torque_scale}")


def _gripper_weight(plant: MultibodyPlant, weld: WeldJoint, gripper: ModelInstanceIndex):
    """(weight (3,) [N] in G, centre of mass (3,) [m] in G, mass [kg]) of the empty gripper, in the plant's
    default context, G being the weld's child frame."""
    context = plant.CreateDefaultContext()
    X_WG: RigidTransform = weld.frame_on_child().CalcPoseInWorld(context)
    mass = plant.CalcTotalMass(context, [gripper])
    p_WScm = plant.CalcCenterOfMassPositionInWorld(context, [gripper])
    g_W = plant.gravity_field().gravity_vector()
    R_GW = X_WG.rotation().inverse()
    return R_GW.multiply(mass * g_W), X_WG.inverse().multiply(p_WScm), mass


class _WristSampler(LeafSystem):
    """The report of :class:`WristForceTorqueSensor` (its docstring gives the sample model).

    Input ports:
        reaction_forces: abstract, the plant's reaction forces (now).
        reaction_forces_<i>, i = 1 .. n_held (with ``internal_period``): the reaction forces of the internal
            tick i ticks ago (the sensor's ``ZeroOrderHold`` chain).
    Output ports:
        wrench: (6,) the held sample (state).
    """

    def __init__(
        self,
        plant: MultibodyPlant,
        weld: WeldJoint,
        gripper: ModelInstanceIndex,
        *,
        period: float,
        internal_period: float | None,
        noise_std: float,
        bias: float,
        drift_rate: float,
        quantization: float,
        dropout_probability: float,
        torque_scale: float,
        seed: int,
        step_sampled: bool,
    ):  # the options of WristForceTorqueSensor, which passes every one of them
        """Args and Raises: as :class:`WristForceTorqueSensor`.

        The fault options are checked by :func:`check_sensor_faults` (which a scenario's validation calls
        with its field names), then the periods and the weld, then the declarations; the gripper's weight is
        ``_gripper_weight``.
        """
        super().__init__()
        if not plant.is_finalized():
            raise ValueError("plant: must be finalized before making a WristForceTorqueSensor")
        check_sensor_faults(
            noise_std=noise_std,
            bias=bias,
            drift_rate=drift_rate,
            quantization=quantization,
            dropout_probability=dropout_probability,
            torque_scale=torque_scale,
        )
        if not (np.isfinite(period) and period > 0):
            raise ValueError(f"period: expected a finite value > 0, got {period}")
        if internal_period is not None and not (
            np.isfinite(internal_period) and 0 < internal_period <= period
        ):
            raise ValueError(
                f"internal_period: expected None or a value in (0, period = {period}], got {internal_period}"
            )
        child = weld.frame_on_child()
        if not child.GetFixedPoseInBodyFrame().IsExactlyIdentity():
            raise ValueError("weld: its child frame must be the gripper's body frame G")

        self._weld_index = int(weld.index())
        self._period = float(period)
        scale = np.array([1.0, 1.0, 1.0, torque_scale, torque_scale, torque_scale])
        # each report's arithmetic runs on Python floats entry by entry: the same IEEE operations as numpy's
        self._noise = (noise_std * scale).tolist()
        self._bias = (bias * scale).tolist()
        self._drift = (drift_rate * scale).tolist()
        self._quantum = quantization * scale
        self._quantized = bool(np.any(self._quantum > 0))
        self._dropout = float(dropout_probability)
        self._seed = int(seed)
        self._random = bool(self._dropout > 0.0 or any(n > 0 for n in self._noise))
        self._block_index, self._block = -1, None  # cache of _draws (see there)

        self._weight_G, self._p_GScm, mass = _gripper_weight(plant, weld, gripper)
        self._zeroing = _zeroing(self._weight_G, self._p_GScm).tolist()  # (6,) see reaction_to_wrist_wrench
        self.gripper_mass = float(mass)

        self._reaction = self.DeclareAbstractInputPort(
            "reaction_forces",
            AbstractValue.Make(plant.get_reaction_forces_output_port().Allocate().get_value()),
        )
        self._sample = self.DeclareDiscreteState(6)
        self._count = self.DeclareDiscreteState(1)
        self._internal_period = None if internal_period is None else float(internal_period)
        self._step_sampled = int(bool(step_sampled))
        self.n_held = 0
        """Number of past internal samples the report reads (its ``reaction_forces_<i>`` inputs)."""
        if self._internal_period is not None:
            # At most ceil(period / internal_period) internal ticks fall in one report's half-open interval;
            # one more for a tick at the report's instant (see _measured_wrench), one for rounding.
            self.n_held = math.ceil(self._period / self._internal_period - 1e-9) + 2
            self._held = [
                self.DeclareAbstractInputPort(f"reaction_forces_{i}", self._reaction.Allocate())
                for i in range(1, self.n_held + 1)
            ]
            self._ports = [self._reaction, *self._held]  # the input of the tick i ticks ago, i = 0 .. n_held
            # [sum of the raw reactions (6), their count, the number of internal ticks before the last report]
            self._running = self.DeclareDiscreteState(8)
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

    def _ticks(self, t: float, *, inclusive: bool) -> int:
        """Number of internal ticks (at j * internal_period, j = 0, 1, ...) before time t [s], or at or before
        it (``inclusive``)."""
        dt = self._internal_period
        j = max(math.ceil(t / dt), 0)  # then the first j whose tick is after t (at or after, not inclusive)
        while j > 0 and ((j - 1) * dt > t if inclusive else (j - 1) * dt >= t):
            j -= 1
        while (j * dt <= t) if inclusive else (j * dt < t):
            j += 1
        return j

    def _measured_wrench(self, context, discrete_state) -> list[float]:
        """(6,) the fault-free wrench of this report: the box-car mean, or the wrench at this instant."""
        if self._internal_period is None:
            return self.true_wrench(context).tolist()
        running = context.get_discrete_state().value(self._running).tolist()
        t = context.get_time()
        # The report takes the ticks before t (a tick at t belongs to the next report). The holds latch in
        # unrestricted updates, which run before this discrete one, so at a tick they take the input as it
        # was before the tick: hold i then has the tick `latched - i` (latched: ticks at or before t), or,
        # with a plant step that samples the input in its own unrestricted update at each tick, the tick
        # `latched - 1 - i` (hold 0: the input itself).
        ticks = self._ticks(t, inclusive=False)
        latched = self._ticks(t, inclusive=True)
        new = max(ticks - int(running[7]), 0)  # internal samples in this report: ticks - new .. ticks - 1
        new = min(new, self.n_held + self._step_sampled - (latched - ticks))
        # The raw reaction coefficients are summed, oldest first, into the running sum: the map to the wrist
        # wrench is affine, so the mean of the mapped samples is the map of their mean (one map per report,
        # not per internal sample).
        s0, s1, s2, s3, s4, s5, count = running[:7]
        weld, ports = self._weld_index, self._ports
        for m in range(ticks - new, ticks):
            c0, c1, c2, c3, c4, c5 = (
                ports[latched - m - self._step_sampled].Eval(context)[weld].get_coeffs().tolist()
            )
            s0, s1, s2, s3, s4, s5, count = s0 + c0, s1 + c1, s2 + c2, s3 + c3, s4 + c4, s5 + c5, count + 1.0
        total = [s0, s1, s2, s3, s4, s5, count, float(ticks)]
        discrete_state.set_value(self._running, np.array(total))
        if new == 0:  # no internal sample yet (the first report, at t = 0)
            return self.true_wrench(context).tolist()
        n = count - running[6]
        return _wrist_wrench([(total[i] - running[i]) / n for i in range(6)], self._zeroing)

    def _update(self, context, discrete_state):
        k = int(context.get_discrete_state().value(self._count)[0])
        shift = k * self._period  # [s] the drift's time
        wrench = [
            w + b + d * shift
            for w, b, d in zip(
                self._measured_wrench(context, discrete_state), self._bias, self._drift, strict=True
            )
        ]
        if self._random:
            draws = self._draws(k).tolist()  # (7,): six standard normals and one uniform, fixed by (seed, k)
            wrench = [w + n * r for w, n, r in zip(wrench, self._noise, draws[:6], strict=True)]
            if draws[6] < self._dropout:
                wrench = [math.nan] * 6
        if self._quantized:
            wrench = np.array(wrench)
            quantum = np.where(self._quantum > 0, self._quantum, 1.0)
            wrench = np.where(self._quantum > 0, np.round(wrench / quantum) * quantum, wrench)
        discrete_state.set_value(self._sample, np.asarray(wrench, dtype=float))
        discrete_state.get_mutable_value(self._count)[0] = k + 1


__all__ = ["WristForceTorqueSensor", "check_sensor_faults", "reaction_to_wrist_wrench"]
