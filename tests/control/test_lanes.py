"""The grip-force predictor's pure step (gripmpc.control.lanes), without a diagram: arming, tares, release
latch and scale, the frozen play-out and faults, each against numbers worked out by hand with a forecaster
whose output is known."""

import dataclasses as dc
import subprocess
import sys

import numpy as np
import pytest

from gripmpc.control.lanes import LaneParams, PredictorState, played, predictor_step

H, S, N_TARE = 5, 2, 3
HOLD = 20.0


class Echo:
    """A forecaster whose forecast is ``level`` everywhere and whose state counts its steps."""

    def __init__(self, level: float = 10.0):
        self.level = level
        self.inputs = []

    def initial_state(self):
        return np.zeros(S)

    def step(self, state, x):
        self.inputs.append(np.array(x))
        return np.asarray(state) + 1.0, np.full(H, self.level)


def params(**changes) -> LaneParams:
    base = LaneParams(
        hold_grip=HOLD,
        min_forecast_start=1.0,
        max_scale=3.0,
        frozen=False,
        follows=False,
        hold_gain=0.5,
        to_input=np.eye(6),
        mass_input=False,
        horizon=H,
        state_size=S,
        n_tare=N_TARE,
        arm_at=2,
        window_n=4,
        stagger=2,
    )
    return dc.replace(base, **changes)


def run(p, forecaster, wrenches, releases=None):
    """Step through ``wrenches`` (and release flags); the states and references after each tick."""
    state = PredictorState.initial(forecaster.initial_state(), p)
    reference, forecast = np.full(H, p.hold_grip), np.zeros(H)
    out = []
    for k, w in enumerate(wrenches):
        release = 0.0 if releases is None else releases[k]
        state, reference, forecast = predictor_step(state, reference, forecast, w, release, p, forecaster)
        out.append((state, reference, forecast))
    return out


def test_the_packed_state_unpacks_to_itself_in_the_documented_order():
    p = params()
    s = PredictorState.initial(np.array([0.5, -0.5]), p)
    s.tare[1] = np.arange(6.0)
    s.n_valid, s.active, s.hold_level = 7.0, 1.0, 12.5
    v = s.pack()
    assert v.shape == (2 * S + 12 + 6 * N_TARE + 12 + H,)
    assert list(v[:4]) == [0.5, -0.5, 0.5, -0.5]  # the two lanes' LSTM states first
    assert list(v[4 + 6 : 4 + 12]) == list(range(6))  # then the tares (lane B's second)
    scalars = v[4 + 12 + 6 * N_TARE :][:12]
    assert (scalars[1], scalars[7], scalars[11]) == (7.0, 1.0, 12.5)  # n_valid, active, hold_level
    again = PredictorState.unpack(v, p)
    assert np.array_equal(again.pack(), v)
    with pytest.raises(ValueError, match="expected 51 values, got 50"):
        PredictorState.unpack(v[:-1], p)


def test_lanes_arm_on_their_delays_with_the_tare_of_the_trailing_samples_and_rearm_when_full():
    """arm_at 2, stagger 2, window 4: lane A arms on sample 2 (tare = mean of samples 1-2), lane B on sample
    4 (tare = mean of samples 2-4, the 3-sample buffer), lane A again once its window holds 4 samples."""
    p, f = params(), Echo()
    wrenches = [np.full(6, float(k)) for k in range(1, 8)]
    out = run(p, f, wrenches)
    armed = [tuple(s.armed) for s, _, _ in out]
    assert armed[:4] == [(0, 0), (1, 0), (1, 0), (1, 1)]
    assert out[1][0].tare[0] == pytest.approx(np.full(6, 1.5))
    assert out[3][0].tare[1] == pytest.approx(np.full(6, 3.0))
    assert [s.age[0] for s, _, _ in out] == [0, 1, 2, 3, 4, 1, 2]  # re-armed on sample 6
    assert out[5][0].tare[0] == pytest.approx(np.full(6, 5.0))  # mean of samples 4-6
    assert f.inputs[0] == pytest.approx(np.full(6, 0.5))  # sample 2 minus its tare 1.5
    assert all(np.array_equal(r, np.full(H, HOLD)) for _, r, _ in out)  # not following: the hold grip


