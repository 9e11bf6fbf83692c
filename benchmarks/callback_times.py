"""Wall time of every Python system's callbacks, by system class, with no profiler in the way.

    with CallbackTimes() as times:
        handles = build_handover_diagram(scenario)  # the systems built here are the ones timed
    ... simulator.AdvanceTo(T) ...
    times.rows()  # [(class name, seconds, calls), ...], largest first

While the ``with`` block is open, ``LeafSystem``'s ``Declare*Event`` and ``Declare*OutputPort`` methods wrap
the callback they are given in a ``time.perf_counter`` timer, so the systems constructed inside the block are
timed for as long as they live (a wrapper costs well under a microsecond per call). The times are exclusive:
a callback that evaluates an input port computed by another Python system (the taker's update pulling the
touch's output) is charged only for its own part; the other's calculation is charged to the other. Whatever
AdvanceTo spends outside these callbacks is Drake's C++: the plant, the framework's event dispatch, the
primitives and the loggers.
"""

import collections
import time

from pydrake.systems.framework import LeafSystem

# Declare* method -> position of its callback argument (the keyword names pydrake gives it are below).
_CALLBACK_AT = {
    "DeclarePeriodicDiscreteUpdateEvent": 2,
    "DeclarePeriodicUnrestrictedUpdateEvent": 2,
    "DeclarePeriodicPublishEvent": 2,
    "DeclareForcedDiscreteUpdateEvent": 0,
    "DeclareForcedUnrestrictedUpdateEvent": 0,
    "DeclareForcedPublishEvent": 0,
    "DeclareInitializationDiscreteUpdateEvent": 0,
    "DeclareInitializationUnrestrictedUpdateEvent": 0,
    "DeclareInitializationPublishEvent": 0,
    "DeclarePerStepDiscreteUpdateEvent": 0,
    "DeclarePerStepUnrestrictedUpdateEvent": 0,
    "DeclarePerStepPublishEvent": 0,
    "DeclareVectorOutputPort": 2,
    "DeclareAbstractOutputPort": 2,
}
_CALLBACK_KEYWORDS = ("update", "publish", "calc")


class CallbackTimes:
    """Exclusive wall time [s] and call count of the Python callbacks of the systems built in its block."""

    def __init__(self, clock=time.perf_counter):
        """Args: clock: the clock [s] the callbacks are timed by."""
        self._clock = clock
        self.seconds: dict[str, float] = collections.defaultdict(float)
        self.calls: collections.Counter = collections.Counter()
        self._running: list[list] = []  # [label, start] of the callbacks now on the stack, innermost last
        self._originals: dict[str, object] = {}

    def __enter__(self) -> "CallbackTimes":
        for name, position in _CALLBACK_AT.items():
            original = getattr(LeafSystem, name)
            self._originals[name] = original
            setattr(LeafSystem, name, self._declaring(original, position))
        return self

    def __exit__(self, *exc) -> None:
        for name, original in self._originals.items():
            setattr(LeafSystem, name, original)
        self._originals.clear()

    def reset(self) -> None:
        """Forget the times so far (e.g. after a warm-up)."""
        self.seconds.clear()
        self.calls.clear()

    def rows(self) -> list[tuple[str, float, int]]:
        """(system class, seconds, calls) per class, largest time first."""
        return sorted(
            ((label, s, self.calls[label]) for label, s in self.seconds.items()), key=lambda row: -row[1]
        )

    def total(self) -> float:
        """Seconds in all the timed callbacks."""
        return sum(self.seconds.values())

    def _declaring(self, original, position: int):
        def declare(system, *args, **kwargs):
            label = type(system).__name__
            if len(args) > position and callable(args[position]):
                args = (*args[:position], self._timed(label, args[position]), *args[position + 1 :])
            else:
                for keyword in _CALLBACK_KEYWORDS:
                    if callable(kwargs.get(keyword)):
                        kwargs[keyword] = self._timed(label, kwargs[keyword])
            return original(system, *args, **kwargs)

        return declare

    def _timed(self, label: str, callback):
        running, seconds, calls, clock = self._running, self.seconds, self.calls, self._clock

        def timed(*args):
            now = clock()
            if running:  # pause the caller: the time from here on is this callback's
                outer = running[-1]
                seconds[outer[0]] += now - outer[1]
            frame = [label, now]
            running.append(frame)
            try:
                return callback(*args)
            finally:
                now = clock()
                seconds[label] += now - frame[1]
                calls[label] += 1
                running.pop()
                if running:
                    running[-1][1] = now

        return timed
