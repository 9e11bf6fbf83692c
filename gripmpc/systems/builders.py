"""The giver's controller: its config, and the builders that add and wire the systems that run on the robot.

:class:`ControllerConfig` is everything the robot's controller runs (the ``controller`` part of a
:class:`gripmpc.sim.scenario.HandoverScenario`): the release trigger, the release policy, the grip controller
and its MPC, the let-go, the grip held before release and the finger logic. Both the simulated handover
(:func:`gripmpc.sim.diagram.build_handover_diagram`) and the controller behind LCM
(:func:`gripmpc.hardware.station.build_controller_diagram`) call the builders with it, so the robot runs
exactly the controller the simulation ran:

* :func:`add_release_policy`: the grip reference (``release_policy``: the learned ``lstm`` forecast, or
  ``threshold``, ``loadshare``, ``ramp``, ``hold``), fed by the wrench and the release flag;
* :func:`add_grip_control`: the grip controller (``grip_controller``: the ``mpc``, or ``direct``) and the grip
  actuator model whose finger forces drive the gripper (the plant, or the LCM command sender);
* :func:`make_grip_actuator`: that actuator model alone; :func:`controller_config`: the MPC config it uses.
"""

import dataclasses as dc
import functools
import math

from pydrake.systems.framework import DiagramBuilder, InputPort, LeafSystem

from gripmpc.control import GripMPCConfig
from gripmpc.control.let_go import validate_let_go
from gripmpc.control.mpc import validate_mpc_config
from gripmpc.data.handover import RATE_HZ
from gripmpc.systems.actuator import PAD_TORSION_RADIUS, GripActuator, check_finger_options
from gripmpc.systems.controller import GripController, LetGoConfig
from gripmpc.systems.policies import FORECASTING_POLICIES, POLICIES, ReleasePolicyConfig
from gripmpc.systems.predictor import PredictorConfig
from gripmpc.systems.release import ReleaseTriggerConfig

GRIP_CONTROLLERS = ("mpc", "direct")
"""``grip_controller`` values: the grip MPC tracks the reference (no-slip floor), or the reference goes
straight to the actuator (an ablation: what the MPC adds)."""


@dc.dataclass
class FingerConfig:
    """When the giver's fingers open after a release and close again (the grip actuator's open logic)."""

    open_delay: float = 0.05  # [s] of command below GRIP_THRESHOLD after which the giver opens
    regrip_threshold: float = 2.0  # command [N] at or above which the giver's fingers close again
    open_force: float = 2.0  # force [N] per finger that opens the giver's fingers


@dc.dataclass
class ControllerConfig:
    """Everything the giver's controller runs, on the robot as in the simulation.

    ``hold_grip`` is the giver's grip before release: it replaces ``predictor.hold_grip`` and
    ``policy.hold_grip`` and sets the actuator's and controller's initial grip. The grip reference comes from
    ``release_policy`` (``lstm``: the learned forecast, :class:`PredictorConfig` ``predictor``; ``threshold``,
    ``loadshare``, ``ramp``, ``hold``: :class:`ReleasePolicyConfig` ``policy``), tracked by
    ``grip_controller`` (``mpc`` or ``direct``). The MPC believes ``mpc.mu``; with ``knows_mu`` (the default)
    a simulation gives it the plant's true friction instead (``baton.mu`` of the scenario).
    """

    release_policy: str = "lstm"  # the grip reference: one of policies.POLICIES ("lstm", "lstm_frozen", ...)
    policy: ReleasePolicyConfig = dc.field(default_factory=ReleasePolicyConfig)  # the hand-written policies
    predictor: PredictorConfig = dc.field(default_factory=PredictorConfig)  # the LSTM reference
    trigger: ReleaseTriggerConfig = dc.field(default_factory=ReleaseTriggerConfig)  # release detection
    grip_controller: str = "mpc"  # "mpc" (tracks the reference above the no-slip floor) or "direct"
    # The grip MPC (dt 1/120 s, horizon 70). The parallel jaw's QP is solved exactly by DAQP (the control
    # layer's default, OSQP, is the one for general contact layouts): 3.5x faster at the median and 14x at the
    # p99 of the binding-rate loop, whose active set changes (benchmarks/bench_mpc.py): what the robot needs.
    mpc: GripMPCConfig = dc.field(default_factory=lambda: GripMPCConfig(solver="daqp"))
    knows_mu: bool = True  # the MPC uses the plant's true mu (a simulation's baton.mu), else mpc.mu
    hold_grip: float = 20.0  # the giver's grip [N] per finger before release
    let_go: LetGoConfig = dc.field(default_factory=LetGoConfig)  # when the MPC giver stops holding on
    # [s] the MPC giver's no-slip floor of a rising load anticipates its rise over this long: the loop's
    # latency from a load to the grip that holds it (the wrist sensor's mean over its 8.3 ms period, the
    # tick, the actuator's lag: about three ticks); 0 = the floor of the load as sensed. In [0, 0.1].
    load_lead: float = 0.025
    fingers: FingerConfig = dc.field(default_factory=FingerConfig)  # the giver's finger open logic


