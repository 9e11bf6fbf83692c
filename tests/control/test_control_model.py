"""Actuator models, grasp geometry and the no-slip helper, the config and the built-once QP."""

import dataclasses as dc
import math
import re

import control as ct
import numpy as np
import pytest
from control_checks import LAYOUTS, TOL, examples, jaw_floor
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from gripmpc.control import (
    Contact,
    GraspContacts,
    GripMPC,
    GripMPCConfig,
    actuator_observer_gain,
    as_discrete_actuator,
    grip_actuator,
    min_no_slip_grip,
    no_slip_floor,
    parallel_jaw,
    pyramid_directions,
    state_from_grip,
)

# ------------------------------------------------------------------------------------------------ actuator


@pytest.mark.parametrize("dt", [1 / 120, 1e-3])
def test_grip_actuator_is_the_zoh_second_order_lag_with_unit_dc_gain(dt):
    model = grip_actuator(dt, bandwidth_hz=30.0, damping=0.7)
    assert model.dt == dt and model.ninputs == 1 and model.noutputs == 1 and model.nstates == 2
    assert ct.dcgain(model) == pytest.approx(1.0, rel=1e-12)
    wn = 2 * np.pi * 30.0
    continuous_poles = np.roots([1, 2 * 0.7 * wn, wn**2])
    np.testing.assert_allclose(np.sort_complex(model.poles()), np.sort_complex(np.exp(continuous_poles * dt)))
    # Same step response as python-control's own c2d of the transfer function.
    reference = ct.c2d(ct.tf([wn**2], [1, 2 * 0.7 * wn, wn**2]), dt, method="zoh")
    t = np.arange(50) * dt
    np.testing.assert_allclose(
        ct.step_response(model, t).outputs, ct.step_response(reference, t).outputs, atol=1e-12
    )


def test_user_models_continuous_discrete_and_their_errors():
    dt = 1 / 120
    lag = ct.tf([1.0], [0.02, 1.0])
    discrete = grip_actuator(dt, model=lag)
    assert discrete.dt == dt and ct.dcgain(discrete) == pytest.approx(1.0)
    same = as_discrete_actuator(ct.c2d(ct.ss(lag), dt), dt)
    np.testing.assert_allclose(same.A, ct.c2d(ct.ss(lag), dt).A)  # discrete with matching dt: used as is
    with pytest.raises(ValueError, match="actuator: discrete with period"):
        GripMPC(GripMPCConfig(dt=dt), actuator=ct.c2d(lag, 1e-3))
    with pytest.raises(ValueError, match="actuator: must be SISO"):
        GripMPC(GripMPCConfig(), actuator=ct.rss(2, 2, 1))
    with pytest.raises(ValueError, match="actuator"):
        GripMPC(GripMPCConfig(), actuator=np.eye(2))
    with pytest.raises(ValueError, match="model"):
        grip_actuator(dt, model=ct.tf([1.0, 0.0, 0.0], [1.0, 1.0]))  # improper
    for kwargs, name in (
        ({"dt": 0.0}, "dt"),
        ({"bandwidth_hz": -1.0}, "bandwidth_hz"),
        ({"damping": 0.0}, "damping"),
    ):
        with pytest.raises(ValueError, match=name):
            grip_actuator(**({"dt": dt} | kwargs))


def test_observer_gain_makes_the_estimator_converge_and_state_from_grip_is_at_rest():
    model = grip_actuator(1 / 120)
    a, c = np.asarray(model.A), np.asarray(model.C)
    gain = actuator_observer_gain(model)
    assert np.max(np.abs(np.linalg.eigvals(a - np.outer(gain, c[0])))) < 1.0  # predictor error dynamics
    x = state_from_grip(model, 12.0)
    assert float(c[0] @ x) == pytest.approx(12.0)
    np.testing.assert_allclose(np.asarray(model.A) @ x + np.asarray(model.B)[:, 0] * 12.0, x, atol=1e-12)
    assert GripMPC().observer_gain().shape == (2,)


def test_observer_gain_is_the_kalman_predictor_gain_from_the_riccati_equation():
    """L = A P Cᵀ (C P Cᵀ + R)⁻¹, P from scipy's discrete Riccati solver (process noise on the command)."""
    from scipy.linalg import solve_discrete_are

    model = grip_actuator(1 / 120)
    a, b, c = (np.asarray(m, float) for m in (model.A, model.B, model.C))
    mpc = GripMPC()
    for args in ((), (2.0, 0.5)):
        q, r = args or (1.0, 0.01)  # the documented defaults
        p = solve_discrete_are(a.T, c.T, q * b @ b.T, np.array([[r]]))
        expected = (a @ p @ c.T @ np.linalg.inv(c @ p @ c.T + r))[:, 0]
        np.testing.assert_allclose(actuator_observer_gain(model, *args), expected, rtol=1e-9)
        np.testing.assert_allclose(mpc.observer_gain(*args), expected, rtol=1e-9)
    for args, message in (
        ((0.0, 0.01), "process_noise: must be finite and > 0, got 0.0"),
        ((math.inf, 0.01), "process_noise: must be finite and > 0, got inf"),
        ((1.0, 0.0), "measurement_noise: must be finite and > 0, got 0.0"),
        ((1.0, math.nan), "measurement_noise: must be finite and > 0, got nan"),
    ):
        with pytest.raises(ValueError, match="^" + re.escape(message) + "$"):
            actuator_observer_gain(model, *args)


