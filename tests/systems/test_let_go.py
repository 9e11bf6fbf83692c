"""The giver's let-go against sensor noise and offset relative to the weight.

The grip controller, as the simulated handover builds it, tick by tick on a synthetic wrist-wrench stream of
a scripted taker (it tells the let-go's story: the let-go reads the wrench alone), over light batons
(0.3-0.5 kg) on noisy (0.2-0.3 N) and biased (+-1 N) sensors, with release starting early or late in the
taker's take (a light baton on a noisy sensor fires the trigger late); then a few closed-loop runs in the
plant, judged by gripmpc.outcome.judge against the plant's truth.
"""

import itertools

import numpy as np
import pytest

from gripmpc.control import GripMPCConfig
from gripmpc.control.let_go import LetGoConfig
from gripmpc.systems.actuator import PAD_TORSION_RADIUS
from gripmpc.systems.controller import GripController

G = 9.81
DT = 1 / 120
CFG = GripMPCConfig(solver="daqp")  # the simulated handover's MPC (mu 0.5)
HOLD_GRIP = 20.0
CONTACT, LOAD_DELAY, LOAD_DURATION, LIFT, LIFT_DURATION = 1.0, 0.1, 0.4, 2.1, 0.4
CARRIED = CONTACT + LOAD_DELAY + LOAD_DURATION  # the taker carries all it will carry from here [s]
TORQUE_SCALE = 0.05  # [m] the sensor's torque noise and offset per N of force noise and offset


def min_jerk(t, start, duration):
    tau = np.clip((np.asarray(t) - start) / duration, 0.0, 1.0)
    return tau**3 * (10 - 15 * tau + 6 * tau**2)


def scripted_wrenches(mass, noise, bias, *, left=0.0, seed=0, duration=3.0, touches=True):
    """(n, 6) wrist wrenches [N, N·m] in G of a scripted handover, and the times (n,) [s].

    The giver holds ``mass`` alone; from CONTACT the taker closes its hand, pushing the baton towards the
    giver with 1 N (the giver's jaws hold it back: +x); from CONTACT + LOAD_DELAY it takes the weight over
    LOAD_DURATION (minimum jerk) until ``left`` of it is left on the giver. With ``touches``, from LIFT it
    lifts the baton out of the giver's opened fingers, which touch it on 3 ticks of every 10: the jaws then
    hold it down by 2 N, back against the pull by 3 N and twist it by 0.1 N·m. Every force entry carries
    ``bias`` and white noise of std ``noise`` (torques: x TORQUE_SCALE), seeded by ``seed``.
    """
    t = np.arange(round(duration / DT) + 1) * DT
    w = mass * G
    taken = (1.0 - left) * min_jerk(t, CONTACT + LOAD_DELAY, LOAD_DURATION)
    wrench = np.zeros((t.size, 6))
    wrench[:, 2] = w * (1.0 - taken)
    wrench[:, 0] = np.where((t >= CONTACT) & (t < CARRIED), 1.0, 0.0)
    if touches:
        touching = (t >= LIFT) & (t < LIFT + LIFT_DURATION) & (np.arange(t.size) % 10 < 3)
        wrench[touching, :3] += [-3.0, 0.0, -2.0]
        wrench[touching, 4] += 0.1
    rng = np.random.default_rng(seed)
    scale = np.r_[np.ones(3), np.full(3, TORQUE_SCALE)]
    return wrench + scale * (bias + rng.normal(0.0, noise, wrench.shape)), t


def release_when_taken(t, fraction) -> np.ndarray:
    """(n,) release flags: 1 from the tick the taker has taken ``fraction`` (< 1) of the weight."""
    return (min_jerk(t, CONTACT + LOAD_DELAY, LOAD_DURATION) >= fraction).astype(float)


