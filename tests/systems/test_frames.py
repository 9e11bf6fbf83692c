"""Wrist wrench in G <-> interaction wrench in I (gripmpc.systems.frames), checked against the physics."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from gripmpc.data.handover import giver_hold_tare
from gripmpc.systems.frames import (
    DEFAULT_R_IG,
    as_rotation,
    interaction_matrix,
    interaction_wrench,
    load_from_wrench,
    wrist_wrench,
)

G = 9.81
M = 0.8
HOLD_G = np.array([0.0, 0.0, M * G, 0.0, 0.0, 0.0])  # static hold of the 0.8 kg baton, in G


def test_default_rotation_maps_the_axes_as_the_convention_says():
    ex, ey, ez = np.eye(3)
    np.testing.assert_array_equal(DEFAULT_R_IG @ ez, ey)  # z_G (up) -> y_I (up)
    np.testing.assert_array_equal(DEFAULT_R_IG @ ex, ez)  # x_G (towards the taker) -> z_I (along)
    np.testing.assert_array_equal(DEFAULT_R_IG @ ey, ex)  # y_G (squeeze) -> x_I (across)
    assert np.linalg.det(DEFAULT_R_IG) == pytest.approx(1.0)


def test_taker_taking_load_reads_as_positive_interaction_fy():
    """The taker takes 3 N of the weight: the gripper's upward force drops by 3 N, tared f_y = +3 N."""
    w_G = HOLD_G - [0.0, 0.0, 3.0, 0.0, 0.0, 0.0]
    np.testing.assert_allclose(interaction_wrench(w_G, HOLD_G), [0, 3.0, 0, 0, 0, 0], atol=1e-12)


def test_taker_pulling_away_reads_as_positive_interaction_fz():
    """The taker pulls with 2 N towards +x_G: Δf_G,x = −2 N, tared f_z = +2 N (the data set's sign)."""
    w_G = HOLD_G - [2.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    np.testing.assert_allclose(interaction_wrench(w_G, HOLD_G), [0, 0, 2.0, 0, 0, 0], atol=1e-12)


def test_torques_rotate_like_forces():
    w_G = HOLD_G + [0.0, 0.0, 0.0, 0.1, 0.2, 0.3]
    np.testing.assert_allclose(interaction_wrench(w_G, HOLD_G)[3:], [-0.2, -0.3, -0.1], atol=1e-12)


def test_the_shared_tare_zeroes_a_static_hold():
    """Tare from gripmpc.data.giver_hold_tare on a noisy hold: the interaction wrench then averages to 0."""
    rng = np.random.default_rng(0)
    hold = HOLD_G + rng.normal(0, 0.05, (12, 6))
    tare = giver_hold_tare(hold)
    np.testing.assert_allclose(interaction_wrench(hold, tare).mean(axis=0), 0.0, atol=1e-12)


@settings(max_examples=50, deadline=None)
@given(
    w=arrays(float, (5, 6), elements=st.floats(-50, 50)),
    angles=arrays(float, 3, elements=st.floats(-np.pi, np.pi)),
)
def test_wrist_wrench_inverts_interaction_wrench_for_any_rotation(w, angles):
    from scipy.spatial.transform import Rotation

    R = Rotation.from_euler("xyz", angles).as_matrix()
    w_I = interaction_wrench(w, HOLD_G, R)
    np.testing.assert_allclose(wrist_wrench(w_I, HOLD_G, R), w, atol=1e-9)
    # force norms are preserved: a rotation and a sign
    norm = np.linalg.norm
    np.testing.assert_allclose(norm(w_I[:, :3], axis=1), norm((w - HOLD_G)[:, :3], axis=1))


@pytest.mark.parametrize(
    "R",
    [np.diag([1.0, 1.0, -1.0]), 2 * np.eye(3), np.eye(2), [[1, 0, 0], [0, 1, 0], [0, 0, np.nan]], "x"],
    ids=["reflection", "scaled", "shape", "nan", "text"],
)
def test_a_bad_rotation_is_a_value_error(R):
    with pytest.raises(ValueError, match="R_IG"):
        as_rotation(R)
    with pytest.raises(ValueError, match="R_IG"):
        interaction_wrench(HOLD_G, HOLD_G, R)


def test_bad_shapes_name_the_argument():
    with pytest.raises(ValueError, match="wrench_G"):
        interaction_wrench(np.zeros(5), HOLD_G)
    with pytest.raises(ValueError, match="tare_G"):
        interaction_wrench(HOLD_G, np.zeros(3))
    with pytest.raises(ValueError, match="wrench_G"):
        load_from_wrench(np.zeros((2, 6)))


def test_load_is_the_force_part_in_G():
    np.testing.assert_array_equal(load_from_wrench(HOLD_G + [1, 2, 0, 4, 5, 6]), [1.0, 2.0, M * G])


def test_interaction_matrix_is_the_same_map():
    w = HOLD_G + np.arange(6.0)
    np.testing.assert_allclose(interaction_matrix() @ (w - HOLD_G), interaction_wrench(w, HOLD_G), atol=1e-12)
