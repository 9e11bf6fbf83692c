"""gripmpc.outcome judges hand-built runs: each outcome class, each metric against a value computed by hand.

The builder makes a physically consistent run at 120 Hz: the gripper static at the origin of W (G = W unless
a test rotates it), the baton (B) hanging with its centre 7 cm below the grasp centre, the giver's pad points
at the real pad layout, the taker's grasp frame H 5 cm below the baton's centre, and contact flags and forces
per phase. Phases are given as sample indices so that expected times are exact multiples of dt.
"""

import dataclasses as dc
import json
import math
import subprocess
import sys

import numpy as np
import pytest

from gripmpc.outcome import (
    CONSTANT_SIGNALS,
    OUTCOMES,
    SAMPLED_SIGNALS,
    JudgeConfig,
    giver_load_share,
    judge,
    taker_load_share,
    validate_signals,
)

N, DT = 240, 1 / 120  # 2 s at the control rate
MASS, GRAVITY, MU = 0.8, 9.81, 0.5
WEIGHT = MASS * GRAVITY  # 7.848 N
BATON_W = np.array([0.0, 0.0, -0.07])  # [m] baton centre at rest (grasp centre G at the origin)
HAND_W = np.array([0.0, 0.0, -0.12])  # [m] the taker's H, 5 cm below the baton centre
PAD_X, PAD_Z = 0.007, 0.015  # [m] pad sphere grid (gripper.sdf)
PAD_Y = math.sqrt((0.02 + 0.002) ** 2 - PAD_X**2)  # [m] pad spheres touching a 20 mm baton (scene.py)
PADS_G = np.array([[x, y, z] for y in (PAD_Y, -PAD_Y) for x in (PAD_X, -PAD_X) for z in (PAD_Z, -PAD_Z)])
TOUCH, RELEASE, OFF = 60, 120, 144  # samples: taker touches, release fires, giver's last contact is OFF - 1
REST = 227  # first sample of the default 0.1 s rest window: t >= t[-1] - 0.1 (t[-1] = 239 dt)
SQUEEZE = 10.0  # [N] the giver's squeeze while it carries all the weight
ARM = BATON_W[2] - HAND_W[2]  # [m] from H up to the baton centre


