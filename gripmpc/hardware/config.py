"""HardwareConfig: the LCM boundary of the controller and of its simulated stand-in, loadable from YAML; and
the controller's own settings read from a scenario file's ``controller`` part
(:func:`load_controller_config`).

Examples:
    config = load_hardware_config()                                        # the defaults
    config = load_hardware_config("lab.yaml", overrides=["stale_after=0.03"])
    controller = load_controller_config("heavy.yaml", overrides=["controller.hold_grip=25"])
"""

import dataclasses as dc
import math
import os
from pathlib import Path

import yaml
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed

from gripmpc.config_yaml import moved_field, overrides_to_yaml, resolve_field_types
from gripmpc.hardware.lcm_interface import stamp_unit_seconds
from gripmpc.systems.builders import ControllerConfig

DEFAULT_LCM_URL = "udpm://239.255.76.67:7667?ttl=0"
"""LCM's default multicast group with ``ttl=0``: nothing leaves this machine."""


@dc.dataclass
class StandInConfig:
    """The simulated robot (``gripmpc simulate --as-hardware``): what it publishes and how its WSG behaves."""

    status_period: float = 0.05  # [s] between lcmt_schunk_wsg_status messages (a WSG 50 reports at ~20 Hz)
    force_scale: float = 1.0  # fraction of the commanded WSG force the simulated gripper achieves (a fault)
    start_timeout: float = 30.0  # [s] of wall time to wait for the first command before giving up


@dc.dataclass
class HardwareConfig:
    """Channels, URL, watchdog and WSG mapping shared by ``gripmpc hardware`` and the stand-in.

    The wrench convention (``sensor_*``, ``tare``) and the WSG mapping (``force_per_grip``, ``*_position_mm``)
    are explained in :mod:`gripmpc.hardware.lcm_interface`, and so is the check of ``wrench_stamp_unit``.
    """

    lcm_url: str = DEFAULT_LCM_URL  # LCM URL (udpm://... or memq:// for one process)
    wrench_channel: str = "WRIST_FORCE_TORQUE"  # lcmt_force_torque from the wrist sensor
    status_channel: str = "SCHUNK_WSG_STATUS"  # lcmt_schunk_wsg_status from the gripper
    command_channel: str = "SCHUNK_WSG_COMMAND"  # lcmt_schunk_wsg_command to the gripper
    # Unit of lcmt_force_torque.timestamp: "ms" (what Drake's message documents: "The timestamp in
    # milliseconds") or "us" (drivers that copy a microsecond utime into it). A stream stamped in the other
    # unit is reported within its first 5 samples (33 ms at 120 Hz) and the grip held. The WSG messages'
    # utime is always us.
    wrench_stamp_unit: str = "ms"

    stale_after: float = 0.05  # [s] a wrench older than this is not used (hold the grip, no release)
    max_force: float = 200.0  # [N] a sensor force beyond this is rejected as absurd
    max_torque: float = 20.0  # [N m] a sensor torque beyond this is rejected as absurd
    clock_drift: float = 1e-4  # [s/s] the sender-clock offset estimate relaxes by this (clock drift)
    sensor_rotation: list[float] = dc.field(
        default_factory=lambda: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
    )  # R_GS, row-major (v_G = R_GS v_S)
    sensor_position: list[float] = dc.field(default_factory=lambda: [0.0, 0.0, 0.0])  # p_GS [m]
    sensor_sign: float = (
        1.0  # +1: S reports the wrench the gripper applies to what it holds; -1: on the sensor
    )
    tare: list[float] = dc.field(default_factory=lambda: [0.0] * 6)  # [N, N m] empty-gripper reading in G

    force_per_grip: float = 2.0  # WSG force [N] per N of per-finger grip (the sum of both fingers)
    closed_position_mm: float = 0.0  # WSG target [mm] while holding (below the object's width)
    open_position_mm: float = 110.0  # WSG target [mm] when open (the WSG 50's full stroke)
    status_stale_after: float = 0.25  # [s] a WSG status older than this is not checked
    force_tolerance: float = 0.2  # status force below (1 - this) x expected counts as not reached
    force_settle_time: float = 0.15  # [s] the force must stay short this long to be reported
    slip_speed: float = 5.0  # [mm/s] finger speed while holding above which slipping is reported

    tick_slack: float = 0.25  # fraction of a period before its nominal time at which a fresh wrench ticks
    tick_grace: float = 0.25  # fraction of a period after its nominal time a tick waits for a wrench
    phase_gain: float = 0.1  # how fast the tick grid follows the wrench stream's phase (see loop.TickGrid)
    status_line_period: float = 0.5  # [s] between status lines on stderr (0 = none)
    # CPUs the process's real-time loop runs on (os.sched_setaffinity; [] = any): on a robot, a core of its
    # own, away from the sensor drivers and the stand-in's physics.
    cpus: list[int] = dc.field(default_factory=list)
    lock_memory: bool = True  # mlockall the process while its real-time loop runs (see loop.locked_memory)
    stand_in: StandInConfig = dc.field(default_factory=StandInConfig)


