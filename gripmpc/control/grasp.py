"""Grasp contacts in the gripper frame G, inner friction pyramids and the minimum no-slip grip.

Frame G: the gripper frame. For the default parallel jaw the squeeze axis is y: the pad at y = +w/2 pushes
the object along -y, the pad at y = -w/2 along +y (inward normals ±y), and both normal forces equal the grip
force. A load is the force [N] that the giver's contacts must supply to the object, expressed in G.

Contact model (general layout). Contact c pushes on the object with ``f_c = (σ_c g + p_c) n_c + T_c t_c``:
``g`` is the actuator's grip force [N], ``σ_c`` (``grip_ratio``) the normal force it produces at that contact
per N of grip, ``p_c >= 0`` an extra normal push carried by the finger structure (for the parallel jaw: the
load along the squeeze axis, pressed into one jaw), and ``t_c`` (2,) the tangential (friction) force in the
contact's tangent basis ``T_c``. Friction is credited with the grip part of the normal force only,
``||t_c|| <= μ_c σ_c g / s``, so a structural push can never make a plan look safer than it is; the true
normal force ``σ_c g + p_c`` is at least that, so the true cone holds too.
"""

import dataclasses as dc
import math
from collections.abc import Sequence

import numpy as np

__all__ = [
    "Contact",
    "GraspContacts",
    "parallel_jaw",
    "pyramid_directions",
    "min_no_slip_grip",
    "no_slip_floor",
]


@dc.dataclass
class Contact:
    """One finger contact, as configured (builtins only, so it loads from YAML).

    Attributes:
        position: (3,) contact point [m] in G (informational; the force model has no torque balance).
        normal: (3,) inward normal in G: the direction in which the finger pushes the object (normalised).
        mu: friction coefficient [-] of this contact; None = the controller's ``GripMPCConfig.mu``.
        grip_ratio: normal force [N] at this contact per N of grip (1 for each jaw of a parallel jaw).
    """

    position: list[float] = dc.field(default_factory=lambda: [0.0, 0.0, 0.0])  # [m] in G
    normal: list[float] = dc.field(default_factory=lambda: [0.0, 1.0, 0.0])  # unit, inward, in G
    mu: float | None = None  # [-]; None = GripMPCConfig.mu
    grip_ratio: float = 1.0  # [N/N] normal force per N of grip


