"""DirectGripCommand: the grip reference sent straight to the actuator (the ``controller.grip_controller:
direct`` ablation).

It replaces :class:`~gripmpc.systems.controller.GripController` with no model, no observer and no no-slip
floor: every tick it commands the reference element GripController's MPC would track at its first step.
A run with it shows what the MPC adds (the floor under the load, the actuator's lag seen in advance).

**Indexing.** GripController advances the reference by ``reference_lead`` steps before GripMPC sees it, and
GripMPC's step ``k`` targets the grip at ``(k + 1)·dt`` after the tick; its first step therefore tracks
``reference[reference_lead]``. This system commands exactly that element (the same ``reference_lead``,
default 2): with the usual wiring, where the reference arriving at tick ``t_k`` was computed at ``t_{k-1}``
(its element ``j`` refers to ``t_{k-1+j}``), that is the reference for ``t_{k+1}``, the end of the period the
command is held over. (``reference[reference_lead - 1]`` would be the reference for ``t_k`` itself, which a
command issued at ``t_k`` can no longer change.)
"""

import math

import numpy as np
from pydrake.systems.framework import LeafSystem


class DirectGripCommand(LeafSystem):
    """Commands ``reference[reference_lead]`` clipped to ``[0, grip_max]``, every ``config.dt`` s.

    Ports (connect by name):
        input ``grip_force_reference``: (horizon,) grip reference [N] at the tick it was computed and the
            following ones, ``config.dt`` apart (a release policy's output).
        output ``grip_force_command``: (1,) grip command [N] for the actuator. From state (no direct
            feedthrough).

    State (discrete, updated every ``config.dt`` s, offset 0): the command (1). A NaN/inf reference element
    ``reference[reference_lead]`` keeps the last command.

    Args:
        config: :class:`~gripmpc.control.GripMPCConfig` of the controller this replaces; ``dt``, ``horizon``
            and ``grip_max`` are read (None = defaults: 1/120 s, 70, 40 N).
        initial_grip: command [N] at t = 0, in ``[0, grip_max]``.
        reference_lead: the element commanded, as GripController's ``reference_lead``: an integer in
            ``[0, horizon)``.

    Raises:
        ValueError: on a bad config field or argument (named).
    """

    def __init__(self, config=None, *, initial_grip: float = 0.0, reference_lead: int = 2):
        super().__init__()
        from gripmpc.control import GripMPCConfig

        config = GripMPCConfig() if config is None else config
        if not isinstance(config, GripMPCConfig):
            raise ValueError(f"config: expected a GripMPCConfig, got {type(config).__name__}")
        for name in ("dt", "grip_max"):
            value = getattr(config, name)
            if (
                isinstance(value, bool)
                or not isinstance(value, int | float)
                or not (math.isfinite(value) and value > 0)
            ):
                raise ValueError(f"GripMPCConfig.{name}: expected a finite number > 0, got {value!r}")
        N = config.horizon
        if isinstance(N, bool) or not isinstance(N, int) or N < 1:
            raise ValueError(f"GripMPCConfig.horizon: expected an integer >= 1, got {N!r}")
        if (
            isinstance(reference_lead, bool)
            or not isinstance(reference_lead, int)
            or not 0 <= reference_lead < N
        ):
            raise ValueError(f"reference_lead: expected an integer in [0, {N}), got {reference_lead!r}")
        if (
            isinstance(initial_grip, bool)
            or not isinstance(initial_grip, int | float)
            or not (math.isfinite(initial_grip) and 0 <= initial_grip <= config.grip_max)
        ):
            raise ValueError(
                f"initial_grip: expected a grip in [0, {config.grip_max}] [N], got {initial_grip!r}"
            )
        self._lead = reference_lead
        self._grip_max = float(config.grip_max)
        self.period = float(config.dt)
        self._reference = self.DeclareVectorInputPort("grip_force_reference", N)
        self._command = self.DeclareDiscreteState(np.array([float(initial_grip)]))
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._update)
        self.DeclareStateOutputPort("grip_force_command", self._command)

    @property
    def reference_lead(self) -> int:
        """The reference element commanded (GripController's ``reference_lead``)."""
        return self._lead

    def _update(self, context, discrete_state) -> None:
        value = float(self._reference.Eval(context)[self._lead])
        if math.isfinite(value):
            discrete_state.get_mutable_vector(self._command).SetAtIndex(
                0, min(max(value, 0.0), self._grip_max)
            )


__all__ = ["DirectGripCommand"]
