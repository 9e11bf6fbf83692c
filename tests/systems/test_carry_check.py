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