def test_cached_actuator_models_and_gains_are_the_uncached_numbers_in_fresh_arrays():
    """The default lag and the observer gain are cached per process; each caller still gets its own arrays,
    bit for bit python-control's (c2d of the lag, dlqe), so editing one never reaches the next caller."""
    dt, wn, zeta = 1 / 120, 2 * math.pi * 30.0, 0.7
    lag = ct.c2d(ct.ss([[0.0, wn], [-wn, -2 * zeta * wn]], [[0.0], [wn]], [[1.0, 0.0]], [[0.0]]), dt, "zoh")
    first = grip_actuator(dt)
    first.A[0, 0] = 5.0  # a caller's edit
    second = grip_actuator(dt)
    assert second is not first and second.input_labels == ["command"]
    np.testing.assert_array_equal(second.A, lag.A)
    np.testing.assert_array_equal(second.B, lag.B)
    kalman, _, _ = ct.dlqe(lag.A, lag.B, lag.C, np.array([[1.0]]), np.array([[0.01]]))
    gain = actuator_observer_gain(second)
    gain[0] = 99.0  # a caller's edit
    np.testing.assert_array_equal(actuator_observer_gain(second), kalman[:, 0])


def test_state_from_grip_divides_by_the_dc_gain_and_refuses_a_zero_gain():
    """A lag with DC gain 2: 12 N of grip at rest needs 6 N of command (x = A x + B 6, C x = 12)."""
    dt = 1 / 120
    model = grip_actuator(dt, model=ct.tf([2.0], [0.02, 1.0]))
    a, b, c = np.asarray(model.A), np.asarray(model.B)[:, 0], np.asarray(model.C)[0]
    mpc = GripMPC(GripMPCConfig(dt=dt), actuator=ct.tf([2.0], [0.02, 1.0]))
    for x in (state_from_grip(model, 12.0), mpc.state_from_grip(12.0)):
        assert float(c @ x) == pytest.approx(12.0, rel=1e-12)
        np.testing.assert_allclose(a @ x + b * 6.0, x, rtol=1e-12)
    washout = grip_actuator(dt, model=ct.tf([1.0, 0.0], [1.0, 30.0]))  # s / (s + 30): DC gain 0
    with pytest.raises(ValueError, match=r"^actuator: DC gain is zero; a measured grip does not determine a"):
        state_from_grip(washout, 12.0)
    with pytest.raises(ValueError, match=r"^actuator: must be SISO, got 1 inputs and 2 outputs$"):
        as_discrete_actuator(ct.rss(2, 2, 1), dt)  # the default name in messages is 'actuator'


def _nan_in(label: str) -> ct.StateSpace:
    matrices = {"A": [[0.5]], "B": [[1.0]], "C": [[1.0]], "D": [[0.0]]} | {label: [[np.nan]]}
    return ct.ss(matrices["A"], matrices["B"], matrices["C"], matrices["D"], 1 / 120)


@pytest.mark.parametrize(
    ("model", "message"),
    [
        (ct.tf([[[1.0]], [[1.0]]], [[[1.0, 1.0]], [[1.0, 2.0]]]), "must be SISO, got 1 inputs and 2 outputs"),
        (np.eye(2), "expected a control.StateSpace or control.TransferFunction, got ndarray"),
        (ct.tf([2.0], [1.0]), "a static gain has no dynamics; give at least one state"),
        *((_nan_in(label), f"matrix {label} is not finite") for label in "ABCD"),
    ],
)
def test_unusable_actuator_models_are_refused_with_the_reason(model, message):
    with pytest.raises(ValueError, match="^" + re.escape(f"actuator: {message}") + "$"):
        as_discrete_actuator(model, 1 / 120)


def test_a_discrete_model_without_a_timebase_takes_the_controller_period_as_is():
    a, b, c, d = [[0.5, 0.1], [0.0, 0.7]], [[0.2], [0.3]], [[1.0, 0.5]], [[0.25]]
    model = as_discrete_actuator(ct.ss(a, b, c, d, True), 1 / 120)
    assert model.dt == 1 / 120
    for got, want in zip((model.A, model.B, model.C, model.D), (a, b, c, d), strict=True):
        np.testing.assert_array_equal(got, want)


# ------------------------------------------------------------------------------------------------- grasp


