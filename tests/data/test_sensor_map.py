"""The wrist-to-middle-sensor map, checked by statics by hand and against the real Handovers@RPL recording.

The recording (tests/fixtures, 0.8 kg baton) is read raw: who holds comes from the handle grips (giver-only:
giver > 10 N, taker < 1 N before the crossing; taker-only: the reverse after it). Measured there: the middle
sensor's f_y moves by 0.80 m g from the giver-only to the taker-only hold (not m g: it never sees the whole
weight), and its torques move by Tx = 0.010 m x f_y, Tz = -0.014 m x f_y (the load acts about 1.7 cm from
the sensor's centre).
"""

from pathlib import Path

import numpy as np
import pytest

from gripmpc.data.sensor_map import (
    GRAVITY,
    MiddleSensorMap,
    held_mass_kg,
    middle_sensor_matrix,
    wrist_to_middle_sensor,
)

SAMPLE = Path(__file__).parents[1] / "fixtures" / "handovers_rpl_sample" / "handover_sample"
MASS = 0.8  # [kg] the recording's baton


def _csv(name: str) -> np.ndarray:
    return np.loadtxt(SAMPLE / name, delimiter=",", skiprows=1)


@pytest.fixture(scope="module")
def holds():
    """(giver-only hold mean, taker-only hold mean) of the raw middle-sensor wrench [N, N·m]."""
    w = _csv("Wrench_interaction_saved.csv")
    giver, taker = -_csv("Wrench_giver_saved.csv")[:, 2], -_csv("Wrench_taker_saved.csv")[:, 2]
    rows = np.arange(len(w))
    alone_g = (giver > 10) & (taker < 1) & (rows < 400)
    alone_t = (taker > 10) & (giver < 1) & (rows > 400) & (rows < 640)
    assert alone_g.sum() > 100 and alone_t.sum() > 150  # both holds are long in the recording
    return w[alone_g].mean(axis=0), w[alone_t].mean(axis=0)


def test_the_middle_sensor_sees_080_of_the_weight_on_the_real_recording(holds):
    giver, taker = holds
    m = MiddleSensorMap()
    assert -giver[1] / (MASS * GRAVITY) == pytest.approx(m.giver_hold_share, abs=0.01)  # measured 0.279
    assert taker[1] / (MASS * GRAVITY) == pytest.approx(m.taker_hold_share, abs=0.01)  # measured 0.519
    kappa = (taker[1] - giver[1]) / (MASS * GRAVITY)
    assert kappa == pytest.approx(0.798, abs=0.005)
    assert m.vertical_share == pytest.approx(kappa, abs=0.01)


def test_a_full_transfer_at_the_wrist_maps_to_the_recorded_middle_sensor_change(holds):
    """A wrist that holds the 0.8 kg baton and lets the taker take all of it, the load acting through the
    grasp axis: tared wrist wrench in I = (0, m g, 0, 0, 0, 0). Mapped, it must give the recorded change of
    the middle sensor between the two holds: f_y 6.26 N, Tx +0.064 N·m, Tz -0.089 N·m (to the recording's
    noise); without the map the forecaster would read f_y = 7.85 N (25 % more) and no torque."""
    giver, taker = holds
    recorded = taker - giver
    wrist = np.array([0.0, MASS * GRAVITY, 0.0, 0.0, 0.0, 0.0])
    mapped = wrist_to_middle_sensor(wrist)
    assert mapped[1] == pytest.approx(recorded[1], abs=0.1)
    assert mapped[3] == pytest.approx(recorded[3], abs=0.01)
    assert mapped[5] == pytest.approx(recorded[5], abs=0.01)
    assert abs(wrist[1] - recorded[1]) > 1.5  # the unmapped wrist reading is far off


def test_map_is_the_rigid_body_wrench_shift_by_hand():
    """tau_S = kappa (tau_G - r_GS x f); f scaled per axis. By hand for r_GS = (0.1, -0.2, 0.3) m,
    f = (1, 2, 3) N, tau_G = (0.5, -0.5, 0.25) N·m, kappa = 0.3 + 0.5, horizontal share 0.9."""
    m = MiddleSensorMap(
        giver_hold_share=0.3, taker_hold_share=0.5, horizontal_share=0.9, r_GS=[0.1, -0.2, 0.3]
    )
    f, tau = np.array([1.0, 2.0, 3.0]), np.array([0.5, -0.5, 0.25])
    r_x_f = np.array([-0.2 * 3 - 0.3 * 2, 0.3 * 1 - 0.1 * 3, 0.1 * 2 - (-0.2) * 1])  # r x f component-wise
    expected = np.r_[0.9 * 1.0, 0.8 * 2.0, 0.9 * 3.0, 0.8 * (tau - r_x_f)]
    np.testing.assert_allclose(wrist_to_middle_sensor(np.r_[f, tau], m), expected, atol=1e-12)
    batch = np.stack([np.r_[f, tau], 2 * np.r_[f, tau]])
    np.testing.assert_allclose(wrist_to_middle_sensor(batch, m), batch @ middle_sensor_matrix(m).T)


def test_held_mass_from_the_hold_wrench():
    assert held_mass_kg([0.0, 0.0, 1.4 * GRAVITY, 0.1, 0.0, 0.0]) == pytest.approx(1.4, abs=1e-12)
    assert held_mass_kg([3.0, 0.0, 4.0, 0, 0, 0], gravity=5.0) == pytest.approx(1.0)
    with pytest.raises(ValueError, match="hold_wrench"):
        held_mass_kg([0.0, np.nan, 1.0, 0, 0, 0])


def test_bad_map_fields_are_named():
    with pytest.raises(ValueError, match="MiddleSensorMap.r_GS"):
        middle_sensor_matrix(MiddleSensorMap(r_GS=[0.0, 0.0]))
    with pytest.raises(ValueError, match="MiddleSensorMap.horizontal_share"):
        middle_sensor_matrix(MiddleSensorMap(horizontal_share=-1.0))
    with pytest.raises(ValueError, match="wrench_I"):
        wrist_to_middle_sensor(np.zeros(5))
