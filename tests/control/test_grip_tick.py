"""The grip controller's pure step (gripmpc.control.grip_tick), without a diagram: the packed layout, the
no-slip floor by hand (with and without a twist), faults and the fallback, the let-go and the opening
gripper, each against numbers worked out by hand."""

import dataclasses as dc

import numpy as np
import pytest

from gripmpc.control import GripMPCConfig
from gripmpc.control.grip_tick import GripTickState, TickInputs, controller_status, grip_tick, tick_params
from gripmpc.control.let_go import HeldLoad, LetGoConfig, LetGoState

G = 9.81
CFG = GripMPCConfig()
HOLD = np.array([0.0, 0.0, 0.8 * G, 0.0, 0.0, 0.0])  # wrist wrench of a static 0.8 kg hold, in G
FLOOR_08 = CFG.safety_factor * 0.8 * G / (2 * CFG.mu)  # 2 mu f_n >= s m g, by hand


def run(params, mpc, wrenches, *, reference=20.0, measured=20.0, release=np.nan, state=None):
    """Ticks of ``grip_tick`` over ``wrenches``; returns the states after each."""
    state = GripTickState.initial(params) if state is None else state
    states = []
    for w in wrenches:
        inputs = TickInputs(np.full(params.horizon, reference), np.asarray(w, float), measured, release)
        state, _ = grip_tick(state, inputs, params, mpc)
        states.append(state)
    return states


@pytest.fixture(scope="module")
def tick():
    return tick_params(initial_grip=20.0)


