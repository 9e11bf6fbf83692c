"""The carry check: whether the human taker can carry the baton away once it is handed over as gently as a
giver can (its fingers open once the taker's grip is firm, a hand without friction holds the baton still and
carries what the taker does not, and lets go over 0.3 s once the taker carries half of it), judged from the
plant."""

import dataclasses as dc
from pathlib import Path

import numpy as np
import pytest

from gripmpc.sim.carry_check import check_taker_carry, gentle_hold_grip, taker_grip
from gripmpc.sim.run import simulate
from gripmpc.sim.scenario import load_scenario

CASES = Path(__file__).parents[1] / "fixtures" / "cases"


def _style(scenario, **fields):
    return dc.replace(
        scenario, taker=dc.replace(scenario.taker, human=dc.replace(scenario.taker.human, **fields))
    )


def test_the_default_taker_carries_the_baton_away():
    check = check_taker_carry(load_scenario())
    assert check.grip_n == pytest.approx(20.0 + 1.8 * 0.8 * 9.81)  # its grip-load coupling at 0.8 kg
    assert check.carried and check.reason is None
    assert check.slip_mm < 0.3 and check.drop_m < 1e-3  # measured 0.05 mm
    # It took the baton near where its reach aimed (contact_push / stiffness = 2 mm past the axis).
    assert 0.5 < check.offset_mm < 2.5


def test_a_weak_pinch_off_the_axis_lets_a_heavy_baton_tip_out_of_the_hand_as_it_withdraws():
    # Run 734 of the robustness campaign: 12.7 N per finger at mu 0.62 holds the 1.41 kg baton's weight with
    # 15 % to spare, but its pinch sits 2.9 mm off the axis, 80 mm below the centre.
    scenario = load_scenario(CASES / "tipped_out_of_a_weak_pinch.yaml")
    check = check_taker_carry(scenario)
    assert check.grip_n == pytest.approx(scenario.taker.human.grip_strength)  # at its strength
    assert not check.carried and check.dropped and check.drop_m > 0.5
    assert check.hold_slip_mm < 1.0  # it held the baton until it withdrew
    assert "dropped it" in check.reason and "as it withdrew" in check.reason
    # What tips it: the same pinch on the baton's axis keeps it, and so does twice the grip off the axis.
    assert check_taker_carry(_style(scenario, contact_push=0.0)).carried
    assert check_taker_carry(_style(scenario, grip_strength=25.0)).carried


def test_the_check_watches_the_carry_past_the_runs_end_until_the_taker_has_held_still():
    """Run 466 of the robustness campaign: the baton tips out of a weak pinch at the end of a fast withdrawal,
    a few tenths of a second before the run ends. The campaign's giver let go 60 ms before the gentle one:
    its run ends with 15 mm of slip (sunk); the check, stopped at the run's end, saw 8 mm and called it
    feasible. Watched until the taker has held still, the baton falls out of the hand: not feasible."""
    scenario = load_scenario(CASES / "tipped_out_as_the_run_ended.yaml")
    check = check_taker_carry(scenario)
    assert not check.carried and check.dropped and check.slip_mm > 50.0, check
    assert check.end_s == scenario.simulation_duration and check.hold_slip_mm < 1.0
    assert check.end_s < check.watched_s <= check.end_s + 2.0 + 1e-9  # DONE at 4.8 s, then 0.5 s still
    assert "dropped it" in check.reason and "as it withdrew" in check.reason
    cut = check_taker_carry(scenario, carry_limit=0.0)  # the ablation: judged only up to the run's end
    assert cut.carried and 5.0 < cut.slip_mm < 10.0, cut
    metrics = simulate(scenario, tick_timing=False).verdict.metrics
    assert metrics["outcome"] == "sunk" and metrics["taker_slip_mm"] > 10.0


