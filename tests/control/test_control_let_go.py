"""The let-go's pure steps (gripmpc.control.let_go): held load, weight share, thresholds, hysteresis."""

import dataclasses as dc
import math

import numpy as np
import pytest

from gripmpc.control.let_go import (
    HeldLoad,
    LetGoConfig,
    LetGoState,
    filter_gain,
    held_load,
    let_go_step,
    let_go_thresholds,
    validate_let_go,
    weight_share,
)

G = 9.81
UP = np.array([0.0, 0.0, 1.0])
DT = 1 / 120
WINDOW = 12  # HELD_LOAD_LEAD / DT
GAIN = filter_gain(LetGoConfig(), DT)


def loads_along_z(z) -> np.ndarray:
    """(n, 3) loads [N] with the lift-axis components ``z`` and nothing across."""
    z = np.asarray(z, dtype=float)
    return np.c_[np.zeros((z.size, 2)), z]


def test_the_held_load_of_a_load_that_fell_before_release_is_the_giver_only_hold():
    """A late trigger (a light baton on a noisy sensor): the taker's take began 0.6 s before release and the
    load fell from the 0.4 kg weight to half of it. The held load is the hold before the take, m g, so the
    half-weight left reads as a share of 0.50 — not the 0.57 of a window from the newer half of the history,
    already inside the take."""
    w = 0.4 * G
    take = np.linspace(w, 0.5 * w, 72)  # the last 0.6 s before release, steadily down
    history = loads_along_z(np.r_[np.full(48, w), take])  # 1.0 s, oldest first
    held = held_load(history, UP, WINDOW)
    assert held.weight == pytest.approx(w, abs=1e-12)
    np.testing.assert_allclose(held.load, [0.0, 0.0, w], atol=1e-12)
    assert weight_share(np.array([0.0, 0.0, 0.5 * w]), held, UP) == pytest.approx(0.5, abs=1e-12)
    # The newer half of the history (its oldest window sits 0.5 s before release, inside the take): 0.57
    newer = held_load(history[len(history) // 2 :], UP, WINDOW)
    assert weight_share(np.array([0.0, 0.0, 0.5 * w]), newer, UP) > 0.55


def test_the_held_load_leaves_out_the_last_window_before_release():
    """The taker presses the baton down by 30 % of its weight in the 0.1 s before release (while the trigger
    waits): that window has the most weight, but it is the trigger's own cause, so the held load is the hold
    before it and the weight left after a half take reads 0.5 (not 0.5 / 1.3)."""
    w = 0.8 * G
    history = loads_along_z(np.r_[np.full(108, w), np.full(WINDOW, 1.3 * w)])
    held = held_load(history, UP, WINDOW)
    assert held.weight == pytest.approx(w, abs=1e-12)


def test_the_held_load_window_is_the_one_that_carried_the_most_weight_and_its_spread_is_the_noise():
    """Alternating +-a about the hold in the chosen window (sample std a·sqrt(12/11)); pulls across the lift
    axis in another window move its mean sideways, not its weight: the window with the most weight wins."""
    w, a = 3.0, 0.2
    z = np.r_[np.full(40, w - 0.5), w + a * (-1.0) ** np.arange(WINDOW), np.full(68, w - 1.0)]
    history = loads_along_z(z)
    history[:40, 0] = 5.0  # a pull across the lift axis: no weight
    held = held_load(history, UP, WINDOW)
    assert held.weight == pytest.approx(w, abs=1e-12)
    assert held.noise == pytest.approx(a * math.sqrt(WINDOW / (WINDOW - 1)), rel=1e-12)
    np.testing.assert_allclose(held.load[:2], 0.0, atol=1e-12)


def test_at_the_start_the_held_load_is_the_mean_of_the_older_half():
    z = np.arange(1.0, 8.0)  # 7 samples, fewer than two windows
    held = held_load(loads_along_z(z), UP, WINDOW)
    assert held.weight == pytest.approx(np.mean(z[:3]))
    one = held_load(loads_along_z([4.0]), UP, WINDOW)
    assert one.weight == 4.0 and one.noise == 0.0


def test_the_weight_share_leaves_out_pulls_twists_and_a_bias_across_the_lift_axis():
    """A -1 N offset on every force axis of a 0.3 kg baton: the held load (-1, -1, m g - 1) has large parts
    across the lift axis. A pull of 5 N on an object the taker carries must not read as the giver's load (its
    projection on the held load would read 0.85)."""
    w, b = 0.3 * G, -1.0
    held = HeldLoad(load=np.array([b, b, w + b]), weight=w + b, noise=0.0)
    pulled = np.array([b - 5.0, b, b])  # the taker carries all of the weight and pulls 5 N
    assert weight_share(pulled, held, UP) == pytest.approx(b / (w + b))
    projection = pulled @ held.load / (held.load @ held.load)
    assert projection > 0.8  # the old share: a pull read as most of the weight
    assert weight_share(pulled, HeldLoad(np.zeros(3), 0.0, 0.0), UP) == 1.0  # no held weight: the giver's


@pytest.mark.parametrize(
    "weight, noise, expected",
    [
        (0.8 * G, 0.0, (0.2, 0.2)),  # the study's baton: the offset (1 N = 13 %) is under the share
        (0.3 * G + 1.0, 0.0, (1.0 / (0.3 * G + 1.0), 1.0 / (0.3 * G + 1.0))),  # light + offset: 1 N of it
        (1.5, 0.0, (0.5, 0.5)),  # lighter than twice the offset: never above the re-grip share
    ],
)
def test_the_let_go_threshold_is_the_share_or_the_offset_whichever_is_more_at_most_the_regrip_share(
    weight, noise, expected
):
    held = HeldLoad(load=np.array([0.0, 0.0, weight]), weight=weight, noise=noise)
    assert let_go_thresholds(held, LetGoConfig(), GAIN) == pytest.approx(expected, abs=1e-12)


def test_the_noise_band_is_three_standard_deviations_of_the_filtered_share():
    """White noise of std n through y += g (x - y) has std n sqrt(g / (2 - g)); over the held weight."""
    w, n = 0.4 * G, 0.3
    held = HeldLoad(load=np.array([0.0, 0.0, w]), weight=w, noise=n)
    raw, filtered = let_go_thresholds(held, LetGoConfig(), GAIN)
    assert raw == pytest.approx(1.0 / w)
    assert filtered == pytest.approx(1.0 / w + 3.0 * n * math.sqrt(GAIN / (2 - GAIN)) / w, rel=1e-12)
    # and by simulation of the filter itself (200 000 samples: the std within 1 %)
    rng = np.random.default_rng(0)
    x, y, ys = rng.normal(0.0, n, 200_000), 0.0, []
    for v in x:
        y += GAIN * (v - y)
        ys.append(y)
    assert np.std(ys[100:]) == pytest.approx(n * math.sqrt(GAIN / (2 - GAIN)), rel=0.01)


def run_steps(z, held, config=None, command=0.0):
    """Step the let-go over lift-axis loads ``z`` (after release); returns the states and 'carries' flags."""
    config = config or LetGoConfig()
    state, states, carried = LetGoState(), [], []
    for value in z:
        state, carries = let_go_step(
            state, np.array([0.0, 0.0, value]), held, command, config, period=DT, gain=GAIN
        )
        states.append(state)
        carried.append(carries)
    return states, carried


def test_once_let_go_a_taker_handing_back_40_percent_is_not_regripped_but_60_percent_is():
    """Hysteresis: after the let-go (share 0), the floor returns above regrip_share (0.5) once the share has
    also risen by 0.3 from its lowest. A taker handing back 35-50 % of the weight leaves the fingers open;
    with the test at ``share`` (0.2) instead it would close them on 40 %, at 4 N (the 0.8 kg baton's)."""
    w = 0.8 * G
    held = HeldLoad(load=np.array([0.0, 0.0, w]), weight=w, noise=0.0)
    states, _ = run_steps(np.r_[np.zeros(30), np.full(60, 0.4 * w)], held, command=5.0)
    assert states[29].let_go(LetGoConfig()) and states[29].lowest == pytest.approx(0.0, abs=1e-3)
    assert all(s.let_go(LetGoConfig()) for s in states[30:])  # never re-gripped on 40 %
    assert states[-1].share == pytest.approx(0.4, abs=1e-6)
    back, _ = run_steps(np.r_[np.zeros(30), np.full(60, 0.6 * w)], held, command=5.0)
    again = 30 + next(k for k, s in enumerate(back[30:]) if not s.let_go(LetGoConfig()))
    assert back[again].share > 0.5 >= back[again - 1].share  # the floor returns as the share passes 0.5


def test_a_light_baton_on_a_biased_sensor_is_let_go_once_the_taker_carries_it():
    """0.3 kg, +0.95 N offset: the taker takes all of the weight over 20 ticks and the giver then reads
    0.95 N, a share of 0.24 of the held 3.9 N (over the 0.2 share); within the 1 N offset it counts as
    carried: let go once the filtered share is under 1 / 3.9, after the dwell (12 ticks). Without the offset
    allowance it is never let go."""
    w, b = 0.3 * G, 0.95
    held = HeldLoad(load=np.array([b, b, w + b]), weight=w + b, noise=0.0)
    z = np.r_[b + w * np.linspace(1.0, 0.0, 20), np.full(60, b)]
    states, carried = run_steps(z, held, command=5.0)
    below = next(k for k, s in enumerate(states) if s.share <= 1.0 / (w + b))
    first = next(k for k, s in enumerate(states) if s.let_go(LetGoConfig()))
    assert first == below + 11 and all(carried[below:])
    never, _ = run_steps(z, held, config=dc.replace(LetGoConfig(), offset=0.0), command=5.0)
    assert not any(s.let_go(LetGoConfig()) for s in never)


@pytest.mark.parametrize(
    "field, value",
    [("offset", -1.0), ("noise_band", float("nan")), ("lifted_samples", 0), ("share", True)],
)
def test_a_bad_let_go_field_is_a_value_error_naming_it(field, value):
    with pytest.raises(ValueError, match=f"let_go.{field}"):
        validate_let_go(dc.replace(LetGoConfig(), **{field: value}))


def test_the_state_packs_to_and_from_its_vector():
    state = LetGoState(share=0.3, dwell=0.05, lifted=2, overpowered=1, lowest=-0.2)
    assert LetGoState.from_vector(state.to_vector()) == state
    assert state.to_vector().shape == (LetGoState.SIZE,)
    held = HeldLoad(load=np.array([1.0, 2.0, 3.0]), weight=3.0, noise=0.1)
    back = HeldLoad.from_vector(held.to_vector())
    np.testing.assert_array_equal(back.load, held.load)
    assert (back.weight, back.noise) == (3.0, 0.1)


def test_the_dwell_counts_as_served_from_one_nanosecond_short_of_it():
    """``dwell`` accumulates ``period`` tick by tick, so twelve ticks of 1/120 s may sum to a hair under
    0.1 s: the dwell is served from ``dwell - 1e-9`` on (inclusive), not from 2 ns short of it."""
    config = LetGoConfig()
    assert LetGoState(dwell=config.dwell - 1e-9).let_go(config)
    assert not LetGoState(dwell=config.dwell - 2e-9).let_go(config)
    assert sum([DT] * 12) != config.dwell  # the sum that the tolerance is for
    w = 0.8 * G
    held = HeldLoad(load=np.array([0.0, 0.0, w]), weight=w, noise=0.0)
    state = LetGoState(share=0.0, lowest=0.0)  # the taker carries it all from the first tick
    for tick in range(12):
        assert not state.let_go(config), tick
        state, _ = let_go_step(state, np.zeros(3), held, 5.0, config, period=DT, gain=GAIN)
    assert state.let_go(config)


@pytest.mark.parametrize("lifts", [2, 3])
def test_three_lift_samples_in_a_row_let_go_at_once_two_do_not(lifts):
    """The taker lifts the baton a tenth of its weight beyond its weight (an unfiltered share of exactly
    ``lifted_share``) from a full share: the filtered share, 1 -> 0.73 -> 0.53 -> 0.38, stays above the
    let-go threshold (0.2), so only the lift rule can let go, and it does on the third sample in a row
    (``lifted_samples``), not before; then one held sample resets the count."""
    w = 5.0  # [N] a weight whose tenth is exact: the lift's own share is exactly lifted_share
    held = HeldLoad(load=np.array([0.0, 0.0, w]), weight=w, noise=0.0)
    config, state = LetGoConfig(), LetGoState()
    lifted = np.array([0.0, 0.0, config.lifted_share * w])
    assert weight_share(lifted, held, UP) == config.lifted_share
    for k in range(lifts):
        state, carries = let_go_step(state, lifted, held, 5.0, config, period=DT, gain=GAIN)
        assert state.lifted == k + 1
        assert state.share > 0.3  # the filtered share alone would not let go
    assert state.let_go(config) == (lifts == config.lifted_samples)
    assert carries  # a lift is yielded either way (its own sample's share is under the threshold)
    state, _ = let_go_step(state, np.array([0.0, 0.0, w]), held, 5.0, config, period=DT, gain=GAIN)
    assert state.lifted == 0


def test_the_regrip_rise_is_counted_from_the_share_at_the_let_go_not_from_a_dip_before_it():
    """Before the let-go the share dips to 0.14 for two ticks (too short for the dwell), comes back to 0.95;
    then a lift lets go at a filtered share of 0.36. The re-grip needs the share to rise 0.3 above its
    lowest *since the let-go* (0.36 + 0.3 = 0.66): a taker handing back 60 % of the weight stays let go.
    Counted from the dip (0.14 + 0.3 < 0.5) the fingers would close again as the share passed 0.5."""
    w = 0.8 * G
    held = HeldLoad(load=np.array([0.0, 0.0, w]), weight=w, noise=0.0)
    config = LetGoConfig()
    z = np.r_[np.zeros(7), np.full(10, w), np.full(config.lifted_samples, config.lifted_share * w)]
    states, _ = run_steps(z, held, command=5.0)
    dip = min(s.share for s in states[:7])
    at = states[-1]
    assert at.let_go(config) and not states[-2].let_go(config)
    assert dip < 0.15 and at.share > dip + 0.15
    assert at.lowest == at.share  # the lowest since the let-go starts at the let-go's share
    state = at
    for _ in range(60):
        state, carries = let_go_step(
            state, np.array([0.0, 0.0, 0.6 * w]), held, 5.0, config, period=DT, gain=GAIN
        )
        assert state.let_go(config) and carries and state.lowest == at.share
    assert state.share == pytest.approx(0.6, abs=1e-6)


def test_the_let_go_tests_are_inclusive_at_their_thresholds_and_the_open_grip_is_exclusive():
    """Documented edges, with exactly representable shares (weights 5 N and 4 N): a filtered share exactly
    at the let-go threshold (1 N of 5 N = 0.2) counts as carried and serves the dwell; once let go, a share
    exactly at ``regrip_share`` (2 N of 4 N) is no re-grip; a command exactly at ``opened_grip`` has not run
    its course (the dwell goes on), one below it has (let go at once)."""
    config = LetGoConfig()
    five = HeldLoad(load=np.array([0.0, 0.0, 5.0]), weight=5.0, noise=0.0)
    assert let_go_thresholds(five, config, GAIN) == (0.2, 0.2)
    state, carries = let_go_step(
        LetGoState(share=0.2), np.array([0.0, 0.0, 1.0]), five, 5.0, config, period=DT, gain=GAIN
    )
    assert state.share == 0.2 and carries and state.dwell == DT
    four = HeldLoad(load=np.array([0.0, 0.0, 4.0]), weight=4.0, noise=0.0)
    let_go = LetGoState(share=0.5, dwell=config.dwell, lowest=0.0)
    state, carries = let_go_step(let_go, np.array([0.0, 0.0, 2.0]), four, 5.0, config, period=DT, gain=GAIN)
    assert state.share == 0.5 and carries and state.let_go(config)
    low = LetGoState(share=0.1, lowest=0.1)
    at, _ = let_go_step(
        low, np.array([0.0, 0.0, 0.5]), five, config.opened_grip, config, period=DT, gain=GAIN
    )
    assert at.dwell == DT and not at.let_go(config)
    below, _ = let_go_step(
        low,
        np.array([0.0, 0.0, 0.5]),
        five,
        math.nextafter(config.opened_grip, 0.0),
        config,
        period=DT,
        gain=GAIN,
    )
    assert below.let_go(config)


def test_the_config_check_names_a_wrong_type_and_takes_integer_counts_from_one():
    with pytest.raises(ValueError, match=r"^let_go: expected a LetGoConfig, got dict$"):
        validate_let_go({"share": 0.2})
    ones = validate_let_go(dc.replace(LetGoConfig(), lifted_samples=1, overpowered_samples=1))
    assert (ones.lifted_samples, ones.overpowered_samples) == (1, 1)
    for value in (3.0, "3"):
        with pytest.raises(ValueError, match=r"let_go.lifted_samples: expected an integer >= 1, got"):
            validate_let_go(dc.replace(LetGoConfig(), lifted_samples=value))


def test_a_held_weight_of_a_piconewton_or_less_is_no_weight_and_half_a_newton_is_one():
    """At most 1e-12 N held: no weight is known, the share is the giver's (1) and the thresholds are the
    plain ``share``. A real but light 0.5 N weight is a weight: 0.25 N left is a share of 0.5, and the
    offset allowance (1 N / 0.5 N) raises the threshold to its cap, ``regrip_share``."""
    config = LetGoConfig()
    tiny = HeldLoad(load=np.array([0.0, 0.0, 1e-12]), weight=1e-12, noise=0.0)
    assert weight_share(np.array([0.0, 0.0, 5e-13]), tiny, UP) == 1.0
    assert let_go_thresholds(tiny, config, GAIN) == (config.share, config.share)
    light = HeldLoad(load=np.array([0.0, 0.0, 0.5]), weight=0.5, noise=0.0)
    assert weight_share(np.array([0.0, 0.0, 0.25]), light, UP) == 0.5
    assert let_go_thresholds(light, config, GAIN) == (config.regrip_share, config.regrip_share)


def test_the_share_filter_gain_is_one_without_a_time_constant_and_first_order_with_one():
    assert filter_gain(dc.replace(LetGoConfig(), share_time_constant=0.0), DT) == 1.0
    assert filter_gain(dc.replace(LetGoConfig(), share_time_constant=1.0), DT) == pytest.approx(
        1.0 - math.exp(-DT), rel=1e-15
    )
    assert GAIN == pytest.approx(1.0 - math.exp(-DT / 0.03), rel=1e-15)


def test_one_sample_exactly_at_the_threshold_is_yielded_while_the_filtered_share_lags():
    """The filtered share is still 1 (0.8 after this tick) when one sample reads exactly the let-go
    threshold (1 N of 5 N): the taker carries it on this sample's own share (inclusive), no dwell counted."""
    five = HeldLoad(load=np.array([0.0, 0.0, 5.0]), weight=5.0, noise=0.0)
    state, carries = let_go_step(
        LetGoState(), np.array([0.0, 0.0, 1.0]), five, 5.0, LetGoConfig(), period=DT, gain=GAIN
    )
    assert carries and state.share > 0.8 and state.dwell == 0.0


def test_the_held_load_of_a_short_history_by_hand():
    """Fewer than two windows: the older half, at least one sample (3 samples: the first alone, no spread;
    4: the first two, sample std sqrt(2)). From two windows on (26 samples, window 12), the window of most
    weight among those that end at least a window before the newest: samples 1..12 (5 N each), not the
    older half's mean (61 / 13 N)."""
    three = held_load(loads_along_z([4.0, 8.0, 9.0]), UP, WINDOW)
    assert (three.weight, three.noise) == (4.0, 0.0)
    four = held_load(loads_along_z([4.0, 6.0, 9.0, 9.0]), UP, WINDOW)
    assert four.weight == 5.0 and four.noise == pytest.approx(math.sqrt(2.0), rel=1e-12)
    two_windows = held_load(loads_along_z(np.r_[1.0, np.full(WINDOW, 5.0), np.zeros(WINDOW + 1)]), UP, WINDOW)
    assert (two_windows.weight, two_windows.noise) == (5.0, 0.0)