def rot_x(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def rot_y(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def rot_z(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def make_signals(n: int = N, dt: float = DT) -> dict:
    """Every schema key for a static hold by the giver alone (it carries the whole weight)."""
    t = np.arange(n) * dt
    s = {
        "t": t,
        "baton_position_W": np.tile(BATON_W, (n, 1)),
        "baton_rotation_W": np.tile(np.eye(3), (n, 1, 1)),
        "baton_velocity_W": np.zeros((n, 3)),
        "gripper_position_W": np.zeros((n, 3)),
        "gripper_rotation_W": np.tile(np.eye(3), (n, 1, 1)),
        "taker_hand_position_W": np.tile(HAND_W, (n, 1)),
        "giver_in_contact": np.ones(n, bool),
        "taker_in_contact": np.zeros(n, bool),
        "giver_force_on_baton_W": np.tile([0.0, 0.0, WEIGHT], (n, 1)),
        "taker_force_on_baton_W": np.zeros((n, 3)),
        "giver_squeeze": np.full(n, SQUEEZE),
        "grip_command": np.full(n, SQUEEZE),
        "grip_applied": np.full(n, SQUEEZE),
        "taker_grip": np.zeros(n),
        "wrench_G": np.tile([0.0, 0.0, WEIGHT, 0.0, 0.0, 0.0], (n, 1)),
        "release": np.zeros(n),
        "giver_pad_points_G": PADS_G.copy(),
        "baton_mass": np.float64(MASS),
        "mu": np.float64(MU),
        "gravity": np.float64(GRAVITY),
    }
    assert set(s) == set(SAMPLED_SIGNALS) | set(CONSTANT_SIGNALS)  # the builder covers the schema
    return s


def hand_over(s: dict, touch: int = TOUCH, release: int | None = RELEASE, off: int | None = OFF) -> dict:
    """The taker touches from sample ``touch``; the release fires at ``release``; the giver's share of the
    weight falls linearly from 1 at ``release`` to 0 at ``off``, where its fingers leave the baton
    (``off=None``: the giver never lets go and keeps all the weight)."""
    k = np.arange(len(s["t"]))
    share = np.ones(len(k)) if off is None else np.clip((off - k) / (off - release), 0.0, 1.0)
    s["taker_in_contact"] = k >= touch
    s["taker_grip"] = np.where(k >= touch, 8.0, 0.0)
    s["giver_in_contact"] = np.ones(len(k), bool) if off is None else k < off
    s["release"] = np.zeros(len(k)) if release is None else (k >= release).astype(float)
    set_giver_share(s, share)
    return s


def set_giver_share(s: dict, share: np.ndarray) -> None:
    """The giver carries ``share`` (n,) of the weight, the taker the rest; squeeze and grip scale with it."""
    share = np.asarray(share, dtype=float)
    s["giver_force_on_baton_W"] = share[:, None] * [0.0, 0.0, WEIGHT]
    s["taker_force_on_baton_W"] = (1.0 - share)[:, None] * [0.0, 0.0, WEIGHT]
    s["giver_squeeze"] = SQUEEZE * share
    s["grip_command"] = s["grip_applied"] = SQUEEZE * share
    s["wrench_G"][:, :3] = np.einsum("nji,nj->ni", s["gripper_rotation_W"], s["giver_force_on_baton_W"])


def move_baton(s: dict, p_WB: np.ndarray, R_WB: np.ndarray | None = None) -> None:
    """Set the baton's pose; its velocity follows from the positions."""
    s["baton_position_W"] = p_WB
    if R_WB is not None:
        s["baton_rotation_W"] = R_WB
    s["baton_velocity_W"] = np.gradient(p_WB, s["t"], axis=0)


def turning(R_end: np.ndarray, start: int, stop: int, n: int = N) -> np.ndarray:
    """(n, 3, 3) rotations from I (before ``start``) to ``R_end`` (from ``stop`` on) about R_end's axis."""
    angle = math.acos(np.clip((np.trace(R_end) - 1) / 2, -1, 1))
    axis = np.array([R_end[2, 1] - R_end[1, 2], R_end[0, 2] - R_end[2, 0], R_end[1, 0] - R_end[0, 1]])
    K = np.cross(np.eye(3), axis / np.linalg.norm(axis))  # the cross-product matrix [axis]x
    return np.array(
        [np.eye(3) + math.sin(a) * K + (1 - math.cos(a)) * K @ K for a in angle * ramp(n, start, stop)]
    )


def ramp(n: int, start: int, stop: int) -> np.ndarray:
    """(n,) 0 before ``start``, 1 from ``stop`` on, linear in between."""
    return np.clip((np.arange(n) - start) / (stop - start), 0.0, 1.0)


def free_fall(s: dict, start: int, accel: float = GRAVITY) -> None:
    """From sample ``start`` the baton falls from rest with downward acceleration ``accel`` [m/s^2]."""
    t = s["t"]
    tau = np.maximum(t - t[start], 0.0)
    p = s["baton_position_W"].copy()
    p[:, 2] -= 0.5 * accel * tau**2
    move_baton(s, p)


# ---- runs, one per outcome class -------------------------------------------------------------------------


def clean_transfer() -> dict:
    """Taker touches at 0.5 s, the release fires at 1 s, the giver's fingers leave at 1.2 s; then the taker
    carries the baton 0.2 m away along +x_W, rigidly (no slip anywhere)."""
    s = hand_over(make_signals())
    carry = 0.2 * ramp(N, 170, 210)[:, None] * [1.0, 0.0, 0.0]
    s["taker_hand_position_W"] = HAND_W + carry
    move_baton(s, BATON_W + carry)
    return s


def kept_after_abort() -> dict:
    """The taker touches for 0.25 s and withdraws; the release never fires; the giver keeps the baton."""
    s = make_signals()
    k = np.arange(N)
    s["taker_in_contact"] = (k >= TOUCH) & (k <= 90)
    s["taker_grip"] = np.where(s["taker_in_contact"], 3.0, 0.0)
    return s


def free_fall_drop() -> dict:
    """The giver lets go at 1 s with no taker: the baton falls freely for the last second (4.9 m)."""
    s = make_signals()
    k = np.arange(N)
    s["release"] = (k >= 110).astype(float)
    s["giver_in_contact"] = k < RELEASE
    set_giver_share(s, (k < RELEASE).astype(float))
    free_fall(s, RELEASE)
    return s


CATCH = RELEASE + 25  # the baton has fallen g/2 (25 dt)^2 = 0.213 m when the taker catches it


def dip_and_catch() -> dict:
    """The giver lets go at 1 s; the baton falls 0.213 m; the taker's hand, waiting below, catches it and
    lifts it back to its starting height, where it rests in the taker's hand (clean at the last sample)."""
    s = free_fall_drop()
    k = np.arange(N)
    p = s["baton_position_W"].copy()
    low = p[CATCH, 2]
    p[CATCH:, 2] = low + (BATON_W[2] - low) * ramp(N, CATCH, CATCH + 36)[CATCH:]
    move_baton(s, p)
    s["taker_hand_position_W"] = np.where(k[:, None] >= CATCH, p + (HAND_W - BATON_W), [0.3, 0.0, low - 0.05])
    s["taker_in_contact"] = k >= CATCH
    s["taker_force_on_baton_W"] = np.where(k[:, None] >= CATCH, [0.0, 0.0, WEIGHT], 0.0)
    return s


def falls_out_in_rest_window() -> dict:
    """The giver lets go 14 samples before the end: the baton falls only 0.067 m (< 0.1 m) but touches
    neither hand in the rest window."""
    s = make_signals()
    k = np.arange(N)
    s["giver_in_contact"] = k < 226
    set_giver_share(s, (k < 226).astype(float))
    free_fall(s, 226)
    return s


def yank(drag: float = 0.003, R_WG: np.ndarray | None = None) -> dict:
    """A transfer in which the taker, while the giver still touches, drags the baton and its own hand ``drag``
    [m] along x_G (between samples 100 and 124); the giver then lets go as usual."""
    s = make_signals()
    if R_WG is not None:
        s["gripper_rotation_W"] = np.tile(R_WG, (N, 1, 1))
        s["wrench_G"][:, :3] = np.einsum("nji,nj->ni", s["gripper_rotation_W"], s["giver_force_on_baton_W"])
    hand_over(s)
    x_G = s["gripper_rotation_W"][0][:, 0]
    shift = drag * ramp(N, 100, 124)[:, None] * x_G
    move_baton(s, BATON_W + shift)
    s["taker_hand_position_W"] = HAND_W + shift
    return s


def pivot(R_end: np.ndarray) -> dict:
    """The giver holds alone; between samples 100 and 130 the baton turns about the grasp centre (the origin
    of G, which stays fixed) to ``R_end``, and stays there (a kept baton, apart from the slip)."""
    s = make_signals()
    R = turning(R_end, 100, 130)
    move_baton(s, R @ BATON_W, R)
    return s


def sink(slide: float = 0.012) -> dict:
    """A clean hand-over; then the baton slides ``slide`` [m] down through the taker's static hand (samples
    170-200) and rests."""
    s = hand_over(make_signals())
    move_baton(s, BATON_W - slide * ramp(N, 170, 200)[:, None] * [0.0, 0.0, 1.0])
    return s


def still_sliding(speed: float = 0.04) -> dict:
    """A clean hand-over; from sample 220 to the end the baton slides down the taker's hand at ``speed``
    [m/s] (6.3 mm at 0.04 m/s: below the sink threshold, but not at rest)."""
    s = hand_over(make_signals())
    t = s["t"]
    move_baton(s, BATON_W - speed * np.maximum(t - t[220], 0.0)[:, None] * [0.0, 0.0, 1.0])
    return s


def both_hold_on() -> dict:
    """The release fires but the giver never opens: both hands touch to the end, each carrying half."""
    s = hand_over(make_signals(), off=None)
    set_giver_share(s, np.where(np.arange(N) >= 100, 0.5, 1.0))
    return s


def looks_transferred_at_last_sample() -> dict:
    """The giver lets go 16 samples before the end into the taker's hand, whose friction carries only 0.6
    of the weight: the baton accelerates down at 0.4 g. The last sample reads taker touching, giver off, the
    taker carrying 0.6 m g, the centre only 0.035 m below its start: a last-sample judge sees a transfer."""
    s = make_signals()
    k = np.arange(N)
    s["giver_in_contact"] = k < 223
    s["taker_in_contact"] = k >= 223
    s["release"] = (k >= 215).astype(float)
    set_giver_share(s, np.where(k < 223, 1.0, 0.4))  # taker: 0.6 m g from 223 on
    s["giver_force_on_baton_W"][k >= 223] = 0.0
    free_fall(s, 223, accel=0.4 * GRAVITY)
    return s


RUNS = {
    "clean_transfer": (clean_transfer, "transferred"),
    "kept_after_abort": (kept_after_abort, "kept"),
    "free_fall_drop": (free_fall_drop, "dropped"),
    "dip_and_catch": (dip_and_catch, "dropped"),
    "falls_out_in_rest_window": (falls_out_in_rest_window, "dropped"),
    "yank": (yank, "yanked"),
    "pivot_about_x_G": (lambda: pivot(rot_x(0.1)), "yanked"),
    "sink": (sink, "sunk"),
    "still_sliding": (still_sliding, "sunk"),
    "both_hold_on": (both_hold_on, "stuck"),
}


@pytest.mark.parametrize("name", RUNS)
def test_each_constructed_run_gets_its_outcome(name):
    make, expected = RUNS[name]
    verdict = judge(make())
    assert verdict.outcome == expected, verdict.reason
    m = verdict.metrics
    assert m["outcome"] == expected
    assert m["transferred"] is (expected == "transferred")
    assert m["dropped"] is (expected == "dropped")
    json.dumps(m)  # JSON-ready
    assert set(RUNS[n][1] for n in RUNS) <= set(OUTCOMES)


def test_clean_transfer_metrics_by_hand():
    m = judge(clean_transfer()).metrics
    t = np.arange(N) * DT
    assert m["release_start_s"] == pytest.approx(t[RELEASE])
    assert m["first_taker_contact_s"] == pytest.approx(t[TOUCH])
    assert m["last_giver_contact_s"] == pytest.approx(t[OFF - 1])
    assert m["release_duration_ms"] == pytest.approx((OFF - 1 - RELEASE) * DT * 1e3)  # 191.7 ms
    assert m["transfer_time_ms"] == pytest.approx((OFF - 1 - TOUCH) * DT * 1e3)
    assert m["shared_hold_ms"] == pytest.approx((OFF - TOUCH) * DT * 1e3)  # samples 60..143, each dt
    assert m["giver_load_share_final"] == pytest.approx(0.0)
    assert m["taker_load_share_final"] == pytest.approx(1.0)
    # Carried 0.2 m away rigidly after the giver let go: no slip in either hand.
    assert m["max_slip_mm"] == pytest.approx(0.0, abs=1e-9)
    assert m["taker_slip_mm"] == pytest.approx(0.0, abs=1e-9)
    assert m["final_relative_speed"] == pytest.approx(0.0, abs=1e-9)
    assert m["final_baton_height_m"] == pytest.approx(BATON_W[2])
    assert m["lowest_baton_drop_m"] == pytest.approx(0.0, abs=1e-12)
    # Squeeze 10 share, floor share m g / (2 mu) = 7.848 share: the smallest margin is at the smallest
    # share above the 5 % load threshold, 2/24 (sample 142).
    assert m["min_no_slip_margin_n"] == pytest.approx((SQUEEZE - WEIGHT / (2 * MU)) * 2 / 24)
    assert m["baton_mass"] == MASS and m["mu"] == MU


def test_kept_after_abort_has_no_release_and_no_transfer():
    verdict = judge(kept_after_abort())
    m = verdict.metrics
    assert m["release_start_s"] is None and m["release_duration_ms"] is None
    assert m["transfer_time_ms"] is None  # the giver never let go
    assert m["taker_slip_mm"] is None  # the taker touched for 0.25 s, but never without the giver holding
    assert m["shared_hold_ms"] == pytest.approx(31 * DT * 1e3)  # samples 60..90
    assert m["giver_load_share_final"] == pytest.approx(1.0)
    assert "giver" in verdict.reason


def test_free_fall_drop_reports_the_fall():
    verdict = judge(free_fall_drop())
    fall = 0.5 * GRAVITY * ((N - 1 - RELEASE) * DT) ** 2  # 4.83 m by the last sample
    assert verdict.metrics["lowest_baton_drop_m"] == pytest.approx(fall)
    assert verdict.metrics["final_baton_height_m"] == pytest.approx(BATON_W[2] - fall)
    assert verdict.metrics["release_duration_ms"] == pytest.approx((RELEASE - 1 - 110) * DT * 1e3)
    assert "fell" in verdict.reason


def test_a_baton_caught_after_a_dip_is_dropped_though_it_ends_in_the_takers_hand_at_rest():
    """Must not pass by judging the last height: the baton ends at its starting height, at rest, in the
    taker's hand carrying all its weight."""
    verdict = judge(dip_and_catch())
    dip = 0.5 * GRAVITY * (25 * DT) ** 2
    assert verdict.metrics["lowest_baton_drop_m"] == pytest.approx(dip)  # 0.213 m
    assert verdict.metrics["final_baton_height_m"] == pytest.approx(BATON_W[2])
    assert verdict.metrics["taker_load_share_final"] == pytest.approx(1.0)
    assert verdict.outcome == "dropped"
    assert f"{dip:.3f}" in verdict.reason


def released_before_the_taker_touches(gap: int = 9, lift: float = 0.0) -> dict:
    """The giver's arm raises the baton by ``lift`` [m] over samples 60-100 (G moves with it); the giver lets
    go at sample 120 before the waiting taker's fingers have closed (neither hand touches the baton), the
    baton falls freely for ``gap`` samples, and the taker's fingers catch it and hold it at rest to the end,
    carrying all its weight."""
    s = make_signals()
    k = np.arange(N)
    raised = BATON_W + lift * ramp(N, 60, 100)[:, None] * [0.0, 0.0, 1.0]
    s["gripper_position_W"] = raised - BATON_W
    move_baton(s, raised)
    s["release"] = (k >= RELEASE - 5).astype(float)
    s["giver_in_contact"] = k < RELEASE
    set_giver_share(s, (k < RELEASE).astype(float))
    free_fall(s, RELEASE)
    p = s["baton_position_W"].copy()
    p[RELEASE + gap :, 2] = p[RELEASE + gap, 2]  # caught at the sample its fingers touch
    move_baton(s, p)
    s["taker_in_contact"] = k >= RELEASE + gap
    s["taker_grip"] = np.where(k >= RELEASE + gap, 20.0, 0.0)
    s["taker_force_on_baton_W"] = np.where(k[:, None] >= RELEASE + gap, [0.0, 0.0, WEIGHT], 0.0)
    s["taker_hand_position_W"] = np.where(k[:, None] >= RELEASE + gap, p, raised) + (HAND_W - BATON_W)
    return s


def test_a_baton_let_go_before_the_taker_touches_it_is_dropped_though_caught_within_drop_height():
    """Held by nobody for 9 samples, it falls g (9 dt)^2 / 2 = 27.6 mm, well within drop_height, and ends at
    rest in the taker's hand carrying all its weight: a judge of the height against the start, or of the end,
    sees a transfer."""
    verdict = judge(released_before_the_taker_touches())
    fall = 0.5 * GRAVITY * (9 * DT) ** 2  # from the last touching sample to the catch, by hand
    assert verdict.metrics["lowest_baton_drop_m"] == pytest.approx(fall) and fall < JudgeConfig().drop_height
    assert verdict.metrics["free_fall_mm"] == pytest.approx(fall * 1e3)
    assert verdict.outcome == "dropped", verdict.reason
    assert (
        verdict.reason == "baton fell 27.6 mm while it touched neither hand (> 10 mm), though it was caught"
    )


def test_a_free_fall_after_a_lift_is_dropped_though_it_ends_above_drop_height_below_the_start():
    """Raised 5 cm, then let go before the taker touches it: 15 samples of free fall (76.6 mm) leave it only
    26.6 mm below its starting height."""
    m = judge(released_before_the_taker_touches(gap=15, lift=0.05)).metrics
    fall = 0.5 * GRAVITY * (15 * DT) ** 2
    assert m["lowest_baton_drop_m"] == pytest.approx(fall - 0.05)
    assert m["free_fall_mm"] == pytest.approx(fall * 1e3)
    assert m["outcome"] == "dropped"


def test_falls_while_touching_neither_hand_add_up_and_a_chattering_contact_is_no_drop():
    """A free fall of 4 samples (5.45 mm) alone is no drop; two of them, the taker's fingers touching the
    baton for one sample between them, add up to 10.9 mm: dropped (a judge of each fall apart sees a
    transfer). Contacts that chatter off for single samples while the baton is held lose no height."""
    step = 0.5 * GRAVITY * (4 * DT) ** 2  # 5.45 mm
    once = released_before_the_taker_touches(gap=4)
    assert judge(once).metrics["free_fall_mm"] == pytest.approx(step * 1e3)
    assert judge(once).outcome == "transferred"
    s = released_before_the_taker_touches(gap=9)
    k = np.arange(N)
    z = s["baton_position_W"][:, 2].copy()
    fall = 0.5 * GRAVITY * (DT * np.arange(1, 5)) ** 2  # (4,) after 1..4 samples of free fall
    z[RELEASE : RELEASE + 4] = BATON_W[2] - fall
    z[RELEASE + 4] = BATON_W[2] - step  # the taker's fingers touch it here, for one sample
    z[RELEASE + 5 : RELEASE + 9] = BATON_W[2] - step - fall
    z[RELEASE + 9 :] = BATON_W[2] - 2 * step  # caught
    p = s["baton_position_W"].copy()
    p[:, 2] = z
    move_baton(s, p)
    s["taker_in_contact"] = (k == RELEASE + 4) | (k >= RELEASE + 9)
    s["taker_force_on_baton_W"] = np.where(s["taker_in_contact"][:, None], [0.0, 0.0, WEIGHT], 0.0)
    verdict = judge(s)
    assert verdict.metrics["free_fall_mm"] == pytest.approx(2 * step * 1e3)
    assert verdict.outcome == "dropped", verdict.reason
    assert judge(s, JudgeConfig(free_fall_mm=2 * step * 1e3)).outcome == "transferred"  # "more than"
    chatter = clean_transfer()
    chatter["taker_in_contact"][[180, 190, 200]] = False
    assert judge(chatter).metrics["free_fall_mm"] == 0.0
    assert judge(chatter).outcome == "transferred"


def test_a_baton_touching_neither_hand_at_the_end_is_dropped_before_it_fell_far():
    verdict = judge(falls_out_in_rest_window())
    assert verdict.metrics["lowest_baton_drop_m"] < 0.1
    assert verdict.outcome == "dropped"
    assert "neither hand" in verdict.reason


@pytest.mark.parametrize("R_WG", [None, rot_z(math.pi / 2)], ids=["G=W", "G turned 90 deg about z"])
def test_yank_slip_is_the_drag_through_the_givers_fingers(R_WG):
    verdict = judge(yank(0.003, R_WG))
    assert verdict.metrics["max_slip_mm"] == pytest.approx(3.0)
    assert verdict.metrics["taker_slip_mm"] == pytest.approx(0.0, abs=1e-9)  # the hand moved with it
    assert verdict.outcome == "yanked"
    assert "3.0 mm" in verdict.reason


def test_a_drag_just_below_the_threshold_is_a_transfer():
    verdict = judge(yank(0.0015))
    assert verdict.metrics["max_slip_mm"] == pytest.approx(1.5)
    assert verdict.outcome == "transferred"


def test_slip_through_fingers_that_barely_squeeze_is_not_a_yank_unless_the_config_counts_it():
    """A 3 mm drag while the giver's opening fingers still touch with 0.2 N (< 0.5 N, the default
    slip_min_squeeze) is a brush, not a yank: the run is a transfer; counting any contact makes it a yank, and
    the same drag at 0.6 N is a yank by default."""
    s = yank(0.003)
    s["giver_squeeze"][100:OFF] = 0.2
    verdict = judge(s)
    assert verdict.metrics["max_slip_mm"] == pytest.approx(0.0, abs=1e-9)  # squeezed only while still
    assert verdict.outcome == "transferred"
    assert judge(s, JudgeConfig(slip_min_squeeze=0.0)).outcome == "yanked"
    s["giver_squeeze"][100:OFF] = 0.6
    assert judge(s).outcome == "yanked"


@pytest.mark.parametrize("signal", ["grip_command", "grip_applied"])
def test_a_drag_while_the_giver_commands_or_applies_no_grip_is_the_release_not_a_yank(signal):
    """The same 3 mm drag while a pad reads 10 N, but the giver already commands 0.2 N (< 0.5 N: its fingers
    are opening, the actuator lags) or its fingers apply 0.2 N (the taker presses the baton into an open
    finger): no drag by the giver, a transfer. With 0.6 N commanded and applied it is a drag through a grip
    the giver means to keep: a yank. (The two signals get arrays of their own: hand_over shares one.)"""
    s = yank(0.003)
    s["grip_command"], s["grip_applied"] = s["grip_command"].copy(), s["grip_applied"].copy()
    s["giver_squeeze"][100:OFF] = SQUEEZE
    s["grip_command"][100:OFF] = s["grip_applied"][100:OFF] = 0.6
    s[signal][100:OFF] = 0.2
    verdict = judge(s)
    assert verdict.metrics["max_slip_mm"] == pytest.approx(0.0, abs=1e-9)
    assert verdict.outcome == "transferred"
    s[signal][100:OFF] = 0.6
    verdict = judge(s)
    assert verdict.metrics["max_slip_mm"] == pytest.approx(3.0)
    assert verdict.outcome == "yanked"


def test_motion_along_the_squeeze_axis_is_compression_not_slip():
    """3 mm along y_G (here the gripper is turned so that y_G = -x_W) is not slip; along x_G it would be."""
    s = yank(0.0, rot_z(math.pi / 2))
    shift = 0.003 * ramp(N, 100, 124)[:, None] * rot_z(math.pi / 2)[:, 1]
    move_baton(s, BATON_W + shift)
    s["taker_hand_position_W"] = HAND_W + shift
    verdict = judge(s)
    assert verdict.metrics["max_slip_mm"] == pytest.approx(0.0, abs=1e-9)
    assert verdict.outcome == "transferred"


def test_pivot_about_x_G_slips_at_the_pads_though_the_grasp_centre_stays():
    """Rotation 0.1 rad about x_G through G: pad (x, y, z) moves along z_G by y sin(a) + z (cos(a) - 1); the
    worst pads (y, z) = (±PAD_Y, ∓PAD_Z) move PAD_Y sin(a) + PAD_Z (1 - cos(a)) = 2.157 mm. The material
    point at G does not move at all, and the baton's centre only 0.35 mm along z."""
    a = 0.1
    verdict = judge(pivot(rot_x(a)))
    expected = (PAD_Y * math.sin(a) + PAD_Z * (1 - math.cos(a))) * 1e3
    assert verdict.metrics["max_slip_mm"] == pytest.approx(expected)
    assert verdict.outcome == "yanked"


def test_pivot_about_the_squeeze_axis_slips_by_the_chord_of_the_pad_radius():
    """Rotation a about y_G through G moves each pad point by the chord 2 sin(a/2) sqrt(x^2 + z^2) in x-z:
    1.65 mm for 0.1 rad (below 2 mm: kept); 3.30 mm for 0.2 rad (yanked)."""
    radius = math.hypot(PAD_X, PAD_Z)
    for a, outcome in ((0.1, "kept"), (0.2, "yanked")):
        verdict = judge(pivot(rot_y(a)))
        assert verdict.metrics["max_slip_mm"] == pytest.approx(2 * math.sin(a / 2) * radius * 1e3)
        assert verdict.outcome == outcome, verdict.reason


def test_giver_slip_reference_is_taken_after_the_initial_settling():
    """The baton settles 1.5 mm down in the giver's fingers in the first 0.05 s and slides 1.5 mm later: the
    slip is 1.5 mm (kept), not 3 mm (which would be a yank)."""
    s = make_signals()
    move_baton(s, BATON_W - 0.0015 * (ramp(N, 0, 6) + ramp(N, 90, 100))[:, None] * [0.0, 0.0, 1.0])
    verdict = judge(s)
    assert verdict.metrics["max_slip_mm"] == pytest.approx(1.5)
    assert verdict.outcome == "kept"


def test_taker_slip_reference_is_taken_once_its_contact_has_settled():
    """The taker's hand settles 1.5 mm up the baton within 0.05 s of its first contact; after the giver has
    let go, the baton slides 1.5 mm down the hand: the taker's slip is 1.5 mm, not 3 mm."""
    s = hand_over(make_signals())
    s["taker_hand_position_W"] = HAND_W + 0.0015 * ramp(N, TOUCH, TOUCH + 6)[:, None] * [0.0, 0.0, 1.0]
    move_baton(s, BATON_W - 0.0015 * ramp(N, 170, 180)[:, None] * [0.0, 0.0, 1.0])
    verdict = judge(s)
    assert verdict.metrics["taker_slip_mm"] == pytest.approx(1.5)
    assert verdict.metrics["max_slip_mm"] == pytest.approx(0.0, abs=1e-9)
    assert verdict.outcome == "transferred"


def test_sink_slip_is_the_slide_in_the_takers_hand():
    verdict = judge(sink(0.012))
    assert verdict.metrics["taker_slip_mm"] == pytest.approx(12.0)
    assert verdict.metrics["max_slip_mm"] == pytest.approx(0.0, abs=1e-9)  # the giver had let go
    assert verdict.outcome == "sunk"
    assert "12.0 mm" in verdict.reason


def test_a_slide_below_the_sink_threshold_that_has_stopped_is_a_transfer():
    verdict = judge(sink(0.008))
    assert verdict.metrics["taker_slip_mm"] == pytest.approx(8.0)
    assert verdict.outcome == "transferred"


@pytest.mark.parametrize(
    ("R_end", "expected"),
    [
        (rot_z(0.1), 0.0),  # about the baton's own axis, which passes through H: the point at H stays
        (rot_x(0.1), ARM * (1 - math.cos(0.1))),  # swings ARM sin(a) along y_W (dropped), rises along z
        (rot_y(0.1), ARM * math.hypot(math.sin(0.1), 1 - math.cos(0.1))),  # 4.99 mm along x, 0.25 mm along z
    ],
    ids=["about z", "about x", "about y"],
)
def test_taker_slip_includes_rotation_about_the_baton_centre(R_end, expected):
    """The baton turns 0.1 rad about its own centre (which stays) in the taker's hand: the material point that
    sat at H, ARM = 5 cm below the centre, moves with the rotation."""
    s = hand_over(make_signals())
    move_baton(s, np.tile(BATON_W, (N, 1)), turning(R_end, 170, 200))
    assert judge(s).metrics["taker_slip_mm"] == pytest.approx(expected * 1e3, abs=1e-9)


def test_a_baton_still_sliding_in_the_takers_hand_is_not_transferred():
    verdict = judge(still_sliding(0.04))
    m = verdict.metrics
    assert m["taker_slip_mm"] == pytest.approx(0.04 * (N - 1 - 220) * DT * 1e3)  # 6.3 mm < 10 mm
    assert m["final_relative_speed"] == pytest.approx(0.04)
    assert verdict.outcome == "sunk"
    assert "0.040 m/s" in verdict.reason


def test_a_baton_still_moving_in_the_givers_hand_is_not_kept():
    s = make_signals()
    t = s["t"]
    move_baton(s, BATON_W - 0.02 * np.maximum(t - t[233], 0.0)[:, None] * [0.0, 0.0, 1.0])  # 1 mm
    verdict = judge(s)
    assert verdict.metrics["max_slip_mm"] == pytest.approx(1.0)
    assert verdict.metrics["final_relative_speed"] == pytest.approx(0.02)
    assert verdict.outcome == "stuck"
    assert verdict.reason.startswith("fallback")


def test_both_hands_holding_on_is_stuck_and_says_it_is_the_fallback():
    verdict = judge(both_hold_on())
    assert verdict.metrics["release_duration_ms"] is None  # the giver never let go
    assert verdict.metrics["transfer_time_ms"] is None
    assert verdict.metrics["giver_load_share_final"] == pytest.approx(0.5)
    assert verdict.reason.startswith("fallback") and "both hands" in verdict.reason


def test_a_lone_holder_that_does_not_carry_the_weight_is_stuck():
    s = hand_over(make_signals())
    s["taker_force_on_baton_W"][REST:] = [0.0, 0.0, 0.3 * WEIGHT]
    verdict = judge(s)
    assert verdict.metrics["taker_load_share_final"] == pytest.approx(0.3)
    assert verdict.outcome == "stuck"
    assert "30%" in verdict.reason


def test_a_run_that_looks_transferred_at_the_last_sample_but_is_still_falling_is_not_transferred():
    s = looks_transferred_at_last_sample()
    # What a last-sample judge sees: taker touching, giver off, taker carrying >= half, no 0.1 m drop.
    assert s["taker_in_contact"][-1] and not s["giver_in_contact"][-1]
    assert s["taker_force_on_baton_W"][-1, 2] >= 0.5 * WEIGHT
    assert BATON_W[2] - s["baton_position_W"][:, 2].min() < 0.1
    verdict = judge(s)
    assert verdict.outcome in ("dropped", "sunk"), verdict.reason


# ---- metrics -------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("R_WG", "F_W", "mu", "expected"),
    [
        (np.eye(3), [0.0, 0.0, WEIGHT], 0.5, 5.0 - WEIGHT),  # floor 7.848 / (2 * 0.5)
        (np.eye(3), [0.0, 0.0, WEIGHT], 0.8, 5.0 - WEIGHT / 1.6),  # floor 4.905
        # G turned 90 deg about z: x_W = -y_G, so a 2 N push along x_W presses into a jaw (no friction);
        # read in W instead of G it would add to the floor: sqrt(2^2 + 7.848^2) / 1 = 8.10.
        (rot_z(math.pi / 2), [2.0, 0.0, WEIGHT], 0.5, 5.0 - WEIGHT),
        (np.eye(3), [0.0, 3.0, WEIGHT], 0.5, 5.0 - WEIGHT),  # the y_G part is carried by the jaws
    ],
)
def test_no_slip_margin_from_the_plants_squeeze_and_force_in_G(R_WG, F_W, mu, expected):
    s = make_signals()
    s["gripper_rotation_W"] = np.tile(R_WG, (N, 1, 1))
    s["giver_force_on_baton_W"] = np.tile(F_W, (N, 1))
    s["giver_squeeze"] = np.full(N, 5.0)
    s["grip_applied"] = np.full(N, 50.0)  # the actuator's model says otherwise: must not be used
    s["mu"] = np.float64(mu)
    assert judge(s).metrics["min_no_slip_margin_n"] == pytest.approx(expected)


def test_no_slip_margin_counts_only_samples_where_the_giver_carries_load():
    s = hand_over(make_signals())
    s["giver_squeeze"][OFF:] = 0.0  # off the baton, no force: no margin there
    s["giver_force_on_baton_W"][:] = [0.0, 0.0, 0.04 * WEIGHT]  # below 5 % of the weight everywhere
    s["giver_force_on_baton_W"][50] = [0.0, 0.0, 0.06 * WEIGHT]
    s["giver_squeeze"][50] = 0.1
    assert judge(s).metrics["min_no_slip_margin_n"] == pytest.approx(0.1 - 0.06 * WEIGHT)
    s["giver_force_on_baton_W"][50] = [0.0, 0.0, 0.04 * WEIGHT]
    assert judge(s).metrics["min_no_slip_margin_n"] is None


@pytest.mark.parametrize(
    ("F_taker", "expected"),
    [
        ([3.0, 4.0, WEIGHT + 12.0], 13.0),  # horizontal (3, 4) and 12 N lifted beyond the weight
        ([1.0, 0.0, 0.5 * WEIGHT], 1.0),  # carrying only half the weight adds nothing
    ],
)
def test_taker_pull_peak_is_the_tug_beyond_the_weight_while_both_touch(F_taker, expected):
    s = hand_over(make_signals())
    tug = slice(95, 106)  # 11 samples, longer than the 25 ms smoothing window
    s["taker_force_on_baton_W"][tug] = F_taker
    s["giver_force_on_baton_W"][tug] = np.array([0.0, 0.0, WEIGHT]) - F_taker  # static: forces sum to m g
    s["taker_force_on_baton_W"][195:206] = [0.0, 0.0, WEIGHT + 50.0]  # the taker alone lifts: not a tug
    assert judge(s).metrics["taker_pull_peak_n"] == pytest.approx(expected)


def test_a_one_sample_impact_is_not_a_tug():
    """A 9 N horizontal force on one sample (a finger's impact as it closes) counts as the mean over the
    three samples of the 25 ms window at 120 Hz: 3 N; held for the whole window it is the full 9 N."""
    s = hand_over(make_signals())
    assert round(JudgeConfig().filter_window * 120) == 3
    s["taker_force_on_baton_W"][100] = [9.0, 0.0, 0.0]
    assert judge(s).metrics["taker_pull_peak_n"] == pytest.approx(3.0)
    s["taker_force_on_baton_W"][99:102] = [9.0, 0.0, 0.0]
    assert judge(s).metrics["taker_pull_peak_n"] == pytest.approx(9.0)


def test_taker_pull_peak_is_none_without_a_shared_hold():
    assert judge(free_fall_drop()).metrics["taker_pull_peak_n"] is None


def test_accel_and_jerk_peaks_of_an_analytic_velocity():
    """v = A sin(w t) along x_W: peaks A w and A w^2 within 2 %, up to the run's ends (0 to 2 s)."""
    A, w = 0.2, 2 * math.pi * 0.8
    s = make_signals()
    t = s["t"]
    s["baton_velocity_W"] = np.c_[A * np.sin(w * t), np.zeros(N), np.zeros(N)]
    s["baton_position_W"] = BATON_W + np.c_[A / w * (1 - np.cos(w * t)), np.zeros(N), np.zeros(N)]
    s["giver_pad_points_G"] = PADS_G  # the gripper moves along: keep the grasp, judge only the peaks
    s["gripper_position_W"] = s["baton_position_W"] - BATON_W
    m = judge(s).metrics
    assert m["baton_accel_peak"] == pytest.approx(A * w, rel=0.02)
    assert m["baton_jerk_peak"] == pytest.approx(A * w**2, rel=0.02)
    assert m["max_slip_mm"] == pytest.approx(0.0, abs=1e-9)


def test_accel_peak_ignores_the_initial_settling():
    s = make_signals()
    s["baton_velocity_W"][:6] = [0.0, 0.0, -0.05]  # a 5 cm/s settle in the first 0.05 s
    assert judge(s).metrics["baton_accel_peak"] == pytest.approx(0.0, abs=1e-12)
    s["baton_velocity_W"][:6] = 0.0
    s["baton_velocity_W"][100:106] = [0.0, 0.0, -0.05]
    assert judge(s).metrics["baton_accel_peak"] > 1.0


def test_load_shares_from_the_plant_forces():
    s = hand_over(make_signals())
    share = np.linspace(0.4, 0.8, N - REST)  # mean 0.6 over the rest window, 0.8 at the last sample
    s["taker_force_on_baton_W"][REST:] = share[:, None] * [0.0, 0.0, WEIGHT]
    s["giver_force_on_baton_W"][:RELEASE] = [0.0, 0.0, 0.25 * WEIGHT]
    np.testing.assert_allclose(taker_load_share(s)[REST:], share)
    np.testing.assert_allclose(giver_load_share(s)[:RELEASE], 0.25)
    m = judge(s).metrics
    assert m["taker_load_share_final"] == pytest.approx(0.6)
    assert m["giver_load_share_final"] == pytest.approx(0.0)


# ---- input -------------------------------------------------------------------------------------------


def _without(key):
    def change(s):
        del s[key]

    return change


def _set(key, value):
    def change(s):
        s[key] = value(s) if callable(value) else value

    return change


def _nan_at(key, index):
    def change(s):
        s[key] = s[key].astype(float)
        s[key][index] = np.nan

    return change


@pytest.mark.parametrize(
    ("change", "key", "what"),
    [
        (_without("taker_grip"), "taker_grip", "missing"),
        (
            _set("baton_rotation_W", lambda s: s["baton_rotation_W"].reshape(N, 9)),
            "baton_rotation_W",
            "shape",
        ),
        (_set("giver_squeeze", lambda s: s["giver_squeeze"][:-1]), "giver_squeeze", "samples"),
        (_nan_at("baton_position_W", (7, 2)), "baton_position_W", "NaN"),
        (_set("t", lambda s: np.r_[s["t"][:10], s["t"][9], s["t"][11:]]), "t", "increase strictly"),
        (_set("baton_mass", np.float64(0.0)), "baton_mass", "> 0"),
        (_set("giver_pad_points_G", np.zeros((4, 2))), "giver_pad_points_G", "shape"),
        (_set("taker_in_contact", lambda s: np.full(N, 0.5)), "taker_in_contact", "0/1"),
        (_set("gripper_rotation_W", lambda s: 2 * s["gripper_rotation_W"]), "gripper_rotation_W", "rotation"),
        (_set("wrench_G", lambda s: np.full((N, 6), np.inf)), "wrench_G", "inf"),
    ],
)
def test_bad_signals_raise_naming_the_key(change, key, what):
    s = make_signals()
    change(s)
    with pytest.raises(ValueError, match=key) as error:
        validate_signals(s)
    assert what in str(error.value)
    with pytest.raises(ValueError, match=key):
        judge(s)


def test_nan_is_allowed_in_the_wrist_wrench_only():
    s = clean_transfer()
    s["wrench_G"][50:60] = np.nan  # dropped sensor samples
    validate_signals(s)
    assert judge(s).outcome == "transferred"


def test_judge_reads_a_saved_signals_npz(tmp_path):
    s = sink(0.012)
    np.savez(tmp_path / "signals.npz", **s)
    with np.load(tmp_path / "signals.npz") as loaded:
        verdict = judge(loaded)
    assert verdict == judge(s)
    assert verdict.outcome == "sunk"


def test_bad_config_raises_naming_the_field():
    with pytest.raises(ValueError, match="rest_window"):
        judge(clean_transfer(), JudgeConfig(rest_window=0.0))
    with pytest.raises(ValueError, match="yank_slip_mm"):
        judge(clean_transfer(), JudgeConfig(yank_slip_mm=-1.0))


def test_thresholds_come_from_the_config():
    assert judge(yank(0.003), JudgeConfig(yank_slip_mm=4.0)).outcome == "transferred"
    assert judge(sink(0.012), JudgeConfig(sink_slip_mm=15.0)).outcome == "transferred"
    caught = dip_and_catch()  # fell 0.213 m touching neither hand
    assert judge(caught, JudgeConfig(drop_height=0.3, free_fall_mm=300.0)).outcome == "transferred"
    assert judge(caught, JudgeConfig(drop_height=0.3)).outcome == "dropped"


def test_import_loads_neither_drake_nor_torch():
    code = "import sys, gripmpc.outcome; print([m for m in ('pydrake', 'torch') if m in sys.modules])"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


# ---- boundaries, reasons and windows, each against values by hand ---------------------------------------


def test_each_threshold_is_exclusive_a_metric_equal_to_it_does_not_trip_it():
    """ "More than" in the module docstring: a threshold set to exactly the run's metric does not trip, the
    next float below it does (drop, yank, sink, rest speed; carry_fraction is "at least")."""
    s = dip_and_catch()
    z = s["baton_position_W"][:, 2]
    drop = float(z[0] - z.min())  # 0.213 m, the metric by hand
    free = JudgeConfig(free_fall_mm=1e3)  # the free fall (also 213 mm) judged apart, below
    assert judge(s, dc.replace(free, drop_height=drop)).outcome == "transferred"
    assert judge(s, dc.replace(free, drop_height=np.nextafter(drop, 0.0))).outcome == "dropped"
    fall_mm = judge(s).metrics["free_fall_mm"]
    assert fall_mm == pytest.approx(drop * 1e3)  # it fell from the giver's last touch to the catch
    assert judge(s, JudgeConfig(drop_height=1.0, free_fall_mm=fall_mm)).outcome == "transferred"
    assert (
        judge(s, JudgeConfig(drop_height=1.0, free_fall_mm=np.nextafter(fall_mm, 0.0))).outcome == "dropped"
    )
    for run, field, metric, tripped in (
        (yank(0.003), "yank_slip_mm", "max_slip_mm", "yanked"),
        (sink(0.012), "sink_slip_mm", "taker_slip_mm", "sunk"),
        (still_sliding(0.04), "rest_speed", "final_relative_speed", "sunk"),
    ):
        value = judge(run).metrics[metric]
        assert judge(run, JudgeConfig(**{field: value})).outcome == "transferred", field
        assert judge(run, JudgeConfig(**{field: np.nextafter(value, 0.0)})).outcome == tripped, field
    assert judge(clean_transfer(), JudgeConfig(carry_fraction=1.0)).outcome == "transferred"  # share 1.0


def test_reasons_word_for_word():
    assert judge(falls_out_in_rest_window()).reason == "in the last 0.1 s the baton touches neither hand"
    s = hand_over(make_signals())
    s["taker_force_on_baton_W"][REST:] = [0.0, 0.0, 0.3 * WEIGHT]
    assert judge(s).reason == (
        "fallback: in the last 0.1 s the taker alone touches the baton but carries 30% of its weight (< 50%)"
    )
    s = make_signals()
    t = s["t"]
    move_baton(s, BATON_W - 0.02 * np.maximum(t - t[233], 0.0)[:, None] * [0.0, 0.0, 1.0])
    assert judge(s).reason == (
        "fallback: in the last 0.1 s the giver alone holds the baton but it still moves at 0.020 m/s "
        "relative to the hand (> 0.01 m/s)"
    )
    assert judge(make_signals()).reason == (
        "in the last 0.1 s the giver alone holds the baton, carries 100% of its weight (>= 50%), at rest "
        "(0.0000 m/s <= 0.01 m/s)"
    )
    s = make_signals()
    s["giver_in_contact"][230] = False  # one sample without contact in the rest window
    verdict = judge(s)
    assert verdict.outcome == "stuck"
    assert verdict.reason == (
        "fallback: in the last 0.1 s the hands' contacts with the baton come and go (no single holder)"
    )


def test_giver_slip_reference_is_the_sample_at_exactly_settle_time():
    """The baton slips 1 mm down between samples 12 (t = 0.1 s = settle_time: the reference) and 13."""
    s = make_signals()
    move_baton(s, BATON_W - 0.001 * ramp(N, 12, 13)[:, None] * [0.0, 0.0, 1.0])
    assert judge(s).metrics["max_slip_mm"] == pytest.approx(1.0)


def test_giver_slip_counts_a_squeeze_of_exactly_slip_min_squeeze():
    s = yank(0.003)
    s["giver_squeeze"][100:OFF] = 0.5  # = slip_min_squeeze: still a grip that drags
    assert judge(s).metrics["max_slip_mm"] == pytest.approx(3.0)


def test_giver_slip_counts_a_grip_command_of_exactly_slip_min_squeeze():
    """The giver commands exactly slip_min_squeeze (0.5 N) while the baton is dragged 3 mm: still a grip it
    means to keep, so the drag counts (a command below it is the fingers opening, tested above)."""
    s = yank(0.003)
    s["grip_command"][100:OFF] = 0.5
    verdict = judge(s)
    assert verdict.metrics["max_slip_mm"] == pytest.approx(3.0)
    assert verdict.outcome == "yanked"


def test_giver_slip_of_a_single_squeezed_sample_and_of_none():
    """Squeezed at sample 12 (the reference) and never after: no later sample, slip 0. Never squeezed from
    settle_time on: None."""
    s = make_signals()
    s["giver_squeeze"][13:] = 0.1
    move_baton(s, BATON_W - 0.003 * ramp(N, 20, 30)[:, None] * [0.0, 0.0, 1.0])
    assert judge(s).metrics["max_slip_mm"] == pytest.approx(0.0, abs=1e-9)
    s["giver_squeeze"][12] = 0.1
    assert judge(s).metrics["max_slip_mm"] is None


def taker_holds_from_the_start() -> dict:
    """The taker holds the baton alone for the whole run (the giver never touches it)."""
    s = make_signals()
    s["giver_in_contact"][:] = False
    s["taker_in_contact"][:] = True
    set_giver_share(s, np.zeros(N))
    return s


def test_taker_slip_reference_settles_from_the_first_sample_of_a_run_that_starts_at_once():
    """Contact from sample 0: the reference is sample 12 (settle_time after it); a 1 mm slide 12 -> 13."""
    s = taker_holds_from_the_start()
    move_baton(s, BATON_W - 0.001 * ramp(N, 12, 13)[:, None] * [0.0, 0.0, 1.0])
    assert judge(s).metrics["taker_slip_mm"] == pytest.approx(1.0)
    s["giver_squeeze"][:] = 0.5  # the giver squeezes exactly slip_min_squeeze: it still holds, no sinking
    assert judge(s).metrics["taker_slip_mm"] is None


def test_taker_slip_reference_settles_after_the_start_of_the_current_contact_run():
    """The taker touches 60-100, lets go, touches again from 140; the giver lets go at 144. The new contact
    settles 1.5 mm (144-150), the baton slides 1.5 mm later (170-180): the slip is 1.5 mm, measured from
    sample 152 (140 + settle_time), not 3 mm from the first sample without the giver."""
    s = hand_over(make_signals())
    k = np.arange(N)
    s["taker_in_contact"] = ((k >= TOUCH) & (k <= 100)) | (k >= 140)
    s["giver_squeeze"] = np.where(k < OFF, SQUEEZE, 0.0)
    down = (ramp(N, 144, 150) + ramp(N, 170, 180))[:, None] * [0.0, 0.0, 1.0]
    move_baton(s, BATON_W - 0.0015 * down)
    assert judge(s).metrics["taker_slip_mm"] == pytest.approx(1.5)


def test_no_slip_margin_load_threshold_is_exclusive_and_before_release_by_hand():
    s = make_signals()
    s["giver_force_on_baton_W"][:] = [0.0, 0.0, 0.05 * MASS * GRAVITY]  # exactly load_fraction m g
    assert judge(s).metrics["min_no_slip_margin_n"] is None  # "carries load" is ">"
    s = hand_over(make_signals())
    s["giver_force_on_baton_W"][30] = 0.0  # no load, no squeeze before release: not a sample of the margin
    s["giver_squeeze"][30] = 0.0
    s["release"] = 0.5 * s["release"]  # 0.5 reads as set: those samples are after the release started
    m = judge(s).metrics
    assert m["min_no_slip_margin_before_release_n"] == pytest.approx(SQUEEZE - WEIGHT / (2 * MU))  # 2.152 N
    assert m["min_no_slip_margin_n"] == pytest.approx((SQUEEZE - WEIGHT / (2 * MU)) * 2 / 24)


def test_speed_at_rest_is_taken_at_the_givers_pads():
    """The baton turns about y_W through its centre at 0.13 rad/s in the rest window: the centre stays, the
    point at G's origin (7 cm above) moves at 0.07 w, the worst pad point (x = 7 mm, z = 7 cm + 15 mm above
    the centre) at w sqrt(0.007^2 + 0.085^2)."""
    w = 0.13
    s = make_signals()
    t = s["t"]
    angle = w * np.maximum(t - t[200], 0.0)
    R = np.array([rot_y(a) for a in angle])
    move_baton(s, np.tile(BATON_W, (N, 1)), R)  # the centre stays, the baton turns about it
    expected = w * math.hypot(PAD_X, PAD_Z - BATON_W[2])
    assert judge(s).metrics["final_relative_speed"] == pytest.approx(expected, rel=1e-3)


def test_speed_at_rest_is_taken_at_h_at_the_start_of_the_rest_window():
    """The taker's hand comes from 0.3 m away before it touches; the baton then spins about its own
    vertical axis (through its centre and H) at 1 rad/s: the centre and the point at H stay, so the baton
    is at rest relative to H (the point that was at H at sample 0 would move at 0.3 m/s, the one at the
    withdrawn gripper's G at 0.2 m/s)."""
    s = hand_over(make_signals())
    t = s["t"]
    s["taker_hand_position_W"] = np.where(t[:, None] < t[TOUCH], HAND_W + [0.3, 0.0, 0.0], HAND_W)
    move_baton(s, np.tile(BATON_W, (N, 1)), np.array([rot_z(a) for a in np.maximum(t - t[200], 0.0)]))
    s["gripper_position_W"][OFF + 10 :] = [-0.2, 0.0, 0.0]  # the giver withdraws: G is off the spin axis
    verdict = judge(s)
    assert verdict.metrics["final_relative_speed"] == pytest.approx(0.0, abs=1e-9)
    assert verdict.outcome == "transferred"


def peaks_by_hand(v: np.ndarray, half: int, judged: np.ndarray) -> tuple[float, float]:
    """Brute force of the accel/jerk peaks: a centred mean over 2 half + 1 samples shrunk at the ends, central
    differences at dt (one-sided at the ends), peaks of the norms over the sample indices ``judged``."""

    def smooth(x):
        n = len(x)
        return np.array(
            [x[i - w : i + w + 1].mean(axis=0) for i in range(n) for w in [min(half, i, n - 1 - i)]]
        )

    def diff(x):
        d = np.empty_like(x)
        d[1:-1] = (x[2:] - x[:-2]) / (2 * DT)
        d[0], d[-1] = (x[1] - x[0]) / DT, (x[-1] - x[-2]) / DT
        return d

    accel = diff(smooth(v))
    jerk = diff(smooth(accel))
    return float(np.linalg.norm(accel[judged], axis=1).max()), float(
        np.linalg.norm(jerk[judged], axis=1).max()
    )


def bumps(*spec: tuple[int, float]) -> np.ndarray:
    """(N, 3) velocity zero but for v_z = h at the given samples (b, h): smoothed over 3 samples, a bump at
    b reads |a| = h / (6 dt) = 20 h at samples b ± 1 and b ± 2, nothing further away."""
    v = np.zeros((N, 3))
    for b, h in spec:
        v[b, 2] = h
    return v


def test_accel_peak_starts_at_exactly_settle_time():
    """1 m/s down for the first 0.1 s (samples 0-11), then still: at sample 12 (t = settle_time, judged)
    a = (0 - 2/3) / (2 dt) = -40 m/s^2, at 13 only -20. No smoothing: (0 - 1) / (2 dt) = -60 at 12."""
    s = make_signals()
    s["baton_velocity_W"][:12] = [0.0, 0.0, -1.0]
    m = judge(s).metrics
    assert m["baton_accel_peak"] == pytest.approx(40.0)
    assert (m["baton_accel_peak"], m["baton_jerk_peak"]) == pytest.approx(
        peaks_by_hand(s["baton_velocity_W"], 1, np.arange(12, N))
    )
    assert judge(s, JudgeConfig(filter_window=0.0)).metrics["baton_accel_peak"] == pytest.approx(60.0)
    m = judge(s, JudgeConfig(filter_window=0.05)).metrics  # 6 samples: 7, half 3
    assert (m["baton_accel_peak"], m["baton_jerk_peak"]) == pytest.approx(
        peaks_by_hand(s["baton_velocity_W"], 3, np.arange(12, N))
    )


def test_accel_peak_at_the_last_sample_is_smoothed_symmetrically():
    """v_z = 1 at the last sample only: smoothed, the last sample keeps 1 (no room), the one before reads 1/3;
    a at the last sample = (1 - 1/3) / dt = 80 m/s^2."""
    s = make_signals()
    s["baton_velocity_W"][-1] = [0.0, 0.0, 1.0]
    m = judge(s).metrics
    assert m["baton_accel_peak"] == pytest.approx(80.0)
    assert m["baton_jerk_peak"] == pytest.approx(peaks_by_hand(s["baton_velocity_W"], 1, np.arange(12, N))[1])


@pytest.mark.parametrize(
    ("edge", "expected"),
    [((58, 1.0), 20.0), ((175, 1.0), 20.0), ((57, 1.0), 10.0), ((176, 1.0), 10.0)],
    ids=["seen at the first sample", "seen at the last sample", "just before", "just after"],
)
def test_accel_peak_window_is_the_handover_plus_the_aftermath(edge, expected):
    """Taker's first touch at 60, the giver's last at 143, aftermath 0.25 s = 30 samples: samples 60-173 are
    judged. A bump inside (sample 100, 0.5 m/s: 10 m/s^2), bumps well outside (40 and 210, 4 m/s: 80), and
    one at an edge (1 m/s: 20 m/s^2 if its reach b ± 2 touches the window)."""
    s = hand_over(make_signals())
    s["baton_velocity_W"] = bumps((100, 0.5), (40, 4.0), (210, 4.0), edge)
    m = judge(s).metrics
    assert m["baton_accel_peak"] == pytest.approx(expected)
    assert m["baton_jerk_peak"] == pytest.approx(
        peaks_by_hand(s["baton_velocity_W"], 1, np.arange(60, 174))[1]
    )


def test_accel_peak_window_starts_at_settle_time_though_the_taker_touched_earlier():
    s = hand_over(make_signals(), touch=5)
    s["baton_velocity_W"] = bumps((100, 0.5), (3, 4.0))  # the early bump reaches only samples 1-5
    assert judge(s).metrics["baton_accel_peak"] == pytest.approx(10.0)


def test_accel_peak_of_a_handover_done_while_settling_is_the_last_sample():
    """Taker 0-4, giver 0-4, no aftermath: no judged sample after settle_time, so only the last one counts."""
    s = make_signals()
    k = np.arange(N)
    s["taker_in_contact"] = s["giver_in_contact"] = k < 5
    s["baton_velocity_W"] = np.random.default_rng(7).normal(0.0, 1.0, (N, 3))
    m = judge(s, JudgeConfig(aftermath=0.0)).metrics
    assert (m["baton_accel_peak"], m["baton_jerk_peak"]) == pytest.approx(
        peaks_by_hand(s["baton_velocity_W"], 1, np.array([N - 1]))
    )


def test_accel_peak_window_when_the_giver_never_touches():
    """The taker holds from the start: the window is settle_time to its first touch + aftermath (0.25 s),
    i.e. samples 12-30; a bump at 40 lies outside."""
    s = taker_holds_from_the_start()
    s["baton_velocity_W"] = bumps((20, 0.5), (40, 4.0))
    assert judge(s).metrics["baton_accel_peak"] == pytest.approx(10.0)


def test_metrics_keys_are_the_documented_ones():
    assert list(judge(clean_transfer()).metrics) == [
        "outcome",
        "transferred",
        "dropped",
        "max_slip_mm",
        "taker_slip_mm",
        "final_relative_speed",
        "min_no_slip_margin_n",
        "min_no_slip_margin_before_release_n",
        "release_start_s",
        "release_duration_ms",
        "first_taker_contact_s",
        "last_giver_contact_s",
        "transfer_time_ms",
        "shared_hold_ms",
        "taker_pull_peak_n",
        "baton_accel_peak",
        "baton_jerk_peak",
        "giver_load_share_final",
        "taker_load_share_final",
        "final_baton_height_m",
        "lowest_baton_drop_m",
        "free_fall_mm",
        "baton_mass",
        "mu",
    ]


def test_drop_is_measured_from_the_first_sample():
    s = make_signals()
    s["baton_position_W"][0, 2] += 0.001  # 1 mm higher at the first sample only
    assert judge(s).metrics["lowest_baton_drop_m"] == pytest.approx(0.001)


def test_release_and_contact_times_at_their_edges():
    """release = 0.5 counts as set; a giver letting go at the release sample (duration 0) or at the first
    taker contact (transfer 0), or only at the last sample; no taker / no giver contact reads None."""
    t = np.arange(N) * DT
    s = make_signals()
    m = judge(s).metrics
    assert m["first_taker_contact_s"] is None and m["release_start_s"] is None
    s = hand_over(make_signals(), touch=100, release=100, off=101)  # last giver contact 100 = both
    s["release"] = np.where(np.arange(N) >= 100, 0.5, 0.0)
    m = judge(s).metrics
    assert m["release_start_s"] == pytest.approx(t[100])
    assert m["last_giver_contact_s"] == pytest.approx(t[100])
    assert m["release_duration_ms"] == 0.0 and m["transfer_time_ms"] == 0.0
    s = hand_over(make_signals(), off=N - 1)  # the giver's fingers leave at the last sample
    m = judge(s).metrics
    assert m["release_duration_ms"] == pytest.approx((N - 2 - RELEASE) * DT * 1e3)
    m = judge(taker_holds_from_the_start()).metrics
    assert m["last_giver_contact_s"] is None and m["first_taker_contact_s"] == 0.0


def test_input_errors_word_for_word():
    def message(change):
        s = make_signals()
        change(s)
        with pytest.raises(ValueError) as error:
            validate_signals(s)
        return str(error.value)

    assert message(_set("t", lambda s: s["t"][:, None])) == "t: expected shape (n,) with n >= 2, got (240, 1)"
    assert message(_nan_at("t", 3)) == "t: contains NaN or inf (first at index (3,))"
    assert message(_set("t", lambda s: np.r_[s["t"][:10], s["t"][9], s["t"][11:]])) == (
        "t: must increase strictly, but t[10] = 0.075 <= t[9] = 0.075"
    )
    assert message(_set("t", lambda s: np.r_[s["t"][:-1], s["t"][-2] - 1e-3])) == (
        f"t: must increase strictly, but t[239] = {238 * DT - 1e-3!r} <= t[238] = {238 * DT!r}"
    )
    assert (
        message(_set("taker_phase", np.zeros(N - 1))) == "taker_phase: has shape (239,) but t has 240 samples"
    )
    assert message(_set("giver_pad_points_G", np.zeros((0, 3)))) == "giver_pad_points_G: is empty"
    assert message(_set("mu", np.float64(0.0))) == "mu: must be > 0, got 0.0"
    assert message(_set("gravity", np.float64(-9.81))) == "gravity: must be > 0, got -9.81"
    assert message(_set("baton_mass", np.array("one"))) == "baton_mass: not numeric (dtype <U3)"
    assert message(_set("wrench_G", lambda s: np.full((N, 6), np.inf))) == (
        "wrench_G: contains inf (first at index (0, 0))"
    )
    values = np.r_[np.zeros(N - 6), [0.5, 1.0, 2.0, 3.0, 4.0, 5.0]]
    assert message(_set("taker_in_contact", values)) == (
        "taker_in_contact: must be boolean (0/1), got values [0.  0.5 1.  2.  3. ]"
    )
    shear = np.array([[1.0, 0.1, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])  # det 1, not orthogonal
    flip = np.diag([1.0, 1.0, -1.0])  # orthogonal, det -1
    for bad, text in ((shear, "|R^T R - I| = 0.1, det 1"), (flip, "|R^T R - I| = 0, det -1")):
        R = np.tile(np.eye(3), (N, 1, 1))
        R[5] = bad
        assert message(_set("gripper_rotation_W", R)) == (
            f"gripper_rotation_W: sample 5 is not a rotation matrix ({text})"
        )


def test_two_samples_and_float_flags_are_valid():
    validate_signals(make_signals(n=2))
    s = clean_transfer()
    for key in ("giver_in_contact", "taker_in_contact"):
        s[key] = s[key].astype(float)  # 0.0 / 1.0, as a float32 recording stores them
    assert judge(s) == judge(clean_transfer())


def test_more_reasons_word_for_word():
    s = make_signals()
    s["taker_in_contact"][REST:] = np.arange(N - REST) % 2 == 0  # the taker's touch flickers
    assert judge(s).reason == (
        "fallback: in the last 0.1 s the hands' contacts with the baton come and go (no single holder)"
    )
    fall = 0.5 * GRAVITY * ((N - 1 - RELEASE) * DT) ** 2  # lowest at the last sample, t = 239 dt
    assert judge(free_fall_drop()).reason == (
        f"baton centre fell {fall:.3f} m below its starting height (lowest at t = 1.992 s; > 0.1 m)"
    )


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("rest_speed", math.nan, "must be a finite number >= 0, got nan"),
        ("drop_height", True, "must be a finite number >= 0, got True"),
        ("yank_slip_mm", "2", "must be a finite number >= 0, got '2'"),
        ("carry_fraction", 1.5, "must be <= 1, got 1.5"),
    ],
)
def test_bad_config_messages_word_for_word(field, value, message):
    with pytest.raises(ValueError) as error:
        judge(clean_transfer(), JudgeConfig(**{field: value}))
    assert str(error.value) == f"JudgeConfig.{field}: {message}"


# ---- real time stamps: uneven sampling, near-zero steps, the rest window by time ---------------------------


def unevenly_sampled(t: np.ndarray) -> dict:
    """The giver alone holds the baton at the time stamps ``t``; every signal is a copy of the first
    sample (set the motion afterwards)."""
    s = make_signals(n=len(t))
    s["t"] = t
    return s


def test_accel_and_jerk_peaks_of_an_unevenly_sampled_velocity_use_the_time_stamps():
    """v = A sin(w t) along x_W sampled at 240 Hz for the first second and 60 Hz for the second: peaks A w
    (at 1.25 s, in the sparse half) and A w^2 within 3 %. A derivative over the median step (1/240 s) would
    read the sparse half's differences as 4 times the rate: the acceleration 4 times, the jerk 16 times."""
    A, w = 0.2, 2 * math.pi * 0.8
    t = np.r_[np.arange(240) / 240, 1.0 + np.arange(61) / 60]
    s = unevenly_sampled(t)
    s["baton_velocity_W"] = np.c_[A * np.sin(w * t), np.zeros_like(t), np.zeros_like(t)]
    s["baton_position_W"] = BATON_W + np.c_[A / w * (1 - np.cos(w * t)), np.zeros_like(t), np.zeros_like(t)]
    s["gripper_position_W"] = s["baton_position_W"] - BATON_W  # the gripper moves along: no slip
    m = judge(s).metrics
    assert m["baton_accel_peak"] == pytest.approx(A * w, rel=0.03)
    assert m["baton_jerk_peak"] == pytest.approx(A * w**2, rel=0.03)
    # The fixture tells the two apart: on the median step the sparse half's differences are 4x too steep.
    step = float(np.median(np.diff(t)))
    wrong = np.gradient(s["baton_velocity_W"][:, 0], step)
    assert np.abs(wrong[t >= 0.1]).max() > 3.5 * A * w


def test_speeds_at_rest_of_an_unevenly_sampled_run_use_the_time_stamps():
    """The giver holds the baton sliding down at 0.02 m/s for the last 0.1 s, sampled at 1 kHz for all but
    the last 0.1 s, which is sampled at 60 Hz: the speed reads 0.02 m/s, not 0.02 * 60 / 1000."""
    t = np.r_[np.arange(1900) / 1000, 1.9 + np.arange(7) / 60]
    s = unevenly_sampled(t)
    move_baton(s, BATON_W - 0.02 * np.maximum(t - (t[-1] - 0.1), 0.0)[:, None] * [0.0, 0.0, 1.0])
    assert judge(s).metrics["final_relative_speed"] == pytest.approx(0.02, rel=1e-6)


def test_a_sample_a_rounding_error_after_the_last_cannot_blow_up_a_derivative():
    """A clean transfer with one more sample 4.4e-16 s after the last (a forced publish at the final time),
    in which the baton has moved 0.02 mm: one plant step of motion. Differenced over that step it would move
    at 5e10 m/s; the derivative over real time is at most 0.02 mm per 1/120 s (2.4 mm/s), and the run is
    still a transfer at rest."""
    s = clean_transfer()
    t_last = s["t"][-1]
    for key in SAMPLED_SIGNALS:
        s[key] = np.concatenate([s[key], s[key][-1:]])
    s["t"][-1] = np.nextafter(np.nextafter(t_last, np.inf), np.inf)
    assert 0 < s["t"][-1] - s["t"][-2] < 1e-15
    s["baton_position_W"][-1, 2] -= 2e-5
    verdict = judge(s)
    m, clean = verdict.metrics, judge(clean_transfer()).metrics
    assert verdict.outcome == "transferred", verdict.reason
    assert m["final_relative_speed"] <= 2e-5 * 120 + 1e-9
    assert m["baton_accel_peak"] == pytest.approx(clean["baton_accel_peak"], rel=1e-6)
    assert m["baton_jerk_peak"] == pytest.approx(clean["baton_jerk_peak"], rel=1e-6)


def slid_early_in_the_rest_window(t: np.ndarray, start: float, stop: float, speed: float = 0.04) -> dict:
    """A transfer at the time stamps ``t`` (the taker touches from 0.5 s, the giver's fingers leave at 1 s)
    in which the baton slides down the taker's hand at ``speed`` [m/s] from ``start`` to ``stop`` [s], then
    rests: a final sample (or the last few samples) would read it at rest."""
    s = unevenly_sampled(t)
    k = np.arange(len(t))
    s["taker_in_contact"] = t >= 0.5
    s["giver_in_contact"] = t < 1.0
    s["release"] = (t >= 0.9).astype(float)
    set_giver_share(s, (t < 1.0).astype(float))
    slide = speed * np.clip(t - start, 0.0, stop - start)
    move_baton(s, BATON_W - slide[:, None] * [0.0, 0.0, 1.0])
    assert k[-1] == len(t) - 1
    return s


def test_at_rest_means_over_the_last_rest_window_not_at_the_final_sample():
    """Evenly sampled at 120 Hz to 1.992 s: the baton slides 2 mm (below the 10 mm of a sink) at 0.04 m/s from
    t[-1] - 0.1 s to t[-1] - 0.05 s, then rests for the last 6 samples: not at rest, so not transferred."""
    t = np.arange(N) * DT
    s = slid_early_in_the_rest_window(t, t[-1] - 0.1, t[-1] - 0.05)
    verdict = judge(s)
    assert verdict.metrics["taker_slip_mm"] == pytest.approx(2.0)
    assert verdict.metrics["final_relative_speed"] == pytest.approx(0.04, rel=1e-6)
    assert verdict.outcome == "sunk", verdict.reason
    assert judge(s, JudgeConfig(rest_window=0.04)).outcome == "transferred"  # the last 0.04 s are at rest


def test_the_rest_window_is_the_last_rest_window_seconds_by_the_time_stamps():
    """Sampled at 120 Hz to 1.8 s, then at 1 kHz for the last 0.2 s: the last 0.1 s hold 100 samples, not
    the 12 of 0.1 s at the median step (1/120 s). The baton slides from t[-1] - 0.095 s to t[-1] - 0.05 s."""
    t = np.r_[np.arange(216) / 120, 1.8 + np.arange(1, 201) / 1000]
    s = slid_early_in_the_rest_window(t, t[-1] - 0.095, t[-1] - 0.05)
    verdict = judge(s)
    assert verdict.metrics["final_relative_speed"] == pytest.approx(0.04, rel=1e-6)
    assert verdict.outcome == "sunk", verdict.reason