def run_giver(wrenches, releases, *, let_go=None):
    """Tick the grip controller (the scenario's settings) on ``wrenches`` (n, 6) and ``releases`` (n,) with a
    releasing reference (the hold grip, then down at 80 N/s from release) and the MPC's own actuator model
    closing the grip loop. Returns the commands and the status vectors."""
    controller = GripController(
        CFG,
        initial_grip=HOLD_GRIP,
        let_go=let_go,
        torsion_radius=PAD_TORSION_RADIUS,
        load_lead=0.025,
    )
    c_ctrl = controller.CreateDefaultContext()
    act = controller.mpc.actuator
    A, B, C = np.asarray(act.A), np.asarray(act.B)[:, 0], np.asarray(act.C)[0]
    x = controller.mpc.state_from_grip(HOLD_GRIP)
    reference, released_at = HOLD_GRIP, None
    commands, statuses = [], []
    for k, (wrench, release) in enumerate(zip(wrenches, releases, strict=True)):
        if release and released_at is None:
            released_at = k
        if released_at is not None:
            reference = max(0.0, HOLD_GRIP - 80.0 * (k - released_at) * DT)
        controller.GetInputPort("grip_force_reference").FixValue(c_ctrl, np.full(CFG.horizon, reference))
        controller.GetInputPort("wrench").FixValue(c_ctrl, wrench)
        controller.GetInputPort("grip_force_measured").FixValue(c_ctrl, [float(C @ x)])
        controller.GetInputPort("release").FixValue(c_ctrl, [release])
        c_ctrl.SetDiscreteState(controller.EvalUniquePeriodicDiscreteUpdate(c_ctrl))
        u = float(controller.GetOutputPort("grip_force_command").Eval(c_ctrl)[0])
        x = A @ x + B * u
        commands.append(u)
        statuses.append(controller.GetOutputPort("status").Eval(c_ctrl).copy())
    return np.array(commands), np.array(statuses)


def floor_by_hand(wrenches) -> np.ndarray:
    """(n,) the no-slip grip [N] of each sample's force across the squeeze axis (y), twist left out: a lower
    bound of the floor the controller must keep while it holds (s ‖(f_x, f_z)‖ / (2 μ))."""
    return CFG.safety_factor * np.hypot(wrenches[:, 0], wrenches[:, 2]) / (2 * CFG.mu)


GRID = list(itertools.product([0.3, 0.4, 0.5], [0.2, 0.3], [-1.0, 0.0, 1.0], [0.5, 0.95]))


@pytest.mark.parametrize("mass, noise, bias, taken", GRID)
def test_once_the_taker_carries_a_light_baton_the_giver_lets_go_and_a_lift_never_regrips(
    mass, noise, bias, taken
):
    """Whatever the noise and offset relative to the weight (a 0.3 kg baton weighs 2.9 N: 0.3 N of noise is a
    tenth of it, a +1 N offset reads as a third of it once the taker carries it all) and however late release
    starts (``taken``: the share of the weight the taker has taken by then): the giver lets go within 0.2 s
    of the taker carrying the baton (the 0.1 s dwell, and the filtered share's settling onto a threshold that
    the offset's reading sits just under: 0.09-0.15 s with +1 N, about 0 without), holds its no-slip floor
    until then, and once let go keeps its fingers open to the end, through the lift's touches (held down,
    pulled back, twisted)."""
    wrenches, t = scripted_wrenches(mass, noise, bias, seed=round(100 * mass + 10 * noise + bias))
    releases = release_when_taken(t, taken)
    commands, status = run_giver(wrenches, releases)
    assert np.isfinite(commands).all() and np.isfinite(status).all()
    released = int(np.argmax(releases > 0.5))
    let_go = status[:, 7] > 0.5
    first = int(np.argmax(let_go))
    assert let_go.any() and t[first] <= CARRIED + 0.2, t[first] - CARRIED
    assert let_go[first:].all()  # never re-gripped, the lift's touches included
    np.testing.assert_array_equal(commands[first:], 0.0)  # the fingers open and stay open
    holding = np.arange(t.size) < released  # before release: the whole load's floor
    assert (commands[holding] >= floor_by_hand(wrenches)[holding] - 1e-6).all()
    assert (commands[:first] >= status[:first, 1] - 1e-9).all()  # the floor the controller computed


@pytest.mark.parametrize("bias", [-1.0, 0.0, 1.0])
def test_a_taker_who_carries_60_percent_is_never_let_go_whatever_the_offset(bias):
    """A weak taker carries 60 % of the study's 0.8 kg baton: 3.1 N is left on the giver, more than the
    20 % share (1.6 N) and the sensor's 1 N offset allowance plus the noise band, whatever the offset:
    never let go, the no-slip floor of the sensed load held throughout."""
    wrenches, t = scripted_wrenches(0.8, 0.3, bias, left=0.4, seed=7, touches=False)
    commands, status = run_giver(wrenches, release_when_taken(t, 0.5))
    assert not status[:, 7].any()
    assert (commands >= np.minimum(floor_by_hand(wrenches), CFG.grip_max) - 1e-6).all()