@dc.dataclass(frozen=True)
class GraspContacts:
    """A contact layout as arrays, all in the gripper frame G.

    Attributes:
        positions: (n, 3) contact points [m].
        normals: (n, 3) unit inward normals.
        mu: (n,) friction coefficients [-], > 0.
        grip_ratio: (n,) normal force per N of grip [N/N], > 0.
    """

    positions: np.ndarray
    normals: np.ndarray
    mu: np.ndarray
    grip_ratio: np.ndarray

    @staticmethod
    def from_contacts(
        contacts: Sequence[Contact], default_mu: float, *, name: str = "contacts"
    ) -> "GraspContacts":
        """Validate and convert configured contacts.

        Raises:
            ValueError: naming ``name[i].field`` for a bad contact, or ``name`` for an empty list.
        """
        if len(contacts) == 0:
            raise ValueError(f"{name}: needs at least one contact")
        positions, normals, mus, ratios = [], [], [], []
        for i, contact in enumerate(contacts):
            where = f"{name}[{i}]"
            position = _vector3(contact.position, f"{where}.position")
            normal = _vector3(contact.normal, f"{where}.normal")
            norm = float(np.linalg.norm(normal))
            if norm < 1e-9:
                raise ValueError(f"{where}.normal: must be a nonzero vector, got {list(normal)}")
            mu = default_mu if contact.mu is None else contact.mu
            if isinstance(mu, bool) or not isinstance(mu, int | float) or not (math.isfinite(mu) and mu > 0):
                raise ValueError(f"{where}.mu: must be finite and > 0, got {mu!r}")
            ratio = contact.grip_ratio
            if not (isinstance(ratio, int | float) and math.isfinite(ratio) and ratio > 0):
                raise ValueError(f"{where}.grip_ratio: must be finite and > 0, got {ratio!r}")
            positions.append(position)
            normals.append(normal / norm)
            mus.append(float(mu))
            ratios.append(float(ratio))
        return GraspContacts(
            positions=_frozen(np.array(positions)),
            normals=_frozen(np.array(normals)),
            mu=_frozen(np.array(mus)),
            grip_ratio=_frozen(np.array(ratios)),
        )

    def __post_init__(self):
        jaw = (
            self.normals.shape[0] == 2
            and bool(np.allclose(self.normals[0], -self.normals[1], atol=1e-12))
            and bool(np.all(self.grip_ratio == 1.0))
        )
        object.__setattr__(self, "_is_parallel_jaw", jaw)

    @property
    def count(self) -> int:
        """Number of contacts n."""
        return int(self.normals.shape[0])

    @property
    def is_parallel_jaw(self) -> bool:
        """Two opposed contacts (n_1 = -n_0), each with normal force equal to the grip."""
        return self._is_parallel_jaw

    def tangent_bases(self) -> np.ndarray:
        """(n, 2, 3) orthonormal tangent directions (t1, t2) of each contact, with t1 × t2 = n."""
        bases = np.empty((self.count, 2, 3))
        for c, n in enumerate(self.normals):
            helper = np.array([0.0, 0.0, 1.0]) if abs(n[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
            t1 = helper - (helper @ n) * n
            t1 /= np.linalg.norm(t1)
            bases[c] = (t1, np.cross(n, t1))
        return bases


def parallel_jaw(width: float = 0.04, mu: float = 0.5) -> GraspContacts:
    """The default grasp: two pads at y = ±width/2 in G, inward normals ∓y, both with friction ``mu``.

    Raises:
        ValueError: naming ``width`` or ``mu``.
    """
    if not (math.isfinite(width) and width > 0):
        raise ValueError(f"width: must be finite and > 0 [m], got {width!r}")
    if not (math.isfinite(mu) and mu > 0):
        raise ValueError(f"mu: must be finite and > 0, got {mu!r}")
    return GraspContacts.from_contacts(
        [
            Contact(position=[0.0, width / 2, 0.0], normal=[0.0, -1.0, 0.0], mu=mu),
            Contact(position=[0.0, -width / 2, 0.0], normal=[0.0, 1.0, 0.0], mu=mu),
        ],
        mu,
    )


def pyramid_directions(facets: int) -> tuple[np.ndarray, float]:
    """Facet normals of the inner friction pyramid, in a contact's tangent basis.

    The pyramid is the regular polygon with ``facets`` vertices on the circle ``||t|| = μ f_n / s``
    (one vertex on t1). Facet j keeps ``d_j · t <= cos(π / facets) μ f_n / s``, so every pyramid point
    lies in the cone.

    Returns:
        (facets, 2) unit facet normals d_j and the factor cos(π / facets).

    Raises:
        ValueError: naming ``facets`` when it is not an integer >= 3.
    """
    if isinstance(facets, bool) or not isinstance(facets, int | np.integer) or facets < 3:
        raise ValueError(f"facets: must be an integer >= 3, got {facets!r}")
    angles = (2 * np.arange(facets) + 1) * np.pi / facets
    return np.stack([np.cos(angles), np.sin(angles)], axis=1), math.cos(math.pi / facets)


def no_slip_floor(
    load: np.ndarray,
    grasp: GraspContacts,
    safety_factor: float = 1.0,
    *,
    cone_facets: int | None = None,
) -> np.ndarray:
    """Minimum grip [N] that holds each row of ``load`` without slip, for a contact layout.

    For a parallel jaw and ``cone_facets=None`` this is exact in the circular cones:
    ``s ||L_t|| / (μ_0 + μ_1)`` with ``L_t`` the load without its squeeze-axis component (the jaws' friction
    forces split in proportion to μ). Otherwise it is the smallest ``g`` of a linear program over the inner
    pyramids (``cone_facets`` facets) with the contact model of this module; ``inf`` where no grip holds it.

    Args:
        load: (3,) or (K, 3) force [N] the contacts must supply to the object, in G.
        grasp: the contact layout.
        safety_factor: s >= 1.
        cone_facets: None for the exact cone (parallel jaw only), or the pyramid's facet count (>= 3).

    Returns:
        () or (K,) array of grips [N].

    Raises:
        ValueError: naming ``load``, ``safety_factor`` or ``cone_facets``.
    """
    load = np.asarray(load, dtype=float)
    single = load.ndim == 1
    rows = load[None, :] if single else load
    if rows.ndim != 2 or rows.shape[1] != 3:
        raise ValueError(f"load: expected shape (3,) or (K, 3), got {load.shape}")
    if not np.isfinite(rows).all():
        raise ValueError("load: contains NaN or inf")
    if not (math.isfinite(safety_factor) and safety_factor >= 1.0):
        raise ValueError(f"safety_factor: must be finite and >= 1, got {safety_factor!r}")
    if cone_facets is None:
        if not grasp.is_parallel_jaw:
            raise ValueError("cone_facets: needed (an integer >= 3) for a layout other than a parallel jaw")
        n = grasp.normals[0]
        tangential = rows - (rows @ n)[:, None] * n[None, :]
        out = (safety_factor / float(grasp.mu.sum())) * np.sqrt(np.einsum("ij,ij->i", tangential, tangential))
    else:
        out = np.array([_pyramid_floor_lp(row, grasp, safety_factor, cone_facets) for row in rows])
    return out[0] if single else out


def min_no_slip_grip(
    load: np.ndarray,
    mu: float,
    safety_factor: float = 1.0,
    *,
    contacts: GraspContacts | None = None,
    cone_facets: int | None = None,
) -> float:
    """Smallest grip force [N] at which the grasp holds ``load`` without slip.

    For the default parallel jaw (``contacts=None``, squeeze axis y) this is ``s ||(L_x, L_z)|| / (2 μ)``:
    the load along y is carried by the jaws, the rest by friction at the two pads.

    Args:
        load: (3,) force [N] the contacts must supply to the object, in the gripper frame G.
        mu: pad friction coefficient, > 0 (used for contacts without their own μ).
        safety_factor: s >= 1; each contact keeps ||f_t|| <= μ f_n / s.
        contacts: another layout (its own μ per contact); None = parallel jaw.
        cone_facets: None = exact circular cones (parallel jaw); an integer >= 3 = inner pyramids.

    Returns:
        The minimum grip [N]; ``inf`` when no grip can hold the load with this layout.

    Raises:
        ValueError: if ``load`` is not a finite (3,) vector, or mu <= 0, or s < 1, naming the argument.
    """
    load = np.asarray(load, dtype=float)
    if load.shape != (3,):
        raise ValueError(f"load: expected shape (3,), got {load.shape}")
    if isinstance(mu, bool) or not isinstance(mu, int | float) or not (math.isfinite(mu) and mu > 0):
        raise ValueError(f"mu: must be finite and > 0, got {mu!r}")
    grasp = contacts if contacts is not None else parallel_jaw(mu=float(mu))
    return float(no_slip_floor(load, grasp, safety_factor, cone_facets=cone_facets))


def _pyramid_floor_lp(load: np.ndarray, grasp: GraspContacts, s: float, facets: int) -> float:
    """min g s.t. Σ (σ g + p) n + T t = L, d·t <= cos(π/m) μ σ g / s, p >= 0, g >= 0 (scipy HiGHS)."""
    from scipy.optimize import linprog

    directions, inner = pyramid_directions(facets)
    nc = grasp.count
    bases = grasp.tangent_bases()
    nvar = 1 + nc + 2 * nc  # g, p (nc), t (nc x 2)
    cost = np.zeros(nvar)
    cost[0] = 1.0
    a_eq = np.zeros((3, nvar))
    a_eq[:, 0] = (grasp.grip_ratio[:, None] * grasp.normals).sum(axis=0)
    a_eq[:, 1 : 1 + nc] = grasp.normals.T
    for c in range(nc):
        a_eq[:, 1 + nc + 2 * c : 3 + nc + 2 * c] = bases[c].T
    a_ub = np.zeros((nc * facets, nvar))
    for c in range(nc):
        rows = slice(c * facets, (c + 1) * facets)
        a_ub[rows, 0] = -inner * grasp.mu[c] * grasp.grip_ratio[c] / s
        a_ub[rows, 1 + nc + 2 * c : 3 + nc + 2 * c] = directions
    bounds = [(0, None)] * (1 + nc) + [(None, None)] * (2 * nc)
    res = linprog(
        cost, A_ub=a_ub, b_ub=np.zeros(nc * facets), A_eq=a_eq, b_eq=load, bounds=bounds, method="highs"
    )
    if res.status == 2:  # infeasible: no grip balances this load
        return math.inf
    if res.status != 0:
        raise ValueError(f"load: the no-slip linear program failed ({res.message})")
    return float(res.x[0])


def _vector3(value, name: str) -> np.ndarray:
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as e:
        raise ValueError(f"{name}: expected 3 numbers, got {value!r}") from e
    if array.shape != (3,) or not np.isfinite(array).all():
        raise ValueError(f"{name}: expected 3 finite numbers, got {value!r}")
    return array


def _frozen(array: np.ndarray) -> np.ndarray:
    array = np.ascontiguousarray(array, dtype=float)
    array.setflags(write=False)
    return array
