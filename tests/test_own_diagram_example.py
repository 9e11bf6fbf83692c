"""examples/own_diagram.py: gripmpc's trigger, forecaster and MPC in a diagram of a user's own (a C++
trajectory source for the wrist, a C++ LinearSystem for the gripper) hold the object above its no-slip grip,
computed here by hand, and let go once the taker carries it."""

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "examples"))
import own_diagram  # noqa: E402


@pytest.mark.parametrize(("mass", "mu"), [(0.5, 0.5), (1.2, 0.6)])
def test_own_diagram_holds_above_the_no_slip_grip_and_lets_go_after_the_take(mass, mu):
    result = own_diagram.run(mass, mu)
    t_w, wrench = own_diagram.wrist_wrench(mass)
    # A lower bound of the no-slip grip by hand, s |f_t| / (2 mu) for the parallel jaw (s = 1.3; f_t the load
    # across the squeeze axis y_G, which friction alone must carry), of the wrench the controller read one
    # tick earlier (its command is state: one tick late). Before release f_t is the whole load's; after it,
    # until the let-go, at least the weight not yet taken: the giver yields to the taker's pull (x) and to a
    # lift beyond the weight (z < 0), so those parts are left out here.
    n = t_w.size
    command, release = result["command"][1 : n + 1], result["release"][1 : n + 1]
    holding = result["let_go"][1 : n + 1] < 0.5
    after = np.stack([np.zeros(n), np.maximum(wrench[2], 0.0)])
    load = np.where(release < 0.5, wrench[[0, 2]], after)
    by_hand = 1.3 * np.linalg.norm(load, axis=0) / (2 * mu)
    releasing = holding & (release > 0.5)
    assert releasing.sum() >= 20  # the floor binds here (the reference falls to 0): the check is not vacuous
    assert np.all(command[releasing] < 19.0)  # the hold grip is gone: the floor is what holds it
    # The pyramid's eight facets and the 1 mN margin keep the MPC's floor at or just above the cone's.
    assert np.min(command[holding] - by_hand[holding]) >= -0.01
    assert result["margin_n"] >= -1e-6  # and never below its own floor while it holds
    # The taker takes the load from 1.0 s to 1.5 s: release is detected early in the take, and the giver
    # lets go before the take is over plus its dwell, never before release.
    assert 1.0 < result["release_s"] < 1.2
    assert result["release_s"] < result["let_go_s"] < 1.65
    assert np.isfinite(result["command"]).all()


def test_own_diagram_main_reports_and_exits_zero(capsys):
    assert own_diagram.main([]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith("release started at 1.") and "let go at 1." in out[0]
    assert out[1].startswith("lowest command above the no-slip grip while holding: +0.00 N")
