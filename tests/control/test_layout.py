"""consecutive_slices: parts laid end to end."""

import numpy as np

from gripmpc.control.layout import consecutive_slices


def test_parts_are_laid_end_to_end_in_order_and_empty_parts_take_no_room():
    assert consecutive_slices((3, 0, 2, 1)) == (slice(0, 3), slice(3, 3), slice(3, 5), slice(5, 6))
    assert consecutive_slices([]) == ()


def test_sizes_from_numpy_and_generators_give_python_int_bounds():
    (only,) = consecutive_slices(n for n in np.array([4]))
    assert only == slice(0, 4) and type(only.stop) is int