def _choice(where: str, value, choices) -> None:
    if value not in choices:
        raise ValueError(f"{where}: expected one of {tuple(choices)}, got {value!r}")


def validate_controller(config: ControllerConfig, *, prefix: str = "controller") -> None:
    """Check the controller's own fields, and that the grip controller ticks at the release policy's period
    and over its reference horizon (``mpc.dt``, ``mpc.horizon``; for the ``lstm`` policy this loads the
    forecaster checkpoint once). The systems check the rest when they are built.

    Args:
        config: the controller.
        prefix: how the messages name it (``scenario.controller`` in a scenario).

    Raises:
        ValueError: naming the field (``<prefix>.<field>``); for a timing mismatch, both fields.
    """
    c = config
    if not (math.isfinite(c.hold_grip) and c.hold_grip > 0):
        raise ValueError(f"{prefix}.hold_grip: expected a finite value > 0, got {c.hold_grip}")
    if not (isinstance(c.load_lead, int | float) and math.isfinite(c.load_lead) and 0 <= c.load_lead <= 0.1):
        raise ValueError(f"{prefix}.load_lead: expected a finite time in [0, 0.1] [s], got {c.load_lead!r}")
    _choice(f"{prefix}.release_policy", c.release_policy, POLICIES)
    _choice(f"{prefix}.grip_controller", c.grip_controller, GRIP_CONTROLLERS)
    try:
        validate_mpc_config(c.mpc)
    except ValueError as e:  # its messages name GripMPCConfig.<field>
        raise ValueError(f"{prefix}.mpc: {e}") from None
    check_finger_options(**dc.asdict(c.fingers), prefix=f"{prefix}.fingers.")
    try:
        validate_let_go(c.let_go)
    except ValueError as e:  # its messages name let_go.<field>
        raise ValueError(f"{prefix}.{e}") from None
    _check_reference_timing(c, prefix)


@functools.cache
def _forecast_horizon(checkpoint: str | None) -> int:
    """Forecast horizon [samples] of a forecaster checkpoint (None = the shipped one); loaded once."""
    from gripmpc.models.forecaster import load_forecaster

    return int(load_forecaster(checkpoint).horizon)


def _check_reference_timing(c: ControllerConfig, prefix: str) -> None:
    """The grip controller (``mpc``) must tick at the release policy's period and over its horizon: the
    reference it tracks is one sample per tick."""
    if not math.isclose(c.mpc.dt, 1.0 / RATE_HZ, rel_tol=1e-9):
        raise ValueError(
            f"{prefix}.mpc.dt = {c.mpc.dt!r} s does not match the release policy's period 1/{RATE_HZ:g} s "
            f"({prefix}.release_policy = {c.release_policy!r} updates its reference at {RATE_HZ:g} Hz): "
            f"set mpc.dt to {1.0 / RATE_HZ!r}"
        )
    if c.release_policy in FORECASTING_POLICIES:
        source = f"the forecast horizon of {prefix}.predictor.checkpoint"
        source += f" ({c.predictor.checkpoint})" if c.predictor.checkpoint else " (the shipped forecaster)"
        horizon = _forecast_horizon(c.predictor.checkpoint)
    else:
        source, horizon = f"{prefix}.policy.horizon", c.policy.horizon
    if c.mpc.horizon != horizon:
        raise ValueError(
            f"{prefix}.mpc.horizon = {c.mpc.horizon!r} does not match {source} = {horizon!r}: the controller "
            f"tracks the release policy's reference, one sample per tick"
        )