def test_min_no_slip_grip_by_hand():
    # 0.8 kg baton held vertically: 7.848 N along z, two pads with mu 0.5, s 1.3 -> 1.3 * 7.848 / (2 * 0.5).
    assert min_no_slip_grip(np.array([0, 0, 7.848]), 0.5, 1.3) == pytest.approx(10.2024, abs=1e-9)
    assert min_no_slip_grip(np.array([0.0, 6.0, 0.0]), 0.5) == 0.0  # squeeze-axis load: the jaws carry it
    assert min_no_slip_grip(np.array([3.0, -2.0, 4.0]), 0.5) == pytest.approx(5.0)
    for args, name in (
        ((np.zeros(2), 0.5), "load"),
        ((np.array([0, 0, np.nan]), 0.5), "load"),
        ((np.zeros(3), 0.0), "mu"),
        ((np.zeros(3), 0.5, 0.9), "safety_factor"),
    ):
        with pytest.raises(ValueError, match=name):
            min_no_slip_grip(*args)


@settings(max_examples=examples(30))
@given(facets=st.integers(3, 24), t=arrays(float, 2, elements=st.floats(-3.0, 3.0)), f_n=st.floats(0.1, 20.0))
def test_every_point_of_the_inner_pyramid_lies_in_the_true_cone(facets, t, f_n):
    directions, inner = pyramid_directions(facets)
    mu, s = 0.6, 1.3
    inside_pyramid = np.all(directions @ t <= inner * mu * f_n / s)
    if inside_pyramid:
        assert np.linalg.norm(t) <= mu * f_n / s + 1e-12
    # and its vertices touch the circle: the pyramid is the largest inscribed regular polygon
    angles = 2 * np.pi * np.arange(facets) / facets
    vertices = mu * f_n / s * np.stack([np.cos(angles), np.sin(angles)], axis=1)
    assert np.all(vertices @ directions.T <= inner * mu * f_n / s + 1e-9)


@settings(max_examples=examples(20))
@given(load=arrays(float, 3, elements=st.floats(-10.0, 10.0)), facets=st.sampled_from([4, 8, 16]))
def test_pyramid_floor_of_a_parallel_jaw_lies_between_the_cone_floor_and_its_inner_bound(load, facets):
    jaw = parallel_jaw(mu=0.5)
    exact = float(jaw_floor(load, 0.5, 1.3))
    pyramid = float(no_slip_floor(load, jaw, 1.3, cone_facets=facets))
    assert exact - 1e-9 <= pyramid <= exact / math.cos(math.pi / facets) + 1e-9
    assert float(no_slip_floor(2 * load, jaw, 1.3, cone_facets=facets)) == pytest.approx(
        2 * pyramid, abs=1e-7
    )


@pytest.mark.parametrize(
    "normal",
    [
        [0, 0, 1],
        [0, 0, -1],
        [0, 1, 0],
        [1, 0, 0],
        [0.3, 0.2, 0.93],
        [1, 1, 1],
        [0.5, -0.4, -0.2],
        [0, 0.44, 0.9],
    ],
)
def test_tangent_bases_are_orthonormal_and_right_handed_for_any_normal(normal):
    """Including normals along and near z (where a z helper vector would be degenerate)."""
    grasp = GripMPC(GripMPCConfig(contacts=[Contact(normal=normal)], formulation="general", horizon=2)).grasp
    n = np.asarray(normal, float) / np.linalg.norm(normal)
    t1, t2 = grasp.tangent_bases()[0]
    np.testing.assert_allclose([t1 @ t1, t2 @ t2, t1 @ t2, t1 @ n, t2 @ n], [1, 1, 0, 0, 0], atol=1e-12)
    np.testing.assert_allclose(np.cross(t1, t2), n, atol=1e-12)


@pytest.mark.parametrize("facets", [2, 0, True, 4.0, "8"])
def test_pyramid_facets_must_be_an_integer_of_at_least_three(facets):
    with pytest.raises(ValueError, match=r"^facets: must be an integer >= 3, got "):
        pyramid_directions(facets)


def test_min_no_slip_grip_uses_the_given_contacts_and_pyramids_by_hand():
    # The contacts' own mu (0.8), not the argument's: 1.3 * 7.848 / (2 * 0.8).
    jaw = parallel_jaw(mu=0.8)
    assert min_no_slip_grip(np.array([0, 0, 7.848]), 0.5, 1.3, contacts=jaw) == pytest.approx(
        6.3765, abs=1e-9
    )
    # Square pyramids (vertex on t1 = z for both pads): a load along z meets a vertex, the full cone: 3 N;
    # (3, 0, 3) N splits (1.5, 1.5) per pad along a facet normal: 1.5 √2 <= cos(π/4) 0.5 g -> g = 6 N.
    assert min_no_slip_grip(np.array([0.0, 0.0, 3.0]), 0.5, cone_facets=4) == pytest.approx(3.0, abs=1e-7)
    assert min_no_slip_grip(np.array([3.0, 0.0, 3.0]), 0.5, cone_facets=4) == pytest.approx(6.0, abs=1e-7)
    assert min_no_slip_grip([0, 0, 3], 1) == pytest.approx(1.5)  # integers are numbers too
    for mu in (-1.0, 0.0, math.inf, "0.5", True):
        with pytest.raises(ValueError, match=r"^mu: must be finite and > 0, got "):
            min_no_slip_grip(np.zeros(3), mu, contacts=jaw)  # checked even when the contacts bring their own