@pytest.mark.parametrize(
    "ablated, mass, noise, not_before",
    [
        # 0.3 kg: the +1 N offset reads as 25 % of the held 3.9 N, beyond the share and the band (8 %)
        (dict(offset=0.0), 0.3, 0.2, CARRIED + 0.2),
        # 0.5 kg: it reads as 17 % of the held 5.9 N, at the share but for the noise (a filtered 0.04)
        (dict(noise_band=0.0), 0.5, 0.3, CARRIED + 0.2),
        # both off: the 0.3 kg baton is let go only as the lift's touches hold it down
        (dict(offset=0.0, noise_band=0.0), 0.3, 0.3, LIFT),
    ],
)
def test_without_the_offset_allowance_or_the_noise_band_a_biased_light_baton_is_let_go_late(
    ablated, mass, noise, not_before
):
    """The grid's +1 N offset cases with a part of the let-go threshold off: the giver keeps its fingers on
    the baton well after the taker carries it (beyond the grid's 0.2 s bound; with both off, until the lift's
    touches hold it down)."""
    wrenches, t = scripted_wrenches(mass, noise, 1.0, seed=round(100 * mass + 10 * noise + 1.0))
    _, status = run_giver(wrenches, release_when_taken(t, 0.5), let_go=LetGoConfig(**ablated))
    assert not (status[:, 7] > 0.5)[t < not_before].any()


CLOSED_LOOP = {
    # the default scripted taker (it carries all of it from 1.5 s, lifts at 2.1 s): before, yanked 7.9 mm
    "scripted_0.3kg_offset-1": ["baton.mass=0.3", "sensor.noise_std=0.3", "sensor.bias=-1.0"],
    # before, the giver held on until the lift took the baton out of its fingers (0.65 s late)
    "scripted_0.37kg_offset+1": ["baton.mass=0.37", "sensor.noise_std=0.3", "sensor.bias=1.0"],
    # a slow take seen late by the trigger, a weak grip: before, re-gripped at the lift (40 N) and dropped
    "scripted_slow_take_weak_grip": [
        "baton.mass=0.39",
        "baton.mu=0.552",
        "taker.scripted.grip=4.99",
        "sensor.noise_std=0.3",
        "sensor.bias=-1.0",
        "random_seed=13",
        "taker.scripted.contact_time=0.914",
        "taker.scripted.lift_time=1.733",
        "taker.scripted.push=0.63",
        "taker.scripted.load_duration=0.589",
    ],
    # the human taker (it lifts once it feels it carries the baton)
    "human_0.3kg_offset+1": [
        "taker.model=human",
        "baton.mass=0.3",
        "sensor.noise_std=0.3",
        "sensor.bias=1.0",
    ],
}


@pytest.mark.parametrize("name", sorted(CLOSED_LOOP))
def test_in_the_plant_a_light_baton_on_a_noisy_biased_sensor_is_transferred_without_a_drag(name):
    """Closed loop in the plant, judged against its truth: a light baton on a noisy, biased wrist sensor is
    let go (before the scripted taker lifts it), never gripped again, not dragged through the giver's fingers
    (slip under the judge's yank threshold) and ends transferred."""
    from gripmpc.outcome import JudgeConfig
    from gripmpc.sim.run import simulate
    from gripmpc.sim.scenario import load_scenario, validate_scenario

    scenario = load_scenario(overrides=["taker.model=scripted", "output.replay=false", *CLOSED_LOOP[name]])
    validate_scenario(scenario)
    result = simulate(scenario, tick_timing=False)
    s, m = result.signals, result.metrics
    assert result.verdict.outcome == "transferred", result.verdict.reason
    assert m["max_slip_mm"] < JudgeConfig().yank_slip_mm
    let_go = s["controller_status"][:, 7] > 0.5
    first = int(np.argmax(let_go))
    assert let_go.any()
    if scenario.taker.model == "scripted":
        assert s["t"][first] < scenario.taker.scripted.lift_time
    assert let_go[first:].all()
    np.testing.assert_array_equal(s["grip_command"][first:], 0.0)
