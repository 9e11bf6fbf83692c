"""Letting a finished handover diagram go: pydrake 1.51 keeps every Diagram with a Python LeafSystem alive.

Two things keep a built diagram in memory after its last handle is dropped (about 3.3 MB a run; a campaign
worker that is never recycled grows by gigabytes):

- pydrake ties a ``DiagramBuilder``, its ``Diagram`` and each Python-subclassed system together in reference
  cycles (``ref_cycle`` peer sets). The C++ side of a Python system also holds its Python half, where the
  garbage collector cannot see it, so the cycle is never found unreachable: :func:`release_diagram` breaks the
  Python side of those cycles once the diagram is no longer needed.
- An output port's calc callback is stored in C++; a bound method there holds its system, again out of the
  collector's sight. :func:`weak_callback` wraps the method so that the port holds only a weak reference
  (the system lives as long as its diagram does, so the callback always finds it).

Neither changes what a diagram computes.
"""

import types
import weakref
from collections.abc import Callable

from pydrake.systems.framework import Diagram

_PEERS = "_pydrake_internal_ref_cycle_peers"  # pydrake's attribute holding an object's ref-cycle peers


def weak_callback(method) -> Callable:
    """``method`` (a bound method) as a callable that holds its object weakly, for C++-stored callbacks.

    Args:
        method: a bound method, e.g. ``self._calc`` of a LeafSystem.

    Raises:
        ValueError: if ``method`` is not a bound method.
    """
    if not isinstance(method, types.MethodType):
        raise ValueError(f"method: expected a bound method, got {method!r}")
    ref = weakref.WeakMethod(method)

    def call(*args):
        return ref()(*args)

    return call


def release_diagram(diagram: Diagram) -> int:
    """Break pydrake's Python-side reference cycles of ``diagram``, its builder and all its subsystems.

    Call it only when no handle into the diagram (a subsystem, a port, a context, a simulator) will be used
    again: once the last reference to the diagram goes, the C++ diagram and every system in it are freed.

    Args:
        diagram: a built Diagram.

    Returns:
        How many objects' cycle peers were dropped.

    Raises:
        ValueError: if ``diagram`` is not a Diagram.
    """
    if not isinstance(diagram, Diagram):
        raise ValueError(f"diagram: expected a pydrake Diagram, got {type(diagram).__name__}")
    stack, seen, released = [diagram], set(), 0
    while stack:
        obj = stack.pop()
        if id(obj) in seen:
            continue
        seen.add(id(obj))
        peers = getattr(obj, "__dict__", {}).pop(_PEERS, None)
        if peers:
            released += 1
            stack.extend(peers)
        if isinstance(obj, Diagram):
            stack.extend(obj.GetSystems())
    return released


__all__ = ["release_diagram", "weak_callback"]