def validate_hardware_config(config: HardwareConfig) -> None:
    """Check the fields the systems do not check themselves.

    Raises:
        ValueError: naming the field (``hardware.<field>``).
    """
    for name in ("wrench_channel", "status_channel", "command_channel", "lcm_url"):
        if not isinstance(getattr(config, name), str) or not getattr(config, name):
            raise ValueError(f"hardware.{name}: expected a non-empty string, got {getattr(config, name)!r}")
    if len({config.wrench_channel, config.status_channel, config.command_channel}) != 3:
        raise ValueError("hardware.*_channel: the three channels must differ")
    stamp_unit_seconds(config.wrench_stamp_unit, "hardware.wrench_stamp_unit")
    for name in ("tick_slack", "tick_grace", "phase_gain"):
        value = getattr(config, name)
        if not (math.isfinite(value) and 0 <= value < 1):
            raise ValueError(f"hardware.{name}: expected a fraction in [0, 1), got {value!r}")
    s = config.stand_in
    for name in ("status_period", "force_scale", "start_timeout"):
        value = getattr(s, name)
        if not (math.isfinite(value) and value > 0):
            raise ValueError(f"hardware.stand_in.{name}: expected a finite value > 0, got {value!r}")
    if not (math.isfinite(config.status_line_period) and config.status_line_period >= 0):
        raise ValueError(f"hardware.status_line_period: expected >= 0, got {config.status_line_period!r}")
    available = os.sched_getaffinity(0) if hasattr(os, "sched_getaffinity") else set()
    for cpu in config.cpus:
        if isinstance(cpu, bool) or not isinstance(cpu, int) or cpu not in available:
            raise ValueError(
                f"hardware.cpus: {cpu!r} is not a CPU this process may run on ({sorted(available)})"
            )


def load_hardware_config(
    filename: str | Path | None = None, *, overrides: list[str] | None = None
) -> HardwareConfig:
    """The defaults, then ``filename`` (YAML; unknown keys fail), then ``--set`` items (``key=value``).

    Raises:
        ValueError: naming the file or item when it cannot be read or a key or value is wrong.
    """
    config = HardwareConfig()
    try:
        if filename is not None:
            config = yaml_load_typed(schema=HardwareConfig, filename=str(filename), defaults=config)
        if overrides:
            config = yaml_load_typed(
                schema=HardwareConfig, data=overrides_to_yaml(list(overrides)), defaults=config
            )
    except (OSError, KeyError, RuntimeError, TypeError, ValueError, yaml.YAMLError) as e:
        where = filename if filename is not None else f"--set {' '.join(overrides or [])}"
        raise ValueError(f"hardware config {where}: {e}") from e
    validate_hardware_config(config)
    return config


def dump_hardware_config(config: HardwareConfig, path: str | Path) -> Path:
    """Write the resolved config as YAML beside a run's outputs."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml_dump_typed(config))
    return path


CONTROLLER_SET_KEYS = ("controller.", "baton.mu")
"""The ``--set`` items ``gripmpc hardware`` takes besides ``hardware.<field>``: the controller's fields, and
the baton's friction (which a controller that ``knows_mu`` is given)."""