def test_the_carry_past_the_runs_end_is_bounded_and_its_settings_checked():
    scenario = load_scenario(overrides=["simulation_duration=3.0"])  # the taker withdraws as it ends
    late = check_taker_carry(scenario)
    assert late.carried and late.end_s == 3.0 and 3.0 < late.watched_s <= 3.5 + 1e-9
    done = check_taker_carry(dc.replace(scenario, simulation_duration=4.0))  # withdrawn and still by then
    assert done.carried and done.watched_s == pytest.approx(done.end_s, abs=1e-9)
    for field in ("settle", "carry_limit"):
        with pytest.raises(ValueError, match=field):
            check_taker_carry(scenario, **{field: -1.0})


def test_a_weak_pinch_off_the_axis_lets_the_baton_slide_as_the_weight_comes_over():
    # Run 158 of the robustness campaign: 12.3 N per finger at mu 0.39 gives 9.6 N of friction (10.2 N on
    # the axis, where both columns of pad spheres touch) for a 9.5 N baton; its pinch sits 4.8 mm off the
    # axis, where one column touches: the baton slides down until it has centred itself in the pinch,
    # before the hand withdraws. The handover (the campaign's giver) slid it as far.
    scenario = load_scenario(CASES / "slid_down_an_off_axis_pinch.yaml")
    check = check_taker_carry(scenario)
    assert check.grip_n == pytest.approx(scenario.taker.human.grip_strength)
    assert check.sunk and not check.dropped and not check.carried
    assert 15.0 < check.slip_mm < 30.0 and check.hold_slip_mm > 10.0  # it slid before the hand withdrew
    assert "let it slide before it withdrew" in check.reason and "4.6 mm off" in check.reason
    metrics = simulate(scenario, tick_timing=False).verdict.metrics
    assert metrics["outcome"] == "sunk" and abs(metrics["taker_slip_mm"] - check.slip_mm) < 8.0  # 17.6, 24.1
    # On the axis the same pinch keeps it.
    on_axis = check_taker_carry(_style(scenario, contact_push=0.0))
    assert on_axis.carried and on_axis.slip_mm < 2.0


def test_a_pinch_far_below_the_centre_lets_the_baton_tip_over_with_four_times_its_weight_in_friction():
    """A wider population's run: the giver grasps the 0.47 kg baton 23 mm above its centre, so the taker's
    pinch (14.1 N at mu 0.68: 19.1 N of friction for 4.6 N) sits 127 mm below the centre, 23 mm above the
    lower end. The handover drops it once the giver has let go; so does the check."""
    scenario = load_scenario(CASES / "tipped_over_a_pinch_far_below_its_centre.yaml")
    check = check_taker_carry(scenario)
    assert 2 * scenario.baton.mu * check.grip_n > 4 * scenario.baton.mass * 9.81
    assert check.dropped and check.drop_m > 0.1 and check.slip_mm > 50.0
    metrics = simulate(scenario, tick_timing=False).verdict.metrics
    assert metrics["outcome"] == "dropped" and metrics["lowest_baton_drop_m"] > 0.1
    # With the giver's grasp of the shipped scenarios (70 mm above the centre) the same hand carries it.
    assert check_taker_carry(dc.replace(scenario, baton=dc.replace(scenario.baton, grip_offset=0.07))).carried


def test_a_taker_whose_grip_never_becomes_firm_never_takes_the_baton():
    # A run too short for the default taker to touch the baton (at about 1.06 s): the gentle giver never lets
    # go, and the check says the taker did not take it.
    check = check_taker_carry(load_scenario(overrides=["simulation_duration=1.0"]))
    assert not check.carried and check.sunk and np.isinf(check.slip_mm)
    assert check.reason.endswith("it never took the baton")


