"""baton_contact_sums and baton_contact_forces: which contacts count, with which sign (brute force)."""

import numpy as np

from gripmpc.sim.contact import baton_contact_forces, baton_contact_sums

BATON, LEFT, RIGHT, TAKER_FINGER, OTHER = 4, 2, 3, 8, 6
ROLES = {LEFT: 0, RIGHT: 1, TAKER_FINGER: 2}


class _Info:
    """A point-pair contact: the bodies' indices and the force on body B, in W."""

    def __init__(self, a, b, force):
        self._a, self._b, self._force = a, b, np.array(force, dtype=float)

    def bodyA_index(self):  # noqa: N802 (Drake's name)
        return self._a

    def bodyB_index(self):  # noqa: N802
        return self._b

    def contact_force(self):
        return self._force.copy()


class _Results:
    """The two ContactResults methods that baton_contact_sums reads."""

    def __init__(self, infos):
        self._infos = infos

    def num_point_pair_contacts(self):
        return len(self._infos)

    def point_pair_contact_info(self, i):
        return self._infos[i]


CONTACTS = [
    (BATON, TAKER_FINGER, [1.0, 2.0, 3.0]),  # on the finger (B): the baton gets minus it
    (LEFT, BATON, [0.5, -0.25, 4.0]),  # on the baton (B): counted as it is
    (BATON, LEFT, [0.125, 1.0, -2.0]),
    (RIGHT, BATON, [-0.5, 0.75, 1.0]),
    (LEFT, TAKER_FINGER, [9.0, 9.0, 9.0]),  # two fingers, no baton: skipped although both have roles
    (OTHER, TAKER_FINGER, [7.0, 7.0, 7.0]),  # no baton: skipped
    (BATON, OTHER, [5.0, 5.0, 5.0]),  # a body with no role: skipped
    (OTHER, BATON, [3.0, 3.0, 3.0]),
]


def _brute_force():
    forces, counts = np.zeros((3, 3)), np.zeros(3, dtype=int)
    for a, b, f in CONTACTS:
        if b == BATON and a in ROLES:
            forces[ROLES[a]] += f
            counts[ROLES[a]] += 1
        elif a == BATON and b in ROLES:
            forces[ROLES[b]] -= f
            counts[ROLES[b]] += 1
    return forces, counts


def test_only_the_batons_contacts_with_a_role_count_each_as_the_force_on_the_baton():
    results = _Results([_Info(*c) for c in CONTACTS])
    forces, counts = _brute_force()
    sums, n = baton_contact_sums(results, BATON, ROLES, 3)
    np.testing.assert_array_equal(np.array(sums), forces)
    assert n == [2, 1, 1]
    np.testing.assert_array_equal(forces, [[0.375, -1.25, 6.0], [-0.5, 0.75, 1.0], [-1.0, -2.0, -3.0]])
    as_arrays = baton_contact_forces(results, BATON, ROLES, 3)
    np.testing.assert_array_equal(as_arrays[0], forces)
    np.testing.assert_array_equal(as_arrays[1], counts)
    assert as_arrays[1].dtype == int


def test_no_contacts_sum_to_zero():
    sums, counts = baton_contact_sums(_Results([]), BATON, ROLES, 3)
    assert sums == [[0.0, 0.0, 0.0]] * 3 and counts == [0, 0, 0]