@settings(max_examples=examples(20), deadline=None)
@given(
    layout=st.sampled_from(["three_tilted_unequal", "four_fingers_tilted", "jaw_x_unequal_mu"]),
    load=arrays(float, 3, elements=st.floats(-5.0, 5.0)),
    facets=st.sampled_from([4, 6, 12]),
    s=st.floats(1.0, 2.0),
)
def test_pyramid_floor_lies_between_two_cone_floors_of_a_second_solver(layout, load, facets, s):
    """Circular-cone floors from Clarabel (via Drake), set up here from the contact geometry: min g with
    Σ (σ_c g + p_c) n_c + f_c = L, f_c ⟂ n_c, ||f_c|| <= k μ_c σ_c g / s, p_c >= 0. The inner pyramid (m
    facets) lies between the cones k = cos(π / m) and k = 1, so its floor lies between their floors."""
    solvers = pytest.importorskip("pydrake.solvers")
    if layout == "three_tilted_unequal":  # tilted ring, one finger with twice the normal force per N of grip
        contacts = [
            Contact(normal=[-np.cos(a), -np.sin(a), 0.3], mu=m, grip_ratio=r)
            for a, m, r in zip(np.arange(3) * 2 * np.pi / 3, (0.4, 0.6, 0.9), (1.0, 2.0, 0.5), strict=True)
        ]
    else:
        contacts = LAYOUTS[layout]
    grasp = GripMPC(GripMPCConfig(contacts=contacts, formulation="general", horizon=2)).grasp
    normals = np.array([c.normal for c in contacts], float)
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    mus = np.array([0.5 if c.mu is None else c.mu for c in contacts])
    ratios = np.array([c.grip_ratio for c in contacts])

    def cone_floor(shrink: float) -> float:
        """Clarabel's min g with circular cones of friction shrink * μ; inf if infeasible."""
        prog = solvers.MathematicalProgram()
        g = prog.NewContinuousVariables(1, "g")
        columns, variables = [ratios @ normals], [g]  # balance A z = L over z = (g, p_c, f_c ...)
        for c, n in enumerate(normals):
            basis = np.linalg.svd(n[None, :])[2][1:]  # (2, 3) orthonormal, ⟂ n
            p = prog.NewContinuousVariables(1, f"p{c}")
            f = prog.NewContinuousVariables(2, f"f{c}")
            prog.AddBoundingBoxConstraint(0.0, np.inf, p)
            credit = np.diag([shrink * mus[c] * ratios[c] / s, 1.0, 1.0])  # (μ σ g / s, f): a Lorentz cone
            prog.AddLorentzConeConstraint(credit, np.zeros(3), np.concatenate([g, f]))
            columns += [n, *basis]
            variables += [p, f]
        prog.AddLinearEqualityConstraint(np.stack(columns, axis=1), load, np.concatenate(variables))
        prog.AddLinearCost([1.0], g)
        result = solvers.ClarabelSolver().Solve(prog)
        return float(result.GetSolution(g)[0]) if result.is_success() else math.inf

    pyramid = float(no_slip_floor(load, grasp, s, cone_facets=facets))
    exact = cone_floor(1.0)
    if math.isinf(exact):  # no grip balances this load (a pull the fingers cannot resist)
        assert math.isinf(pyramid)
        return
    # The pyramid lies inside the cone and contains the cone shrunk by cos(π / m).
    assert exact - 1e-5 <= pyramid <= cone_floor(math.cos(math.pi / facets)) + 1e-5


def test_a_failing_floor_program_raises_naming_the_load(monkeypatch):
    import scipy.optimize

    monkeypatch.setattr(
        scipy.optimize, "linprog", lambda *a, **k: type("R", (), {"status": 4, "message": "numerical"})()
    )
    with pytest.raises(ValueError, match=r"^load: the no-slip linear program failed \(numerical\)$"):
        no_slip_floor(np.array([0.0, 0.0, 1.0]), parallel_jaw(), cone_facets=4)


def test_the_controllers_floor_of_load_rows_is_the_physics_formula_per_row():
    rows = np.array([[0.0, 0.0, 7.848], [3.0, -2.0, 4.0], [0.0, 6.0, 0.0], [-1.0, 0, 0]])
    for mu, s in ((0.5, 1.3), (0.8, 1.0)):
        mpc = GripMPC(GripMPCConfig(mu=mu, safety_factor=s))
        np.testing.assert_allclose(mpc.no_slip_floor(rows), jaw_floor(rows, mu, s), rtol=1e-12)
        assert float(mpc.no_slip_floor([3, -2, 4])) == pytest.approx(float(jaw_floor(rows[1], mu, s)))