def test_taker_grip_and_the_gentle_givers_grip_by_hand():
    scenario = load_scenario(overrides=["baton.mass=1.0", "taker.human.grip_strength=30.0"])
    assert taker_grip(scenario, 10.0) == pytest.approx(30.0)  # 20 + 1.8 * 10 = 38, capped
    scenario = load_scenario(overrides=["baton.mass=0.5"])
    assert taker_grip(scenario, 10.0) == pytest.approx(29.0)
    # The hold grip (20 N), or 1.3 m g / (2 mu) if more (1.8 kg at mu 0.4: 28.7 N), at most grip_max (40 N).
    assert gentle_hold_grip(load_scenario(), 9.81) == pytest.approx(20.0)
    heavy = load_scenario(overrides=["baton.mass=1.8", "baton.mu=0.4"])
    assert gentle_hold_grip(heavy, 9.81) == pytest.approx(1.3 * 1.8 * 9.81 / 0.8)
    assert gentle_hold_grip(load_scenario(overrides=["baton.mass=1.8", "baton.mu=0.2"]), 9.81) == 40.0


def test_the_check_names_what_it_cannot_take():
    with pytest.raises(ValueError, match=r"taker\.model"):
        check_taker_carry(load_scenario(overrides=["taker.model=scripted"]))
    with pytest.raises(ValueError, match="release"):
        check_taker_carry(load_scenario(), release=0.0)


def test_a_hand_that_holds_the_baton_still_lets_the_pinch_centre_as_the_campaigns_giver_does():
    """A campaign run the campaign's giver transferred (0.2 mm slip in the taker's hand): holding the baton
    still while the taker lifts, the taker's fingers slide up its axis (96 -> 82 mm below the centre) and
    centre on it. The check's hand does the same and carries it; the earlier check, which let the baton rise
    with the lift from the taker's firm grip on, kept the pinch 4.6 mm off the axis and tipped the baton out
    of the hand as it withdrew."""
    scenario = load_scenario(CASES / "carried_off_a_pinch_held_still.yaml")
    assert (
        2 * scenario.baton.mu * taker_grip(scenario) > 1.25 * scenario.baton.mass * 9.81
    )  # not a weak pinch
    check = check_taker_carry(scenario)
    assert check.carried and check.slip_mm < 1.0 and check.offset_mm < 1.0, check
    assert np.isfinite(check.let_go_s)
    earlier = check_taker_carry(scenario, hold_still=False)
    assert earlier.dropped and earlier.drop_m > 1.0 and "as it withdrew" in earlier.reason


def test_a_taker_whose_arm_takes_less_than_half_the_weight_never_takes_the_baton():
    """A relaxed arm (200 N/m) whose feed-forward takes at most 2 N, with a 5 mm lift (1 N more through its
    spring): 3 N of the 0.8 kg baton's 7.8 N. Held still, it never takes half of it, and the check says it
    never took the baton; the earlier check, which took the weight off regardless, left it to a hand that
    sinks (7.8 - 2) / 200 - 0.005 = 24 mm below its aim under it, and called that carried."""
    scenario = _style(load_scenario(), carry_max=2.0, stiffness=200.0, lift_height=0.005)
    check = check_taker_carry(scenario)
    assert not check.carried and np.isinf(check.let_go_s) and np.isinf(check.slip_mm)
    assert "never took half of the weight" in check.reason
    assert check_taker_carry(scenario, hold_still=False).carried


def test_a_taker_that_comes_back_from_an_abort_too_late_cannot_carry_the_baton_by_the_end():
    """A wider population's run: the taker aborts before its grip is firm, comes back, and its grip is firm
    again only 0.1 s before the run ends (stuck in the handover). The check keeps the abort of a taker who
    comes back: its hand lets go too late for the taker to hold the baton alone by the end. Without the abort
    the same taker takes it early and carries it."""
    scenario = load_scenario(CASES / "came_back_too_late_to_take_it.yaml")
    check = check_taker_carry(scenario)
    assert not check.carried and np.isfinite(check.let_go_s)
    assert check.let_go_s + check.release_s > scenario.simulation_duration - 0.1
    assert "too late to carry it alone" in check.reason and "5.00 s" in check.reason
    assert check_taker_carry(dc.replace(scenario, taker=dc.replace(scenario.taker, abort_time=None))).carried
