"""The judge on a real plant run in which the giver lets go before the taker touches the baton: it falls
freely into the taker's closing fingers, which catch it within drop_height and hold it at rest to the end.
The fall is read from the plant's contacts and poses by hand, then judged."""

import numpy as np
import pytest
import torch

from gripmpc.outcome import JudgeConfig, judge
from gripmpc.sim.run import simulate
from gripmpc.sim.scenario import load_scenario

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def early_open():
    """A wrist sensor drifting at -2.4 N/s reads a falling load: the threshold trigger fires at about 0.97 s,
    before the taker's first touch (about 1.04 s), and with the reference straight to the actuator the
    fingers open at once."""
    overrides = [
        "output.replay=false",
        "sensor.drift_rate=-2.4",
        "controller.release_policy=threshold",
        "controller.grip_controller=direct",
    ]
    return simulate(load_scenario(overrides=overrides), tick_timing=False)


def test_a_baton_let_go_before_the_taker_touches_it_is_dropped_though_caught_within_drop_height(early_open):
    s, m = early_open.signals, early_open.metrics
    t, z = s["t"], s["baton_position_W"][:, 2]
    giver, taker = s["giver_in_contact"], s["taker_in_contact"]
    last_giver = int(np.flatnonzero(giver)[-1])
    first_taker = int(np.argmax(taker))
    # The plant's truth: the giver's fingers left the baton before the taker's first touched it, and the
    # baton fell more than 10 mm in between, touching neither hand; it ends at rest in the taker's hand,
    # less than drop_height below its start.
    assert last_giver < first_taker and not (giver | taker)[last_giver + 1 : first_taker].any()
    fall = z[last_giver] - z[last_giver + 1 : first_taker + 1].min()  # [m] before the first catch, by hand
    assert fall > 0.010
    assert z[0] - z.min() < JudgeConfig().drop_height
    assert taker[t >= t[-1] - 0.1].all() and not giver[t >= t[-1] - 0.1].any()
    assert m["taker_load_share_final"] > 0.95 and m["final_relative_speed"] < JudgeConfig().rest_speed
    # The verdict: a drop caught lower down, not a transfer.
    assert m["free_fall_mm"] >= fall * 1e3
    assert m["outcome"] == "dropped" and not m["ok"], m["reason"]
    assert judge(s).outcome == "dropped"
