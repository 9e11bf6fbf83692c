"""Where the parts of a packed vector sit: the controller's, the predictor's and the recorder's state and
output vectors are named parts laid end to end."""

import itertools
from collections.abc import Iterable


def consecutive_slices(sizes: Iterable[int]) -> tuple[slice, ...]:
    """The slice of each part of ``sizes`` (each >= 0) laid end to end from index 0, in order; the last
    slice's stop is the packed length."""
    sizes = [int(size) for size in sizes]
    stops = itertools.accumulate(sizes)
    return tuple(slice(stop - size, stop) for size, stop in zip(sizes, stops, strict=True))