def test_the_general_forms_floor_of_load_rows_is_the_floor_of_each_row():
    """Five forecast rows (more rows than a load has components), each the pyramid floor of that row alone."""
    contacts = LAYOUTS["three_fingers"]
    mpc = GripMPC(GripMPCConfig(horizon=5, contacts=contacts, formulation="general"))
    rows = np.array(
        [[0.0, 0.0, 7.848], [1.0, -2.0, 4.0], [0.0, 0.0, 7.848], [0.5, 0.5, 0.0], [0.0, 0.0, 1.0]]
    )
    expected = [float(no_slip_floor(row, mpc.grasp, 1.3, cone_facets=8)) for row in rows]
    np.testing.assert_allclose(mpc.no_slip_floor(rows), expected, rtol=1e-12)
    assert expected[0] == expected[2] and expected[0] == pytest.approx(7.848 * expected[4], rel=1e-6)


def test_no_slip_floor_defaults_to_no_safety_factor_and_refuses_bad_loads_by_name():
    jaw = parallel_jaw(mu=0.5)
    assert float(no_slip_floor(np.array([3.0, -2.0, 4.0]), jaw)) == pytest.approx(5.0)  # s = 1: 5 / (2 * 0.5)
    for load, message in (
        (np.zeros(2), "load: expected shape (3,) or (K, 3), got (2,)"),
        (np.zeros((2, 2, 3)), "load: expected shape (3,) or (K, 3), got (2, 2, 3)"),
        (np.array([0.0, np.inf, 0.0]), "load: contains NaN or inf"),
    ):
        with pytest.raises(ValueError, match="^" + re.escape(message) + "$"):
            no_slip_floor(load, jaw)
    three = GripMPC(GripMPCConfig(contacts=LAYOUTS["three_fingers"], formulation="general", horizon=2)).grasp
    message = "cone_facets: needed (an integer >= 3) for a layout other than a parallel jaw"
    with pytest.raises(ValueError, match="^" + re.escape(message) + "$"):
        no_slip_floor(np.zeros(3), three)


def test_the_parallel_jaw_is_two_opposed_pads_at_half_the_width_with_their_friction():
    jaw = parallel_jaw(width=0.06, mu=0.7)
    np.testing.assert_array_equal(jaw.positions, [[0.0, 0.03, 0.0], [0.0, -0.03, 0.0]])
    np.testing.assert_array_equal(jaw.normals, [[0.0, -1.0, 0.0], [0.0, 1.0, 0.0]])
    np.testing.assert_array_equal(jaw.mu, [0.7, 0.7])
    np.testing.assert_array_equal(jaw.grip_ratio, [1.0, 1.0])
    assert jaw.is_parallel_jaw and jaw.count == 2
    default = parallel_jaw()  # 40 mm, mu 0.5
    np.testing.assert_array_equal(default.positions[:, 1], [0.02, -0.02])
    np.testing.assert_array_equal(default.mu, [0.5, 0.5])
    for kwargs, message in (
        ({"width": 0.0}, "width: must be finite and > 0 [m], got 0.0"),
        ({"width": math.inf}, "width: must be finite and > 0 [m], got inf"),
        ({"width": -0.01}, "width: must be finite and > 0 [m], got -0.01"),
        ({"mu": 0.0}, "mu: must be finite and > 0, got 0.0"),
        ({"mu": math.nan}, "mu: must be finite and > 0, got nan"),
    ):
        with pytest.raises(ValueError, match="^" + re.escape(message) + "$"):
            parallel_jaw(**kwargs)


def test_contacts_are_validated_by_name():
    with pytest.raises(ValueError, match=r"contacts\[1\]\.normal"):
        GripMPC(GripMPCConfig(contacts=[Contact(), Contact(normal=[0, 0, 0])]))
    with pytest.raises(ValueError, match=r"contacts\[0\]\.mu"):
        GripMPC(GripMPCConfig(contacts=[Contact(mu=-1.0), Contact(normal=[0, -1, 0])]))
    with pytest.raises(ValueError, match=r"contacts\[0\]\.position"):
        GripMPC(GripMPCConfig(contacts=[Contact(position=[0, 0])]))


def test_a_single_contact_cannot_hold_a_pulling_load():
    """One finger pushing +y cannot pull the object along -y: infinite floor, so 'saturated'."""
    cfg = GripMPCConfig(horizon=10, contacts=[Contact(normal=[0, 1, 0])])
    mpc = GripMPC(cfg)
    assert math.isinf(float(mpc.no_slip_floor(np.array([0.0, -1.0, 0.0]))))
    plan = mpc.solve(np.zeros(10), [0.0, -1.0, 0.0])
    assert plan.status == "saturated" and "infinite" in plan.reason
    assert np.isfinite(plan.command).all() and np.isfinite(plan.contact_forces).all()