def test_release_latches_the_older_lane_and_scales_its_forecast_to_the_hold_grip():
    """Release on sample 5: lane A (age 4) leads; scale = 20 / 8 = 2.5, the reference 2.5 x the forecast;
    only lane A streams after it."""
    p, f = params(), Echo(level=8.0)
    out = run(p, f, [np.ones(6)] * 7, releases=[0, 0, 0, 0, 1, 0, 0])
    s, reference, forecast = out[4]
    assert (s.released, s.active, s.window, s.scale, s.elapsed) == (1.0, 0.0, 4.0, 2.5, 0.0)
    assert reference == pytest.approx(np.full(H, 20.0)) and forecast == pytest.approx(np.full(H, 8.0))
    assert out[6][0].age[1] == out[4][0].age[1]  # lane B stopped
    assert out[6][0].elapsed == 2.0


def test_the_scale_is_clipped_and_the_level_floored():
    p = params(max_scale=3.0, min_forecast_start=4.0)
    out = run(p, Echo(level=0.5), [np.ones(6)] * 3, releases=[0, 0, 1])
    assert out[2][0].scale == 3.0  # 20 / max(0.5, 4.0) = 5, clipped to 3
    out = run(params(min_forecast_start=4.0), Echo(level=0.5), [np.ones(6)] * 3, releases=[0, 0, 1])
    assert out[2][1] == pytest.approx(np.full(H, 1.5))  # 3 x 0.5


def test_a_frozen_profile_plays_out_and_its_clock_runs_on_through_dropped_samples():
    p = params(frozen=True)
    f = Echo(level=8.0)
    nan = np.full(6, np.nan)
    out = run(p, f, [np.ones(6)] * 3 + [nan, np.ones(6)], releases=[0, 0, 1, 0, 0])
    profile = out[2][0].profile
    assert out[3][0].elapsed == 1.0 and out[3][1] == pytest.approx(played(profile, 2.5, 1, H))
    assert out[4][1][-2:] == pytest.approx([0.0, 0.0])  # two ticks in: zeros past the horizon
    assert played(np.arange(1.0, 6.0), 2.0, 2, 5) == pytest.approx([6.0, 8.0, 10.0, 0.0, 0.0])


def test_a_dropped_sample_or_a_non_finite_forecast_changes_nothing():
    p, f = params(), Echo()
    state = PredictorState.initial(f.initial_state(), p)
    reference, forecast = np.full(H, 7.0), np.full(H, 3.0)
    same = predictor_step(state, reference, forecast, np.full(6, np.nan), 1.0, p, f)
    assert same[0] is state and same[1] is reference and same[2] is forecast
    state = run(p, f, [np.ones(6)] * 2)[-1][0]
    bad = Echo(level=np.nan)
    after, r, fc = predictor_step(state, reference, forecast, np.ones(6), 0.0, p, bad)
    assert np.array_equal(after.pack(), state.pack()) and r is reference and fc is forecast


def test_following_tracks_the_learned_level_below_the_hold_grip():
    """Following, with f_hold averaged at gain 0.5: a forecast of 10 then 5 gives f_hold 10 then 7.5 and
    a reference of 20 x min(1, 5 / 7.5)."""

    class Falls(Echo):
        def step(self, state, x):
            self.level = 10.0 if self.level is None else 5.0
            return np.asarray(state) + 1.0, np.full(H, self.level)

    p, f = params(follows=True, arm_at=1, stagger=8, window_n=16), Falls(level=None)
    out = run(p, f, [np.ones(6)] * 2)
    assert out[0][0].hold_level == 10.0 and out[0][1] == pytest.approx(np.full(H, 20.0))
    assert out[1][0].hold_level == 7.5 and out[1][1] == pytest.approx(np.full(H, 20.0 * 5.0 / 7.5))


def test_the_step_loads_neither_drake_nor_torch():
    code = "import sys, gripmpc.control.lanes; print([m for m in ('pydrake', 'torch') if m in sys.modules])"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
