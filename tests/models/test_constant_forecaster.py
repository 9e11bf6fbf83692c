"""The constant-mean forecaster: ConstantBaseline's forecast behind GripForecaster's streaming interface."""

import numpy as np
import pytest

from gripmpc.models.constant import ConstantMeanForecaster


def test_the_forecast_is_linear_in_the_held_mass():
    c = ConstantMeanForecaster(profile=np.array([4.0, 2.0]), mass_slope=np.array([5.0, 1.0]))
    np.testing.assert_allclose(c.forecast(1.0), [9.0, 3.0])
    np.testing.assert_allclose(c.forecast(2.0), [14.0, 4.0])
    np.testing.assert_allclose(c.forecast(), c.forecast(0.8))  # the default mass, as GripForecaster's
    assert c.mass_input and not ConstantMeanForecaster(profile=np.ones(3)).mass_input


def test_a_file_round_trips_and_loads_without_pickle(tmp_path):
    c = ConstantMeanForecaster(profile=np.linspace(9, 0, 70), mass_slope=np.full(70, 2.0), fitted_on="x")
    back = ConstantMeanForecaster.load(c.save(tmp_path / "c.npz"))
    np.testing.assert_array_equal(back.profile, c.profile)
    np.testing.assert_array_equal(back.mass_slope, c.mass_slope)
    assert back.fitted_on == "x" and back.rate_hz == 120.0
    np.savez(tmp_path / "evil.npz", profile=np.array([object()], dtype=object), rate_hz=120.0)
    with pytest.raises(ValueError, match=r"evil\.npz: not a constant-mean forecaster file"):
        ConstantMeanForecaster.load(tmp_path / "evil.npz")


def test_bad_files_and_arrays_are_named(tmp_path):
    np.savez(tmp_path / "partial.npz", rate_hz=120.0)
    with pytest.raises(ValueError, match=r"partial\.npz: not a constant-mean forecaster file: .*profile"):
        ConstantMeanForecaster.load(tmp_path / "partial.npz")
    with pytest.raises(ValueError, match=r"missing\.npz: not a constant-mean forecaster file"):
        ConstantMeanForecaster.load(tmp_path / "missing.npz")
    with pytest.raises(ValueError, match="profile: expected a finite"):
        ConstantMeanForecaster(profile=np.array([1.0, np.nan]))
    with pytest.raises(ValueError, match=r"mass_slope: expected a finite \(2,\) array"):
        ConstantMeanForecaster(profile=np.ones(2), mass_slope=np.ones(3))
