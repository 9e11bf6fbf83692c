"""handover.png's content, read from the figure's artists (lines, legends, labels), not from its pixels.

The signals are made by hand: a 0.5 kg baton held by the giver, whose fingers carry 0.5 kg x g until the
taker takes half of it at t = 1 s and all of it at t = 1.5 s; the baton slides 3 mm down the giver's fingers
between 0.5 s and 0.8 s; release starts at 1.1 s; the taker aborts at 1.25 s.
"""

import numpy as np
import pytest

from gripmpc.outcome import Verdict
from gripmpc.sim.handover_plot import giver_slip_mm, handover_figure, plot_handover

DT, N = 1 / 120, 240  # 2 s
MASS, G = 0.5, 9.81
RELEASE, ABORT, LAST_GIVER = 1.1, 1.25, 1.5


def hand_made_signals() -> dict:
    t = np.arange(N) * DT
    giver_share = np.where(t < 1.0, 1.0, np.where(t < 1.5, 0.5, 0.0))
    slide_mm = np.clip((t - 0.5) / 0.3, 0.0, 1.0) * 3.0  # 0 -> 3 mm, down (-z_G = -z_W)
    baton = np.zeros((N, 3))
    baton[:, 2] = -0.07 - slide_mm * 1e-3
    baton[:, 1] = 0.4e-3 * t  # along the squeeze axis y_G: pad compression, not slip
    eye = np.broadcast_to(np.eye(3), (N, 3, 3)).copy()
    giver_force, taker_force = np.zeros((N, 3)), np.zeros((N, 3))
    giver_force[:, 2], taker_force[:, 2] = giver_share * MASS * G, (1 - giver_share) * MASS * G
    giver_touch = t < LAST_GIVER
    return {
        "t": t,
        "baton_position_W": baton,
        "baton_rotation_W": eye,
        "baton_velocity_W": np.gradient(baton, t, axis=0),
        "gripper_position_W": np.zeros((N, 3)),
        "gripper_rotation_W": eye.copy(),
        "taker_hand_position_W": np.tile([0.1, 0.0, -0.15], (N, 1)),
        "giver_in_contact": giver_touch,
        "taker_in_contact": t >= 1.0,
        "giver_force_on_baton_W": giver_force,
        "taker_force_on_baton_W": taker_force,
        "giver_squeeze": np.where(giver_touch, 10.0, 0.0),
        "grip_command": np.full(N, 10.0),
        "grip_applied": np.full(N, 10.0),
        "grip_reference": np.full(N, 10.0),
        "taker_grip": np.where(t >= 1.0, 20.0, 0.0),
        "wrench_G": np.zeros((N, 6)),
        "release": (t >= RELEASE).astype(float),
        "giver_pad_points_G": np.array([[0.0, 0.02, 0.0], [0.0, -0.02, 0.0]]),
        "baton_mass": np.float64(MASS),
        "mu": np.float64(0.5),
        "gravity": np.float64(G),
    }


VERDICT = Verdict(
    outcome="kept",
    reason="by hand",
    metrics={"release_start_s": RELEASE, "last_giver_contact_s": LAST_GIVER, "max_slip_mm": 3.0},
)


@pytest.fixture
def figure():
    import matplotlib.pyplot as plt

    fig = handover_figure(hand_made_signals(), VERDICT, title="hand-made", abort_s=ABORT)
    yield fig
    plt.close(fig)


def lines_by_label(ax) -> dict:
    return {line.get_label(): line for line in ax.get_lines()}


def legend_texts(ax) -> list[str]:
    return [text.get_text() for text in ax.get_legend().get_texts()]


def test_the_legend_names_the_release_abort_and_last_contact_lines(figure):
    grips = figure.axes[0]
    texts = legend_texts(grips)
    assert "release starts (1.10 s)" in texts
    assert "taker aborts (1.25 s)" in texts and "last giver contact (1.50 s)" in texts
    release = lines_by_label(grips)["release starts (1.10 s)"]
    assert release.get_xdata()[0] == RELEASE  # a vertical line at the release time
    for ax in figure.axes:  # every panel draws it, at the same time
        assert RELEASE in [line.get_xdata()[0] for line in ax.get_lines() if len(line.get_xdata()) == 2]


def test_an_abort_gets_a_marker_on_the_taker_grip(figure):
    marker = lines_by_label(figure.axes[0])["taker aborts"]
    assert marker.get_marker() == "X"
    assert marker.get_xdata()[0] == ABORT and marker.get_ydata()[0] == 20.0  # the taker grip then
    assert "taker aborts" in legend_texts(figure.axes[0])


def test_no_abort_no_marker():
    import matplotlib.pyplot as plt

    fig = handover_figure(hand_made_signals(), VERDICT)
    try:
        assert not any("abort" in text for text in legend_texts(fig.axes[0]))
    finally:
        plt.close(fig)


def test_the_load_share_panel_shows_each_hand_s_share_of_the_weight(figure):
    shares = figure.axes[1]
    assert shares.get_ylabel() == "share of m g"
    lines = lines_by_label(shares)
    t = hand_made_signals()["t"]
    expected_giver = np.where(t < 1.0, 1.0, np.where(t < 1.5, 0.5, 0.0))  # by construction
    np.testing.assert_allclose(lines["giver's load share (plant)"].get_ydata(), expected_giver, atol=1e-12)
    np.testing.assert_allclose(
        lines["taker's load share (plant)"].get_ydata(), 1 - expected_giver, atol=1e-12
    )


def test_the_slip_panel_shows_the_3_mm_slide_and_the_yank_threshold(figure):
    slip_ax = figure.axes[2]
    assert slip_ax.get_ylabel() == "slip in the giver's fingers [mm]"
    lines = lines_by_label(slip_ax)
    slip = lines["baton centre in G, along x_G and z_G, while the giver holds"].get_ydata()
    t = hand_made_signals()["t"]
    held = (t < LAST_GIVER) & (t >= 0.1 - 1e-9)  # judged from settle_time = 0.1 s on
    # 3 mm down z_G between 0.5 s and 0.8 s, by construction; the y_G creep (compression) does not count
    np.testing.assert_allclose(slip[held], np.clip((t[held] - 0.5) / 0.3, 0, 1) * 3.0, atol=1e-9)
    assert np.isnan(slip[~held]).all()  # the giver no longer holds: no slip to speak of
    assert lines["yanked above this"].get_ydata()[0] == 2.0  # JudgeConfig.yank_slip_mm


def test_slip_is_measured_from_the_first_held_sample_after_settling():
    s = hand_made_signals()
    s["baton_position_W"][:, 0] += 0.01  # an offset of the whole baton along x_G changes nothing
    s["giver_in_contact"][:30] = False  # the giver first holds at 0.25 s
    slip = giver_slip_mm(s)
    assert np.isnan(slip[:30]).all() and slip[30] == 0.0
    assert slip[120] == pytest.approx(3.0)


def test_plot_handover_writes_the_png(tmp_path):
    path = plot_handover(hand_made_signals(), VERDICT, tmp_path / "handover.png", abort_s=ABORT)
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