# ------------------------------------------------------------------------------------------ config, build


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("dt", 0.0),
        ("dt", float("nan")),
        ("horizon", 0),
        ("horizon", 7.5),
        ("mu", 0.0),
        ("safety_factor", 0.99),
        ("grip_max", -1.0),
        ("grip_rate_max", 0.0),
        ("cone_facets", 2),
        ("w_track", 0.0),
        ("w_rate", -1.0),
        ("actuator_bandwidth_hz", 0.0),
        ("actuator_damping", -0.1),
        ("jaw_width", 0.0),
        ("formulation", "dense"),
        ("eps", 0.0),
        ("max_iter", 0),
        ("margin", -1.0),
        ("polish", "yes"),
    ],
)
def test_config_validation_names_the_field(field, value):
    with pytest.raises(ValueError, match=f"GripMPCConfig.{field}"):
        GripMPC(dc.replace(GripMPCConfig(), **{field: value}))


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"dt": 0.0}, "dt: must be > 0.0, got 0.0"),
        ({"dt": True}, "dt: expected a number, got True"),
        ({"dt": "0.01"}, "dt: expected a number, got '0.01'"),
        ({"mu": math.nan}, "mu: must be finite, got nan"),
        ({"mu": -0.5}, "mu: must be > 0.0, got -0.5"),
        ({"grip_max": math.inf}, "grip_max: must be finite, got inf"),
        ({"grip_rate_max": -math.inf}, "grip_rate_max: must be > 0.0, got -inf"),
        ({"safety_factor": 0.99}, "safety_factor: must be >= 1.0, got 0.99"),
        ({"w_command": -1e-9}, "w_command: must be >= 0.0, got -1e-09"),
        ({"w_contact": -1.0}, "w_contact: must be >= 0.0, got -1.0"),
        ({"rho": 0.0}, "rho: must be > 0.0, got 0.0"),
        ({"horizon": True}, "horizon: must be an integer >= 1, got True"),
        ({"cone_facets": 2}, "cone_facets: must be an integer >= 3, got 2"),
        ({"max_iter": 0}, "max_iter: must be an integer >= 1, got 0"),
        ({"polish": 1}, "polish: expected a bool, got 1"),
        ({"formulation": "dense"}, "formulation: must be 'auto' or 'general', got 'dense'"),
        ({"contacts": [Contact(), "finger"]}, "contacts: expected a list of Contact"),
        ({"contacts": (Contact(),)}, "contacts: expected a list of Contact"),
        ({"margin": 2.5}, "margin: must be smaller than grip_rate_max * dt"),  # = 300 N/s * (1/120) s
        (
            {"margin": 0.5, "grip_rate_max": 30.0, "dt": 0.01},
            "margin: must be smaller than grip_rate_max * dt",
        ),
    ],
)
def test_config_errors_say_which_field_and_what_is_wrong(changes, message):
    with pytest.raises(ValueError, match="^" + re.escape(f"GripMPCConfig.{message}") + "$"):
        GripMPC(dc.replace(GripMPCConfig(), **changes))
    with pytest.raises(ValueError, match=r"^config: expected a GripMPCConfig, got dict$"):
        GripMPC({"mu": 0.5})


def test_every_documented_boundary_value_is_accepted_and_plans():
    """s = 1, zero weights and margin, no rate limit, the smallest horizon and pyramid (>= / inf allowed)."""
    cfg = GripMPCConfig(
        safety_factor=1.0,
        w_rate=0.0,
        w_command=0.0,
        w_contact=0.0,
        margin=0.0,
        grip_rate_max=math.inf,
        horizon=1,
        cone_facets=3,
        max_iter=1,
    )
    assert GripMPC(cfg).horizon == 1
    cfg = dc.replace(cfg, max_iter=4000, horizon=5)
    plan = GripMPC(cfg).solve(np.full(5, 3.0), [0.0, 0.0, 7.848], last_command=5.0)
    assert plan.status == "optimal", plan.reason
    assert plan.grip.min() >= float(jaw_floor([0.0, 0.0, 7.848], 0.5, 1.0)) - TOL  # 7.848 N: s = 1
    general = dc.replace(cfg, formulation="general", contacts=LAYOUTS["three_fingers"])
    plan = GripMPC(general).solve(np.full(5, 3.0), [0.0, 0.0, 1.0], last_command=5.0)
    assert plan.status == "optimal", plan.reason


def test_config_serialises_and_loads_from_yaml_typed():
    cfg = GripMPCConfig(mu=0.4, contacts=[Contact(normal=[0, -1, 0], mu=0.3), Contact(normal=[0, 1, 0])])
    data = dc.asdict(cfg)
    assert GripMPCConfig(**(data | {"contacts": [Contact(**c) for c in data["contacts"]]})) == cfg
    yaml = pytest.importorskip("pydrake.common.yaml")
    text = "mu: 0.4\nhorizon: 20\ncontacts:\n  - {normal: [0, -1, 0], mu: 0.3}\n  - {normal: [0, 1, 0]}\n"
    loaded = yaml.yaml_load_typed(schema=GripMPCConfig, data=text)
    assert loaded.horizon == 20 and loaded.contacts[0].mu == 0.3 and loaded.contacts[1].mu is None
    GripMPC(loaded)  # and it builds