def load_controller_config(
    filename: str | Path | None = None, *, overrides: list[str] | None = None
) -> ControllerConfig:
    """The controller part of a scenario file, for the robot's process: the defaults, then the file's
    ``controller`` mapping (unknown keys fail), then ``--set controller.<field>=...`` items.

    The rest of the file is the simulation's and is not read, except ``baton.mu``: as in the simulation, a
    controller that ``knows_mu`` (the default) uses it as its MPC's mu. ``--set`` items of the simulation's
    fields are passed over the same way, so one scenario and one list of items serve both halves of a handover
    (``gripmpc simulate --as-hardware`` and ``gripmpc hardware``). A key of before the scenario came in parts
    fails with where it moved (``hold_grip moved to controller.hold_grip``).

    Args:
        filename: a scenario YAML file (None: the defaults).
        overrides: ``--set`` items (``controller.<field>=value``, ``baton.mu=value``; others are the
            simulation's, passed over).

    Raises:
        ValueError: naming the file or item when it cannot be read, a controller key or value is wrong, a key
            is an old flat one, or ``controller.mpc.mu`` differs from ``baton.mu`` while ``knows_mu``.
    """
    resolve_field_types(ControllerConfig)
    sources = []  # (where, parsed mapping)
    if filename is not None:
        try:
            data = yaml.safe_load(Path(filename).read_text())
        except (OSError, UnicodeDecodeError, yaml.YAMLError) as e:
            raise ValueError(f"scenario {filename}: {e}") from e
        if not isinstance(data, dict):
            raise ValueError(f"scenario {filename}: expected a mapping of scenario fields, got {data!r}")
        sources.append((f"scenario {filename}", data))
    for item in overrides or []:
        sources.append((f"--set {item!r}", yaml.safe_load(overrides_to_yaml([item]))))
    config, mu, mpc_mu = ControllerConfig(), None, {}
    for where, data in sources:
        moved = moved_field(data)
        if moved is not None:
            raise ValueError(f"{where}: {moved}")
        baton = data.get("baton") or {}
        if not isinstance(baton, dict):
            raise ValueError(f"{where}: baton: expected a group of fields, got {baton!r}")
        if "mu" in baton:
            mu = float(baton["mu"])
        part = data.get("controller")
        if part is None:
            continue
        if isinstance(part, dict) and "mu" in (part.get("mpc") or {}):
            mpc_mu[where] = part["mpc"]["mu"]
        try:
            config = yaml_load_typed(schema=ControllerConfig, data=yaml.safe_dump(part), defaults=config)
        except (KeyError, RuntimeError, TypeError, ValueError, yaml.YAMLError) as e:
            raise ValueError(f"{where}: controller: {e}") from e
    if config.knows_mu:  # a file without baton.mu: the scenario's default baton, as nominal as the MPC's
        used = ControllerConfig().mpc.mu if mu is None else mu
        for where, value in mpc_mu.items():
            if value != used:
                raise ValueError(
                    f"{where}: controller.mpc.mu = {value!r} is not used while controller.knows_mu is true: "
                    f"the controller uses baton.mu = {used!r}; set baton.mu instead"
                )
        config = dc.replace(config, mpc=dc.replace(config.mpc, mu=used))
    hold = config.hold_grip
    return dc.replace(
        config,
        policy=dc.replace(config.policy, hold_grip=hold),
        predictor=dc.replace(config.predictor, hold_grip=hold),
    )


def dump_controller_config(config: ControllerConfig, path: str | Path) -> Path:
    """Write a controller config as a scenario file holding its ``controller`` part alone, loadable again by
    :func:`load_controller_config` (and by :func:`gripmpc.sim.scenario.load_scenario`)."""
    resolve_field_types(ControllerConfig)
    text = yaml_dump_typed(config)
    body = "".join(f"  {line}\n" if line else "\n" for line in text.splitlines())
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("# The controller as run (a scenario's controller part).\ncontroller:\n" + body)
    return path