def test_the_memory_packs_and_unpacks_in_its_layout(tick):
    """pack_memory then unpack gives every field back; the layout's pieces sit where the docstring says."""
    params, _ = tick
    nx, N = params.x0.size, params.horizon
    s = GripTickState.initial(params)
    s = dc.replace(
        s,
        load=np.array([1.0, 2.0, 3.0]),
        held=HeldLoad(load=np.array([4.0, 5.0, 6.0]), weight=6.0, noise=0.5),
        let_go=LetGoState(share=0.25, dwell=0.1, lifted=2, overpowered=3, lowest=0.2),
        filled=7,
        measured_load=np.array([7.0, 8.0, 9.0]),
    )
    v = s.pack_memory()
    np.testing.assert_array_equal(v[nx : nx + 3], [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(v[-3:], [7.0, 8.0, 9.0])
    assert v[-4] == 7.0
    back = GripTickState.unpack(s.command, s.status, v, params)
    np.testing.assert_array_equal(back.held.to_vector(), s.held.to_vector())
    assert back.let_go == s.let_go and back.filled == 7
    np.testing.assert_array_equal(back.plan_command, np.full(N, 20.0))
    np.testing.assert_array_equal(back.pack_memory(), v)
    with pytest.raises(ValueError, match="grip controller memory"):
        GripTickState.unpack(s.command, s.status, v[:-1], params)


def test_the_memory_layout_tiles_the_packed_vector_in_the_documented_order(tick):
    """The layout's slices follow each other from 0 with the documented sizes, by hand: the default actuator
    (2 states), 70 steps, a parallel jaw (2 contacts), 5 + 5 let-go values, the recent loads, 1, 3."""
    params, _ = tick
    N, n_recent = params.horizon, params.n_recent
    sizes = [2, 3, 2, N, N, N, N * 2 * 3, 5, 5, 3 * n_recent, 1, 3]
    layout = params.memory_layout
    assert [part.stop - part.start for part in layout] == sizes
    assert [part.start for part in layout] == [sum(sizes[:i]) for i in range(len(sizes))]
    assert layout[-1].stop == GripTickState.initial(params).pack_memory().size


def test_a_copy_and_an_unpacked_state_share_no_array(tick):
    """Editing the copy (or the vectors a state was unpacked from) leaves the original alone."""
    params, _ = tick
    s = GripTickState.initial(params)
    kept = s.pack_memory()
    c = s.copy()
    for name in ("status", "predicted", "load", "estimate", "plan_command", "plan_grip", "plan_floor"):
        getattr(c, name)[...] = -1.0
    c.contacts[...], c.recent[...], c.measured_load[...] = -1.0, -1.0, -1.0
    np.testing.assert_array_equal(s.pack_memory(), kept)
    np.testing.assert_array_equal(s.status, np.zeros(8))
    memory = kept.copy()
    back = GripTickState.unpack(s.command, s.status, memory, params)
    memory[...] = -1.0
    np.testing.assert_array_equal(back.pack_memory(), kept)


def test_a_tick_holds_at_least_the_no_slip_grip_and_leaves_the_state_alone(tick):
    params, mpc = tick
    before = GripTickState.initial(params)
    kept = before.pack_memory()
    inputs = TickInputs(np.zeros(params.horizon), HOLD, 20.0)
    after, plan = grip_tick(before, inputs, params, mpc)
    assert after.command >= FLOOR_08 - 1e-6
    assert after.status[1] == pytest.approx(FLOOR_08, rel=1e-6) and after.fault == 0
    assert after.status[4] == pytest.approx(0.8 * G)
    np.testing.assert_array_equal(before.pack_memory(), kept)  # the step returns a new state
    # the prediction is the actuator model's step from the estimate with the applied command
    np.testing.assert_allclose(after.predicted, params.A @ after.estimate + params.B * after.command)
    assert controller_status(after).plan.command[0] == after.command


def test_a_twist_about_the_squeeze_axis_raises_the_floor():
    """A torque tau about y_G with pads at r: floor s sqrt((m g)^2 + (tau / r)^2) / (2 mu), by hand."""
    r, tau = 0.0166, 0.3
    params, mpc = tick_params(initial_grip=0.0, torsion_radius=r)
    wrench = HOLD + np.array([0.0, 0.0, 0.0, 0.0, tau, 0.0])
    (after,) = run(params, mpc, [wrench], reference=0.0, measured=0.0)
    floor = CFG.safety_factor * np.hypot(0.8 * G, tau / r) / (2 * CFG.mu)
    assert after.status[1] == pytest.approx(floor, rel=1e-6)
    assert after.command >= floor - 1e-6


def test_a_dropped_wrench_keeps_the_last_command_and_the_floor_of_the_last_valid_load(tick):
    """A NaN wrench (fault 2) after a hold: the command is max(last command, floor of the last valid load),
    the last valid load stays, and no NaN reaches the state."""
    params, mpc = tick
    held = run(params, mpc, [HOLD] * 5, reference=0.0)
    (faulty,) = run(params, mpc, [np.full(6, np.nan)], reference=0.0, state=held[-1])
    assert faulty.fault == 2
    assert faulty.command >= max(held[-1].command, FLOOR_08) - 1e-9
    np.testing.assert_array_equal(faulty.load, held[-1].load)
    assert np.isfinite(faulty.pack_memory()).all() and np.isfinite(faulty.status).all()
    (back,) = run(params, mpc, [HOLD], reference=0.0, state=faulty)
    assert back.fault == 0


def test_a_measured_grip_corrects_the_estimate_and_a_non_finite_one_predicts_only(tick):
    """x̂ = x̂⁻ + M (y − C x̂⁻ − D u_prev) with y 3 N off the model's grip; NaN: x̂ = x̂⁻ (fault 3)."""
    params, mpc = tick
    (held,) = run(params, mpc, [HOLD])
    y = float(params.C @ held.predicted + params.D * held.command) + 3.0
    (corrected,) = run(params, mpc, [HOLD], measured=y, state=held)
    np.testing.assert_allclose(corrected.estimate, held.predicted + params.M * 3.0, rtol=1e-9, atol=1e-12)
    assert np.linalg.norm(params.M) > 0.0
    (faulty,) = run(params, mpc, [HOLD], measured=np.nan, state=held)
    assert faulty.fault == 3
    np.testing.assert_array_equal(faulty.estimate, held.predicted)  # no correction
    assert faulty.command >= held.command


def test_once_the_taker_carries_it_the_giver_lets_go_and_a_releasing_reference_opens():
    """Release after a 0.8 kg hold, then a wrench of no weight (the taker carries it all): after the dwell
    the giver has let go (status[7] = 1), there is no floor to keep, and a reference falling below the hold
    grip gives command 0 (the opening plan)."""
    config = LetGoConfig()
    params, mpc = tick_params(initial_grip=20.0, let_go=config)
    held = run(params, mpc, [HOLD] * 60)
    ticks = int(np.ceil(config.dwell / params.period)) + 40
    taken = run(params, mpc, [np.zeros(6)] * ticks, reference=20.0, release=1.0, state=held[-1])
    assert taken[-1].status[7] == 1.0 and taken[-1].status[1] == 0.0
    (opening,) = run(params, mpc, [np.zeros(6)], reference=5.0, release=1.0, state=taken[-1])
    assert opening.command == 0.0 and controller_status(opening).plan.status == "open"
    (unreleased,) = run(params, mpc, [np.zeros(6)], reference=5.0, state=taken[-1])
    assert unreleased.status[7] == 0.0  # no release input: the giver never lets go on its own


def test_recorded_held_load_keeps_the_newest_load_last_and_counts_each_once(tick):
    """Loads of 1, 2, 3, ... N up: after k of them the history's last k rows are they, oldest first, the
    count is k (at most n_recent), and the held load of the start is the mean of the older half of them."""
    from gripmpc.control.grip_tick import recorded_held_load

    params, _ = tick
    s = GripTickState.initial(params)
    for k in range(1, 8):
        held = recorded_held_load(s, np.array([0.0, 0.0, float(k)]), params)
        assert s.filled == k
        np.testing.assert_array_equal(s.recent[-k:, 2], np.arange(1.0, k + 1))
        np.testing.assert_array_equal(s.recent[:-k], 0.0)
        older = np.arange(1.0, max(1, k // 2) + 1)
        assert held.weight == pytest.approx(older.mean(), rel=1e-12), k
    for k in range(8, params.n_recent + 6):
        recorded_held_load(s, np.array([0.0, 0.0, float(k)]), params)
    assert s.filled == params.n_recent
    np.testing.assert_array_equal(s.recent[:, 2], np.arange(6.0, params.n_recent + 6))


def test_applied_command_by_hand_with_and_without_a_fault(tick):
    """``applied_command`` on a plan and an MPC stand-in whose floors differ: without a fault the plan's
    first floor holds; under one the floor of the last valid load (the stand-in's), and the command is the
    largest of the plan's, that floor and the last command; 0 once let go (floor) or opening (command); at
    most grip_max."""
    from types import SimpleNamespace

    from gripmpc.control.grip_tick import applied_command

    params, _ = tick
    last = np.array([0.0, 0.0, 3.0])
    seen = []

    def no_slip_floor(load):
        seen.append(np.array(load))
        return 7.0

    mpc = SimpleNamespace(no_slip_floor=no_slip_floor)

    def plan(command, floors=(10.0, 11.0)):
        return SimpleNamespace(command=np.array([command, 1.0]), no_slip_floor=np.array(floors))

    def applied(p, fault, u_prev, let_go=False, opening=False):
        return applied_command(p, fault, let_go, opening, u_prev, last, params, mpc)

    assert applied(plan(12.0), 0, 30.0) == (
        12.0,
        10.0,
    )  # no fault: the plan's floor [0], not the last command
    assert applied(plan(5.0), 0, 30.0) == (10.0, 10.0)  # raised to the floor
    assert seen == []
    assert applied(plan(5.0), 2, 9.0) == (9.0, 7.0)  # fault: the last command above both
    np.testing.assert_array_equal(seen[-1], last)  # the floor of the last valid load
    assert applied(plan(12.0), 2, 9.0) == (12.0, 7.0)  # the plan's command above both
    assert applied(plan(5.0), 3, 6.0) == (7.0, 7.0)  # the floor above both
    assert applied(plan(np.nan), 1, 6.0) == (7.0, 7.0)  # a NaN command: the floor
    assert applied(plan(np.nan, (np.nan, np.nan)), 0, 4.0) == (7.0, 7.0)  # a NaN floor: recomputed
    assert applied(plan(np.nan, (np.nan, np.nan)), 0, 4.0, let_go=True) == (0.0, 0.0)  # let go: none kept
    assert applied(plan(12.0), 0, 4.0, let_go=True, opening=True) == (0.0, 10.0)
    grip_max = float(params.config.grip_max)
    assert applied(plan(grip_max + 5.0), 0, 4.0) == (grip_max, 10.0)
    assert applied(plan(5.0), 2, grip_max + 5.0) == (grip_max, 7.0)


@pytest.mark.parametrize("bad", ["command", "grip", "no_slip_floor", "contact_forces"])
def test_a_plan_with_one_non_finite_part_is_stored_finite_and_the_rest_as_planned(tick, bad):
    """``_stored`` of a plan whose only NaN/inf entries are in one of its four arrays: that array's bad
    entries read as the command (grip, command), the floor or 0 (contacts); the finite entries stay."""
    from types import SimpleNamespace

    from gripmpc.control.grip_tick import _stored

    params, _ = tick
    N, shape = params.horizon, params.contact_shape
    parts = {
        "command": np.full(N, 21.0),
        "grip": np.full(N, 22.0),
        "no_slip_floor": np.full(N, 9.0),
        "contact_forces": np.full(shape, 2.0),
    }
    parts[bad] = parts[bad].astype(float)
    parts[bad].flat[1] = np.nan
    parts[bad].flat[-1] = np.inf
    plan = SimpleNamespace(**parts, status="solved", solve_time_s=1e-3, iterations=4)
    s = GripTickState.initial(params)
    x = params.x0.copy()
    s = _stored(s, plan, 20.0, 9.5, x, np.array([0.0, 0.0, 3.0]), 0, False, params)
    fill = {"command": 20.0, "grip": 20.0, "no_slip_floor": 9.5, "contact_forces": 0.0}[bad]
    stored = {
        "command": s.plan_command,
        "grip": s.plan_grip,
        "no_slip_floor": s.plan_floor,
        "contact_forces": s.contacts,
    }
    for name, values in stored.items():
        expected = np.array(parts[name], dtype=float)
        if name == "command":
            expected[0] = 20.0  # the applied command
        if name == bad:
            expected.flat[1] = expected.flat[-1] = fill
            if name == "command":
                expected[0] = 20.0
        np.testing.assert_array_equal(values, expected, err_msg=name)
    assert s.contacts.shape == shape


@pytest.mark.parametrize(("entry", "value"), [(3, np.nan), (4, np.inf), (5, -np.inf)])
def test_a_non_finite_torque_is_a_dropped_wrench_where_the_twist_counts(entry, value):
    """With ``torsion_radius`` the torque raises the floor, so a NaN or inf torque with a finite force is a
    dropped wrench (fault 2, as a NaN force): the command stays max(last command, floor of the last valid
    load), and no NaN reaches the state or the status. Without it the torque is not read at all."""
    params, mpc = tick_params(initial_grip=20.0, torsion_radius=0.0166)
    held = run(params, mpc, [HOLD] * 5, reference=0.0)
    bad = HOLD.copy()
    bad[entry] = value
    (faulty,) = run(params, mpc, [bad], reference=0.0, state=held[-1])
    assert faulty.fault == 2
    assert np.isfinite(faulty.command) and faulty.command >= max(held[-1].command, FLOOR_08) - 1e-9
    np.testing.assert_array_equal(faulty.load, held[-1].load)
    assert np.isfinite(faulty.pack_memory()).all() and np.isfinite(faulty.status).all()
    (back,) = run(params, mpc, [HOLD], reference=0.0, state=faulty)
    assert back.fault == 0
    params, mpc = tick_params(initial_grip=20.0)  # the torque ignored: the tick of a zero torque
    held = run(params, mpc, [HOLD] * 5, reference=0.0)
    (ignored,) = run(params, mpc, [bad], reference=0.0, state=held[-1])
    (zero,) = run(*tick_params(initial_grip=20.0), [HOLD], reference=0.0, state=held[-1])
    assert ignored.fault == 0 and ignored.command == zero.command


@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")
def test_inputs_whose_square_sum_overflows_are_faults_that_hold_the_floor_of_the_valid_load():
    """A reference, a wrench or a measured grip of 1e200 is finite, but GripMPC's test of its inputs (a square
    sum) overflows and it falls back. The tick names the fault (1, 2, 3) as for a NaN, and the command holds
    the floor of the valid load of this tick: a 3 kg load with a 1e200 N reference needs s 3 g / (2 mu) =
    38.26 N, by hand, not the 0.8 kg baton's 10.2 N of the tick before."""
    params, mpc = tick_params(initial_grip=20.0, torsion_radius=0.0166)
    held = run(params, mpc, [HOLD] * 30, reference=0.0)[-1]
    assert held.command == pytest.approx(FLOOR_08, abs=0.01)
    heavy = np.array([0.0, 0.0, 3.0 * G, 0.0, 0.0, 0.0])
    floor_3kg = CFG.safety_factor * 3.0 * G / (2 * CFG.mu)
    (huge_reference,) = run(params, mpc, [heavy], reference=1e200, state=held)
    assert huge_reference.fault == 1 and huge_reference.command >= floor_3kg - 1e-9
    for wrench in ([0.0, 0.0, 1e200, 0.0, 0.0, 0.0], [0.0, 0.0, 0.8 * G, 0.0, 1e153, 0.0]):
        (huge_wrench,) = run(
            params, mpc, [wrench], reference=0.0, state=held
        )  # the twist overflows the floor
        assert huge_wrench.fault == 2 and huge_wrench.command >= max(held.command, FLOOR_08) - 1e-9
        np.testing.assert_array_equal(huge_wrench.load, held.load)
        assert np.isfinite(huge_wrench.pack_memory()).all() and np.isfinite(huge_wrench.status).all()
    (huge_measured,) = run(params, mpc, [HOLD], reference=0.0, measured=1e200, state=held)
    assert huge_measured.fault == 3 and huge_measured.command >= max(held.command, FLOOR_08) - 1e-9
    np.testing.assert_array_equal(huge_measured.estimate, held.predicted)  # prediction only
