"""The release trigger's Drake-free step: calibration, threshold, persistence and dropouts, by hand."""

import math

import numpy as np
import pytest

from gripmpc.control.trigger_step import N_SCALARS, TriggerParams, TriggerState, trigger_step

NAN = np.full(6, np.nan)


def _params(**overrides) -> TriggerParams:
    values = dict(skip=1, n_cal=2, k=10.0, weight_fraction=0.35, threshold_floor=0.8, persistence=2)
    values.update(overrides)
    return TriggerParams(**values)


def _force(fz: float, fx: float = 0.0) -> np.ndarray:
    return np.array([fx, 0.0, fz, 0.0, 0.0, 0.0])


def _run(params, *wrenches) -> TriggerState:
    s = TriggerState.initial(params)
    for w in wrenches:
        s = trigger_step(s, w, params)
    return s


def test_calibration_sets_the_tare_and_the_threshold_by_hand():
    params = _params()
    s = _run(params, _force(50.0), _force(10.0), _force(10.4))  # the first valid sample is skipped
    assert (s.n_valid, s.n_cal, s.calibrated) == (3.0, 2.0, 1.0)
    np.testing.assert_allclose(s.tare, _force(10.2), rtol=0, atol=1e-12)  # mean of the two recorded
    # d_max = 0.2 N; k d_max = 2.0 N, under the cap 0.35 × 10.2 = 3.57 N and above the floor 0.8 N
    assert s.threshold == pytest.approx(2.0, abs=1e-12)
    np.testing.assert_allclose(s.detection, [0.0, 2.0, 1.0], atol=1e-12)
    assert s.release == 0.0


def test_the_threshold_is_capped_by_the_weight_and_floored():
    capped = _run(_params(k=100.0), _force(0.0), _force(10.0), _force(10.4))
    assert capped.threshold == pytest.approx(0.35 * 10.2, abs=1e-12)  # 100 × 0.2 N = 20 N, capped
    floored = _run(_params(k=1.0), _force(0.0), _force(10.0), _force(10.4))
    assert floored.threshold == 0.8  # 1 × 0.2 N, below the floor


def test_release_latches_after_persistence_samples_and_a_dropout_resets_the_count():
    params = _params()
    s = _run(params, _force(0.0), _force(10.0), _force(10.4))  # tare 10.2 N, threshold 2.0 N
    s = trigger_step(s, _force(10.2, fx=2.5), params)  # deviation 2.5 N > 2.0 N: count 1
    assert (s.count, s.release) == (1.0, 0.0)
    assert s.detection[0] == pytest.approx(2.5, abs=1e-12)
    s = trigger_step(s, NAN, params)  # a dropout is no evidence of contact
    assert s.count == 0.0 and s.n_valid == 4.0
    s = trigger_step(s, _force(10.2, fx=2.5), params)
    assert (s.count, s.release) == (1.0, 0.0)
    s = trigger_step(s, _force(10.2, fx=-3.0), params)  # 3.0 N: the second in a row
    assert (s.count, s.release) == (2.0, 1.0)
    s = trigger_step(s, _force(10.2), params)  # below again: the count resets, the release stays
    assert (s.count, s.release) == (0.0, 1.0)
    assert s.detection[0] == 0.0


def test_a_dropout_before_calibration_counts_for_nothing():
    params = _params()
    s = _run(params, NAN, _force(0.0), NAN, _force(10.0), NAN)
    assert (s.n_valid, s.n_cal, s.calibrated) == (2.0, 1.0, 0.0)
    s0 = TriggerState.initial(params)
    assert trigger_step(s0, NAN, params) is s0  # nothing to change


def test_the_step_does_not_modify_its_state_and_packing_round_trips():
    params = _params()
    s = _run(params, _force(0.0), _force(10.0), _force(10.4), _force(10.2, fx=2.5))
    packed = s.pack_memory()
    assert packed.shape == (6 * 2 + 6 + N_SCALARS,)
    np.testing.assert_array_equal(packed[:12], np.concatenate([_force(10.0), _force(10.4)]))
    np.testing.assert_array_equal(packed[-N_SCALARS:], [4.0, 2.0, 1.0, s.threshold, 1.0])
    again = TriggerState.unpack(s.release, s.detection, packed, params)
    before = again.pack_memory().copy()
    after = trigger_step(again, _force(10.2, fx=2.5), params)
    np.testing.assert_array_equal(again.pack_memory(), before)
    assert after.release == 1.0 and again.release == 0.0
    with pytest.raises(ValueError, match="release trigger memory: expected 23 values, got 22"):
        TriggerState.unpack(0.0, np.zeros(3), np.zeros(22), params)
    assert math.isfinite(after.threshold)