def test_the_qp_is_built_once_and_each_tick_only_updates_vectors():
    mpc = GripMPC(GripMPCConfig())
    solver, p_data, a_data = mpc._solver, mpc._qp.P.data.copy(), mpc._qp.A.data.copy()
    for t in range(5):
        mpc.solve(np.full(70, 12.0 + t), [0.0, 0.0, 7.0 + 0.1 * t], mpc.steady_state(12.0), last_command=12.0)
    assert mpc._solver is solver
    np.testing.assert_array_equal(mpc._qp.P.data, p_data)
    np.testing.assert_array_equal(mpc._qp.A.data, a_data)


def test_the_cold_start_pseudo_inverse_is_numpys_shared_and_read_only():
    """Two QPs of the same settings share one pseudo-inverse (one SVD a process), numpy's bit for bit, which
    nobody can edit."""
    from gripmpc.control.qp import _cached_pinv

    first, second = GripMPC(GripMPCConfig())._qp, GripMPC(GripMPCConfig())._qp
    n_steps, w = first.horizon, GripMPCConfig().w_track
    stack = np.vstack(
        [
            np.sqrt(w) * first.gamma,
            np.sqrt(GripMPCConfig().w_rate) * (np.eye(n_steps) - np.eye(n_steps, k=-1)),
            np.sqrt(GripMPCConfig().w_command) * np.eye(n_steps),
        ]
    )
    np.testing.assert_array_equal(first._free_from_reference, np.sqrt(w) * np.linalg.pinv(stack)[:, :n_steps])
    np.testing.assert_array_equal(second._free_from_reference, first._free_from_reference)
    shared = _cached_pinv(stack.tobytes(), stack.shape)
    assert _cached_pinv(stack.tobytes(), stack.shape) is shared
    with pytest.raises(ValueError, match="read-only"):
        shared[0, 0] = 1.0


def test_warm_start_from_the_shifted_plan_saves_iterations():
    """The same moving-reference closed loop, warm (shifted) vs cold each tick.

    A cold solve starts from the unconstrained optimum, which at the default 30 Hz actuator already converges
    by OSQP's first check (25 iterations, as warm); a 5 Hz actuator with the floor binding tells them apart.
    """

    def loop(cold: bool) -> list[int]:
        mpc = GripMPC(GripMPCConfig(solver="osqp", actuator_bandwidth_hz=5.0))
        a, b = np.asarray(mpc.actuator.A), np.asarray(mpc.actuator.B)[:, 0]
        x, u, iterations = mpc.steady_state(12.0), 12.0, []
        for t in range(40):
            if cold:
                mpc._warm_x = mpc._warm_y = None
            reference = 13 + 4 * np.sin(0.05 * (t + np.arange(70)))
            plan = mpc.solve(reference, [0.2, 0.0, 7.848 + 0.5 * np.sin(0.03 * t)], x, last_command=u)
            assert plan.status == "optimal"
            iterations.append(plan.iterations)
            u = float(plan.command[0])
            x = a @ x + b * u
        return iterations[5:]

    assert np.mean(loop(cold=False)) < 0.8 * np.mean(loop(cold=True))


def test_a_held_load_equals_the_same_load_as_a_forecast():
    load = np.array([0.5, 1.0, 7.0])
    plans = []
    for given_load in (load, np.tile(load, (70, 1))):
        mpc = GripMPC(GripMPCConfig())
        plans.append(mpc.solve(np.full(70, 9.0), given_load, mpc.steady_state(11.0), last_command=11.0))
    np.testing.assert_allclose(plans[0].command, plans[1].command, atol=1e-9)
    np.testing.assert_allclose(plans[0].contact_forces, plans[1].contact_forces, atol=1e-9)


def test_defaults_hold_the_baton_from_rest_at_the_last_command():
    """state=None: steady state at last_command; the command never drops below 1.3 m g / (2 mu)."""
    mpc = GripMPC()
    plan = mpc.solve(np.zeros(70), [0.0, 0.0, 7.848], last_command=12.0)
    assert plan.status == "optimal"
    assert plan.grip.min() >= 1.3 * 7.848 / (2 * 0.5) - TOL


