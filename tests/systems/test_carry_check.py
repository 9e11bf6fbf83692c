"""The hand-alone carry check: whether the human taker can carry the baton away by itself."""

import dataclasses as dc
from pathlib import Path

import pytest

from gripmpc.systems.carry_check import check_taker_carry, taker_grip
from gripmpc.systems.scenario import load_scenario

CASES = Path(__file__).parents[1] / "fixtures" / "cases"


def test_the_default_taker_carries_the_baton_away_where_its_reach_aims():
    check = check_taker_carry(load_scenario())
    assert check.grip_n == pytest.approx(20.0 + 1.8 * 0.8 * 9.81)  # its grip-load coupling at 0.8 kg
    assert check.carried and check.reason is None
    # From the moment it holds the baton alone (the pads settling into it included): 0.16 mm
    assert check.slip_mm < 0.3 and check.drop_m < 1e-3
    assert check.offset_mm == pytest.approx(1e3 * 1.0 / 500.0)  # contact_push / stiffness: 2 mm


def test_a_weak_pinch_off_the_axis_lets_a_heavy_baton_tip_out_of_the_hand_as_it_withdraws():
    # Run 734 of the robustness campaign: 12.7 N per finger at mu 0.62 holds the 1.41 kg baton's weight with
    # 15 % to spare, but its reach aims the pinch 4.7 mm off the axis (its bump), 80 mm below the centre.
    scenario = load_scenario(CASES / "tipped_out_of_a_weak_pinch.yaml")
    check = check_taker_carry(scenario)
    assert check.grip_n == pytest.approx(scenario.human_taker.grip_strength)  # at its strength
    assert not check.carried and check.dropped and check.drop_m > 0.5
    assert "dropped it" in check.reason and "withdrawal" in check.reason
    # What tips it: the same pinch on the baton's axis keeps it, and so does twice the grip off the axis.
    on_axis = dc.replace(scenario, human_taker=dc.replace(scenario.human_taker, contact_push=0.0))
    assert check_taker_carry(on_axis).carried and check_taker_carry(on_axis).slip_mm < 0.5
    strong = dc.replace(scenario, human_taker=dc.replace(scenario.human_taker, grip_strength=25.0))
    assert check_taker_carry(strong).carried


def test_taker_grip_is_the_grip_load_coupling_within_the_strength():
    scenario = load_scenario(overrides=["baton_mass=1.0", "human_taker.grip_strength=30.0"])
    assert taker_grip(scenario, 10.0) == pytest.approx(30.0)  # 20 + 1.8 * 10 = 38, capped
    scenario = load_scenario(overrides=["baton_mass=0.5"])
    assert taker_grip(scenario, 10.0) == pytest.approx(29.0)


def test_the_check_names_what_it_cannot_take():
    with pytest.raises(ValueError, match="taker_model"):
        check_taker_carry(load_scenario(overrides=["taker_model=scripted"]))
    with pytest.raises(ValueError, match="hold"):
        check_taker_carry(load_scenario(), hold=0.0)


def test_a_weak_pinch_off_the_axis_lets_the_baton_slide_as_soon_as_it_holds_it_alone():
    # Run 158 of the robustness campaign: 12.3 N per finger at mu 0.39 gives 9.6 N of friction (10.2 N on the
    # axis, where both columns of pad spheres touch) for a 9.5 N baton, but the reach's bump puts the pinch
    # 2.02 N / 380 N/m = 5.3 mm off the axis, where one column touches: the baton slides down until it has
    # centred itself in the pinch, before the hand moves. Counted from the end of the hold it looked carried
    # (8.7 mm); counted from where the hand took it, 20.8 mm.
    scenario = load_scenario(CASES / "slid_down_an_off_axis_pinch.yaml")
    check = check_taker_carry(scenario)
    assert check.offset_mm == pytest.approx(1e3 * 2.0195 / 379.94, abs=0.05)
    assert check.grip_n == pytest.approx(scenario.human_taker.grip_strength)
    assert check.sunk and not check.dropped and not check.carried
    assert 15.0 < check.slip_mm < 30.0 and check.hold_slip_mm > 10.0  # it slid while the hand held still
    assert "let it slide while it held it still" in check.reason and "5.3 mm off" in check.reason
    # On the axis the same pinch keeps it.
    on_axis = dc.replace(scenario, human_taker=dc.replace(scenario.human_taker, contact_push=0.0))
    assert check_taker_carry(on_axis).carried and check_taker_carry(on_axis).slip_mm < 2.0


def test_the_check_slides_the_baton_as_far_as_the_handover_does():
    """The handover itself (the campaign run replayed): the baton slid 20.4 mm in the taker's hand as the
    giver let go (sunk); the hand-alone check finds the same slide within a few mm."""
    from gripmpc.systems.run import simulate

    scenario = load_scenario(CASES / "slid_down_an_off_axis_pinch.yaml", overrides=["replay=false"])
    metrics = simulate(scenario, tick_timing=False).verdict.metrics
    assert metrics["outcome"] == "sunk"
    assert abs(metrics["taker_slip_mm"] - check_taker_carry(scenario).slip_mm) < 3.0


def test_a_pinch_far_below_the_centre_lets_the_baton_tip_over_with_four_times_its_weight_in_friction():
    """A wider population's run: the giver grasps the 0.47 kg baton 23 mm above its centre, so the taker's
    pinch (14.1 N at mu 0.68: 19.1 N of friction for 4.6 N) sits 127 mm below the centre, 23 mm above the
    lower end. The handover dropped it once the giver had let go (0.15 m); so does the hand alone."""
    from gripmpc.systems.run import simulate

    scenario = load_scenario(CASES / "tipped_over_a_pinch_far_below_its_centre.yaml")
    check = check_taker_carry(scenario)
    assert check.dropped and check.drop_m > 0.1 and check.slip_mm > 50.0
    metrics = simulate(scenario, tick_timing=False).verdict.metrics
    assert metrics["outcome"] == "dropped" and metrics["lowest_baton_drop_m"] > 0.1
    # With the giver's grasp of the shipped scenarios (70 mm above the centre) the same hand carries it.
    assert check_taker_carry(dc.replace(scenario, baton_grip_offset=0.07)).carried