def controller_config(config: ControllerConfig, true_mu: float | None = None) -> GripMPCConfig:
    """The MPC config the giver's controller uses: ``config.mpc``, with ``true_mu`` (the plant's friction, a
    simulation's ``baton.mu``) as its mu if the controller knows it (``config.knows_mu``) and it is given."""
    if config.knows_mu and true_mu is not None:
        return dc.replace(config.mpc, mu=true_mu)
    return dc.replace(config.mpc)


def add_release_policy(
    builder: DiagramBuilder,
    config: ControllerConfig,
    sensor: LeafSystem,
    trigger: LeafSystem,
    *,
    forecaster=None,
) -> LeafSystem:
    """Add the release policy named ``release_policy`` (``config.release_policy``), fed by the wrench and
    the release flag; its ``grip_force_reference`` output is the grip the giver should follow.

    ``forecaster``: for ``lstm``, a loaded forecaster to use instead of ``config.predictor.checkpoint``."""
    from gripmpc.systems.policies import make_release_policy

    c = config
    policy = builder.AddNamedSystem(
        "release_policy",
        make_release_policy(
            c.release_policy,
            dc.replace(c.policy, hold_grip=c.hold_grip),
            predictor_config=dc.replace(c.predictor, hold_grip=c.hold_grip),
            forecaster=forecaster,
        ),
    )
    builder.Connect(sensor.GetOutputPort("wrench"), policy.GetInputPort("wrench"))
    builder.Connect(trigger.GetOutputPort("release"), policy.GetInputPort("release"))
    return policy


def make_grip_actuator(config: ControllerConfig) -> GripActuator:
    """The giver's grip actuator (the MPC's own actuator model, the controller's finger settings),
    unconnected: the one the simulated gripper uses, wherever its command comes from (the controller, or
    LCM)."""
    c = config
    mpc = controller_config(c)
    return GripActuator(
        dt=mpc.dt,
        bandwidth_hz=mpc.actuator_bandwidth_hz,
        damping=mpc.actuator_damping,
        initial_grip=c.hold_grip,
        open_delay=c.fingers.open_delay,
        regrip_threshold=c.fingers.regrip_threshold,
        open_force=c.fingers.open_force,
    )


def add_grip_control(
    builder: DiagramBuilder,
    actuation: InputPort,
    config: ControllerConfig,
    *,
    sensor: LeafSystem,
    trigger: LeafSystem,
    policy: LeafSystem,
    true_mu: float | None = None,
) -> tuple[LeafSystem, GripActuator]:
    """Add the grip controller (``grip_controller``: the MPC, or ``direct``) and the actuator
    (``grip_actuator``) whose finger forces drive ``actuation`` (the plant's giver actuation input, or what
    stands for the gripper: the LCM command sender).

    ``true_mu``: the plant's friction coefficient, which the MPC uses if ``config.knows_mu`` (see
    :func:`controller_config`); None: ``config.mpc.mu``."""
    c = config
    mpc = controller_config(c, true_mu)
    if c.grip_controller == "mpc":
        controller = builder.AddNamedSystem(
            "grip_controller",
            GripController(
                mpc,
                initial_grip=c.hold_grip,
                let_go=c.let_go,
                torsion_radius=PAD_TORSION_RADIUS,
                load_lead=c.load_lead,
            ),
        )
        builder.Connect(sensor.GetOutputPort("wrench"), controller.GetInputPort("wrench"))
        builder.Connect(trigger.GetOutputPort("release"), controller.GetInputPort("release"))
    else:
        from gripmpc.systems.direct_command import DirectGripCommand

        controller = builder.AddNamedSystem(
            "grip_controller", DirectGripCommand(mpc, initial_grip=c.hold_grip)
        )
    actuator = builder.AddNamedSystem("grip_actuator", make_grip_actuator(c))
    builder.Connect(
        policy.GetOutputPort("grip_force_reference"), controller.GetInputPort("grip_force_reference")
    )
    if controller.HasInputPort("grip_force_measured"):
        builder.Connect(actuator.GetOutputPort("grip_force"), controller.GetInputPort("grip_force_measured"))
    builder.Connect(
        controller.GetOutputPort("grip_force_command"), actuator.GetInputPort("grip_force_command")
    )
    builder.Connect(actuator.GetOutputPort("finger_forces"), actuation)
    return controller, actuator
