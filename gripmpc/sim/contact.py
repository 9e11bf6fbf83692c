"""Contact forces on the baton, by finger role, from the plant's ContactResults (point contact).

:func:`baton_contact_sums` is the one per-contact loop of the package (:func:`baton_contact_forces` gives its
result as arrays); :class:`TakerTouch` turns it into what the taker's fingers feel.
"""

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.plant import ContactResults, MultibodyPlant
from pydrake.systems.framework import BasicVector, LeafSystem

from gripmpc.sim.scene import HandoverScene
from gripmpc.systems.lifetime import weak_callback


def baton_contact_sums(
    results: ContactResults, baton_index: int, role_of: dict[int, int], n_roles: int
) -> tuple[list[list[float]], list[int]]:
    """:func:`baton_contact_forces` as Python lists (for callers that read a few entries: no numpy)."""
    # Summed in Python floats, contact by contact in the results' order: the same IEEE operations as numpy's
    # row updates (so the same bits), without a numpy call per contact (about 4 µs each).
    sums = [[0.0, 0.0, 0.0] for _ in range(n_roles)]
    counts = [0] * n_roles
    info_of = results.point_pair_contact_info
    for i in range(results.num_point_pair_contacts()):
        info = info_of(i)
        b = int(info.bodyB_index())
        if b == baton_index:  # contact_force() is the force on body B, in W
            role, sign = role_of.get(int(info.bodyA_index())), 1.0
            if role is None:
                continue
        else:  # a contact of the baton (body A) with a role's body, or skipped whatever body A is
            role, sign = role_of.get(b), -1.0
            if role is None or int(info.bodyA_index()) != baton_index:
                continue
        fx, fy, fz = info.contact_force().tolist()
        total = sums[role]
        total[0] += sign * fx
        total[1] += sign * fy
        total[2] += sign * fz
        counts[role] += 1
    return sums, counts


def baton_contact_forces(
    results: ContactResults, baton_index: int, role_of: dict[int, int], n_roles: int
) -> tuple[np.ndarray, np.ndarray]:
    """Net point-contact force on the baton from each group ("role") of bodies, in W.

    Args:
        results: the plant's contact results (only point-pair contacts are read).
        baton_index: body index of the baton.
        role_of: body index -> role in [0, n_roles); contacts of the baton with bodies not in it are skipped.
        n_roles: number of roles.

    Returns:
        forces: (n_roles, 3) net contact force [N] that each role's bodies apply ON the baton, in W.
        counts: (n_roles,) number of contact points between the baton and each role's bodies.
    """
    sums, counts = baton_contact_sums(results, baton_index, role_of, n_roles)
    return np.array(sums), np.array(counts, dtype=int)


class TakerTouch(LeafSystem):
    """What the taker's fingers feel: the force the baton exerts on them, from the plant's contact results.

    Input ports:
        contact_results: abstract ContactResults of the plant (point contact).
    Output ports:
        touch: (4,) [f_x, f_y, f_z] the net force [N] the baton exerts ON the taker's two fingers, in W (a
            baton carried at rest reads (0, 0, -m g): its weight presses the fingers down), then the number of
            finger-baton contact points.
    """

    def __init__(self, plant: MultibodyPlant, scene: HandoverScene):
        """Make the adapter for the scene's baton and the taker's two finger bodies.

        Args:
            plant: the scene's plant (finalized or not).
            scene: handles from :func:`gripmpc.sim.scene.add_handover_scene`.
        """
        super().__init__()
        self._baton = int(scene.baton_body.index())
        self._role = {
            int(plant.GetBodyByName(n, scene.taker).index()): 0 for n in ("left_finger", "right_finger")
        }
        self._contacts = self.DeclareAbstractInputPort(
            "contact_results", AbstractValue.Make(ContactResults())
        )
        self.DeclareVectorOutputPort("touch", 4, weak_callback(self._calc))  # see lifetime.py

    def _calc(self, context, output: BasicVector):
        sums, counts = baton_contact_sums(self._contacts.Eval(context), self._baton, self._role, 1)
        (fx, fy, fz), n = sums[0], counts[0]
        output.SetFromVector([-fx, -fy, -fz, float(n)])  # reaction: the force on the fingers
