"""Every shipped scenario, simulated: it ends in its expected outcome, with the figures the generated results
give for it (``docs/results/policies.json``: the default policy through the MPC, the human taker, the default
plant step; the docs quote that table). Runs are deterministic (seeded), so the tolerances are those a
regression would break, not noise."""

import json
from pathlib import Path

import pytest
import torch

from gripmpc.sim.run import simulate
from gripmpc.sim.scenario import SCENARIOS, load_scenario

torch.set_num_threads(1)

RESULTS = Path(__file__).parents[2] / "docs" / "results" / "policies.json"
_POLICIES = json.loads(RESULTS.read_text())
GENERATED = {
    r["scenario"]: r
    for r in _POLICIES["rows"]
    if r["policy"] == "lstm"
    and r["controller"] == "mpc"
    and r["plant_time_step"] == _POLICIES["default_step_s"]
}
"""scenario name -> its row of the generated results (outcome, max slip [mm], release duration [ms], ...)."""


def test_the_generated_table_covers_every_shipped_scenario():
    assert set(GENERATED) == {p.stem for p in SCENARIOS.glob("*.yaml")}


@pytest.mark.parametrize("name", sorted(GENERATED))
def test_shipped_scenario_ends_as_expected_with_the_generated_figures(name):
    want = GENERATED[name]
    m = simulate(load_scenario(name, overrides=["output.replay=false"]), tick_timing=False).metrics
    assert m["outcome"] == m["expected_outcome"] == want["outcome"] == want["expected_outcome"], m["reason"]
    assert m["ok"] and not m["dropped"]
    assert m["plant_time_step"] == want["plant_time_step"]
    assert m["max_slip_mm"] == pytest.approx(want["max_slip_mm"], abs=0.3)
    if want["release_duration_ms"] is None:
        assert m["release_duration_ms"] is None
    else:
        assert m["release_duration_ms"] == pytest.approx(want["release_duration_ms"], abs=50.0)
    assert m["taker_pull_peak_n"] == pytest.approx(want["taker_pull_peak_n"], rel=0.25)
    # While the giver must hold (before release), the plant's squeeze never falls below the true no-slip grip.
    assert m["min_no_slip_margin_before_release_n"] >= 0.0
