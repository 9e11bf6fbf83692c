"""Every shipped scenario, simulated: it ends in its expected outcome, with the figures the README's
closed-loop
table gives for it (default policy, MPC, human taker, default plant step). Runs are deterministic (seeded), so
the tolerances are those a regression would break, not noise."""

import pytest
import torch

from gripmpc.systems.run import simulate
from gripmpc.systems.scenario import SCENARIOS, load_scenario

torch.set_num_threads(1)

# name: (outcome, max slip in the giver's fingers [mm], release duration [ms] (None: never let go),
#        taker pull peak [N]) — the README's table, measured with `gripmpc simulate --scenario NAME`.
README_FIGURES = {
    "biased_sensor": ("transferred", 0.01, 117, 2.1),
    "default": ("transferred", 0.01, 142, 2.1),
    "heavy_baton": ("transferred", 0.02, 550, 2.1),
    "low_friction": ("transferred", 0.01, 150, 1.9),
    "sensor_faults": ("transferred", 0.01, 150, 2.1),
    "slow_taker": ("transferred", 0.01, 375, 0.1),
    "taker_abort": ("kept", 0.03, None, 2.1),
    "taker_lifts_first": ("transferred", 0.01, 83, 2.1),
    "taker_pulls": ("transferred", 0.01, 142, 2.1),
    "taker_returns": ("transferred", 0.03, 1742, 2.1),
    "very_low_friction": ("transferred", 0.01, 392, 3.7),
    "weak_taker": ("stuck", 0.13, None, 5.2),
}


def test_the_table_covers_every_shipped_scenario():
    assert set(README_FIGURES) == {p.stem for p in SCENARIOS.glob("*.yaml")}


@pytest.mark.parametrize("name", sorted(README_FIGURES))
def test_shipped_scenario_ends_as_expected_with_the_readme_figures(name):
    outcome, slip, release, pull = README_FIGURES[name]
    m = simulate(load_scenario(name, overrides=["replay=false"]), tick_timing=False).metrics
    assert m["outcome"] == outcome == m["expected_outcome"], m["reason"]
    assert m["ok"] and not m["dropped"]
    assert m["max_slip_mm"] == pytest.approx(slip, abs=0.3)
    if release is None:
        assert m["release_duration_ms"] is None
    else:
        assert m["release_duration_ms"] == pytest.approx(release, abs=50.0)
    assert m["taker_pull_peak_n"] == pytest.approx(pull, rel=0.25)
    # While the giver must hold (before release), the plant's squeeze never falls below the true no-slip grip.
    assert m["min_no_slip_margin_before_release_n"] >= 0.0