def test_an_integrating_actuator_has_no_steady_state_but_can_be_controlled():
    integrator = grip_actuator(1 / 120, model=ct.tf([50.0], [1.0, 0.0]))  # 50 N/s per N: pole at z = 1
    message = "actuator: has a pole at z = 1 (integrator); no steady state exists"
    with pytest.raises(ValueError, match="^" + re.escape(message) + "$"):
        state_from_grip(integrator, 5.0)
    mpc = GripMPC(GripMPCConfig(), actuator=ct.tf([50.0], [1.0, 0.0]))
    state = np.array([12.0 / float(np.asarray(mpc.actuator.C)[0, 0])])  # grip 12 N now
    plan = mpc.solve(np.full(70, 12.0), [0.0, 0.0, 7.848], state, last_command=0.0)
    assert plan.status == "optimal", plan.reason
    assert plan.grip.min() >= float(jaw_floor([0.0, 0.0, 7.848], 0.5, 1.3)) - TOL


def test_contact_layouts_are_converted_read_only_and_refused_by_field():
    grasp = GraspContacts.from_contacts(
        [
            Contact(position=[0.01, 0.02, 0.03], normal=[0, 2, 0], grip_ratio=2),
            Contact(normal=[0, -1, 0], mu=0.9),
        ],
        0.4,
    )
    np.testing.assert_array_equal(grasp.positions, [[0.01, 0.02, 0.03], [0.0, 0.0, 0.0]])
    np.testing.assert_array_equal(grasp.normals, [[0.0, 1.0, 0.0], [0.0, -1.0, 0.0]])  # normalised
    np.testing.assert_array_equal(grasp.mu, [0.4, 0.9])  # None: the default mu
    np.testing.assert_array_equal(grasp.grip_ratio, [2.0, 1.0])
    assert not grasp.is_parallel_jaw  # opposed, but one pad gets twice the grip
    with pytest.raises(ValueError, match="read-only"):
        grasp.normals[0, 0] = 1.0
    with pytest.raises(ValueError, match="read-only"):
        grasp.positions[0, 0] = 1.0
    skew = GraspContacts.from_contacts([Contact(normal=[0, 1, 0]), Contact(normal=[1e-10, -1, 0])], 0.5)
    assert not skew.is_parallel_jaw  # opposed to 1e-12 only
    assert GraspContacts.from_contacts(
        [Contact(normal=[0, 1, 0]), Contact(normal=[0, -1, 0])], 0.5
    ).is_parallel_jaw
    for contacts, message in (
        ([], "contacts: needs at least one contact"),
        (
            [Contact(), Contact(position=[0, 0])],
            "contacts[1].position: expected 3 finite numbers, got [0, 0]",
        ),
        ([Contact(position="abc")], "contacts[0].position: expected 3 numbers, got 'abc'"),
        ([Contact(normal=[0, np.nan, 1])], "contacts[0].normal: expected 3 finite numbers, got [0, nan, 1]"),
        ([Contact(mu=0.0)], "contacts[0].mu: must be finite and > 0, got 0.0"),
        ([Contact(mu=True)], "contacts[0].mu: must be finite and > 0, got True"),
        ([Contact(mu=math.inf)], "contacts[0].mu: must be finite and > 0, got inf"),
        ([Contact(grip_ratio=0.0)], "contacts[0].grip_ratio: must be finite and > 0, got 0.0"),
        ([Contact(grip_ratio=math.inf)], "contacts[0].grip_ratio: must be finite and > 0, got inf"),
        ([Contact(grip_ratio="1")], "contacts[0].grip_ratio: must be finite and > 0, got '1'"),
    ):
        with pytest.raises(ValueError, match="^" + re.escape(message) + "$"):
            GraspContacts.from_contacts(contacts, 0.5)
    with pytest.raises(ValueError, match=r"^contacts\[0\]\.normal: must be a nonzero vector, got \["):
        GraspContacts.from_contacts([Contact(normal=[0, 0, 0])], 0.5)


def test_the_default_actuator_lag_accepts_any_positive_bandwidth_and_names_bad_arguments():
    slow = grip_actuator(1 / 120, bandwidth_hz=0.5, damping=0.5)  # below 1 Hz and 1: still valid
    assert ct.dcgain(slow) == pytest.approx(1.0, rel=1e-9)
    for model in (slow, grip_actuator(1 / 120, model=ct.tf([1.0], [0.02, 1.0]))):  # documented signal names
        assert (model.input_labels, model.output_labels, model.name) == (
            ["command"],
            ["grip"],
            "grip_actuator",
        )
        assert model.dt == 1 / 120
    for kwargs, message in (
        ({"bandwidth_hz": 0.0}, "bandwidth_hz: must be finite and > 0, got 0.0"),
        ({"bandwidth_hz": math.inf}, "bandwidth_hz: must be finite and > 0, got inf"),
        ({"damping": 0.0}, "damping: must be finite and > 0, got 0.0"),
        (
            {"model": np.eye(2)},
            "model: expected a control.StateSpace or control.TransferFunction, got ndarray",
        ),
        ({"dt": True}, "dt: must be a finite period > 0 [s], got True"),
    ):
        with pytest.raises(ValueError, match="^" + re.escape(message) + "$"):
            grip_actuator(**({"dt": 1 / 120} | kwargs))
