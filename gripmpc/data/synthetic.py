"""A synthetic Handovers@RPL data set, grounded in the human study and the one real recording.

:func:`write_synthetic` writes the published layout (``dataset_pairwise/PairN/SettingK/SetM/handovers_*``,
zipped or extracted, ``PairN/metadata.txt``), so real and synthetic data go through one reader. Each handover
folder holds ``Wrench_giver_saved.csv``, ``Wrench_taker_saved.csv``, ``Wrench_interaction_saved.csv``
(``Fx,Fy,Fz,Tx,Ty,Tz``) and ``baton_pose_saved.csv`` (``x,y,z,q0,q1,q2,q3``): 801 rows at 120 Hz with the grip
crossing at about row 400, as in the data set.

The model (times are relative to the onset of the load transfer; the sources are cited where each figure is
used):

- Weight classes: the published settings' batons (0.8 kg: setting 1, 1.8 kg: setting 2) and, with
  ``SynthConfig.masses``, any others (the follow-up study's 1.0-2.0 kg batons, written as ``MassX.Ykg``
  folders). The weight enters through physics and the grip-load coupling only: the hold grips grow with m·g,
  the sensor readings with m·(g + a), and heavier batons transfer more slowly and are reached with a slower
  motion ("Impact of Object Weight in Handovers": heavier objects lengthen transfer and grip-release times
  and slow the motion; Hansen et al. 2017: mass mainly affects the duration).
- The taker's load share s(t) rises smoothly (trapezoidal rate) from 0 to 1 over the transfer time, longer for
  heavier batons. The taker touches the baton shortly before (a push along the handover axis, a lateral
  knock and a small contact grip show in the interaction wrench before the giver's grip falls).
- The giver's grip is a - b·s(t + anticipation), a = hold grip (grows with the weight and with the inertial
  load of the reach: grip-load coupling), b = a / s0 with s0 the share at which this giver has let go; a
  smooth floor keeps it human-like. It starts to fall about 250 ms before the crossing and is below 0.5 N
  about 250 ms after.
- The taker's grip rises with the share to its hold level (a saturating linear law, as the real sample's
  taker grip ≈ −2.9 + 50·s N).
- The interaction sensor (between the baton's halves, frame I of handover.py) reads the shear of the half the
  holder does not hold: Fy ≈ −0.28·m·(g + a_y) in the giver-only hold and +0.55·m·(g + a_y) in the taker-only
  hold (−2.2 N / +4.3 N for 0.8 kg, as in the sample; swapped in the sign-transformed reverse recordings),
  the horizontal inertial force of that half along z,
  the push at contact and the taker's pull, tilt cross-talk into Fx and Fz, and lever torques.
- Before the handover the giver reaches (minimum-jerk lift and carry); some trials start with the giver
  putting the baton down and picking it up again (as the real sample does), some end with the taker putting
  it down. Afterwards the taker withdraws it.
- Sensors: grip noise ≈0.12 N quantised at 0.136 N with an idle offset of 0.1–0.4 N; interaction forces
  0.03–0.09 N noise (Fz quantised at 0.13 N, Fx/Fy at 0.024 N), torques 0.002 N·m; slow drift and per-trial
  bias.
- Each of the 2·pairs participants has a style (timing, grip margin, pull, push, anticipation, release
  share) used whenever they give or take; every trial varies around it.
"""

from __future__ import annotations

import dataclasses as dc
import io
import logging
import math
import zipfile
from pathlib import Path

import numpy as np

from gripmpc.data.handover import GRIP_THRESHOLD, RATE_HZ
from gripmpc.data.rpl import (
    GIVER_FILE,
    INTERACTION_FILE,
    POSE_FILE,
    POSE_HEADER,
    SETTING_MASS_KG,
    TAKER_FILE,
    WRENCH_HEADER,
    mass_folder,
)
from gripmpc.data.tables import format_table

log = logging.getLogger(__name__)

GRAVITY = 9.81
"""Gravitational acceleration [m/s²]."""

_ROWS = 801
_CROSSING_ROW = 400
# Quantisation steps of the HEX sensors, measured on the real sample: interaction, handles [N, N·m].
_Q_INTERACTION = np.array([0.02449, 0.02444, 0.13175, 0.00091, 0.00094, 0.0007])
_Q_HANDLE = np.array([0.0236, 0.0236, 0.13624, 0.00093, 0.00092, 0.00069])


@dc.dataclass
class SynthConfig:
    """What :func:`write_synthetic` generates; physical parameters with units, ranges as (low, high).

    Ranges are drawn once per participant (their style) unless marked per trial; every trial then varies
    around its participants' styles by about ``trial_spread``.
    """

    pairs: int = 13  # participant pairs (Pair1..PairN; pair 13 is written as Pair13_part1/_part2)
    per_set: int = 10  # handovers per set and direction
    settings: tuple[int, ...] = (1, 2)  # Handovers@RPL settings (1, 3: 0.8 kg, 2: 1.8 kg); 2 sets each
    # Weight classes [kg]; when not empty they replace ``settings``: 0.8 kg is written as setting 1, 1.8 kg as
    # setting 2 (the published batons), any other mass as a ``MassX.Ykg`` folder with sets 1 and 2.
    masses: tuple[float, ...] = ()
    seed: int = 0  # everything is a deterministic function of the seed
    rate_hz: float = RATE_HZ  # sample rate of the written CSVs [Hz]
    trial_spread: float = 0.08  # relative trial-to-trial variation of the style parameters [-]
    # Grip of the giver while carrying alone: grip_base + grip_per_weight * m g, times the style's margin.
    grip_base: float = 8.6  # [N]
    grip_per_weight: float = 1.33  # [N/N]; 0.8 kg -> ≈19 N (sample: 18–20 N), 1.8 kg -> ≈32 N
    grip_margin: tuple[float, float] = (0.8, 1.25)  # giver's multiplier on the hold grip [-]
    grip_load_coupling: float = 0.6  # exponent on the inertial load factor |g + a| / g of the hold grip [-]
    grip_unload_ratio: float = 0.3  # grip follows load decreases (|g + a| < g) only by this fraction [-]
    # The transfer (taker's load share 0 -> 1 at a trapezoidal rate).
    transfer_time: float = 0.80  # at 0.8 kg [s] (sample: ≈0.7 s from the first load to the full load)
    transfer_time_per_kg: float = 0.25  # extra transfer time per kg above 0.8 kg [s/kg]
    reach_time_per_kg: float = 0.15  # extra reach time per kg above 0.8 kg [s/kg] (slower motion; estimate)
    transfer_speed: tuple[float, float] = (0.8, 1.25)  # taker's multiplier on the transfer time [-]
    release_share: tuple[float, float] = (0.55, 0.8)  # giver's share s0 at which the grip reaches 0 [-]
    anticipation: tuple[float, float] = (0.02, 0.14)  # giver's lead of the release over the share [s]
    touch_lead: tuple[float, float] = (0.06, 0.18)  # taker's touch before the load transfer starts [s]
    reaction: float = 0.04  # the giver's release starts at least this long after the taker's touch [s]
    contact_delay: float = 0.03  # from the touch to the taker's fingers closing [s]
    # The taker's grip: hold * sat((s - taker_offset) / taker_gain_share), plus a contact grip.
    taker_hold_grip: tuple[float, float] = (28.0, 42.0)  # at 0.8 kg [N] (sample: 32–38 N)
    taker_hold_per_kg: float = 14.0  # extra taker hold grip per kg above 0.8 kg [N/kg]
    taker_offset: tuple[float, float] = (0.0, 0.12)  # share before the taker's grip follows the load [-]
    taker_gain_share: tuple[float, float] = (0.6, 0.85)  # share over which it reaches the hold level [-]
    contact_grip: tuple[float, float] = (1.0, 3.0)  # taker's grip while first grasping [N]
    # Interaction forces.
    push: tuple[float, float] = (0.3, 2.5)  # taker's push along -z at contact, at 0.8 kg [N] (sample ≈1.7 N)
    pull: tuple[float, float] = (0.0, 1.0)  # taker's pull along +z during the transfer [N]
    shear_giver: float = 0.28  # Fy = -shear_giver * m (g + a_y) in the giver-only hold [-] (sample: -2.2 N)
    shear_taker: float = 0.55  # Fy = +shear_taker * m (g + a_y) in the taker-only hold [-] (sample: +4.3 N)
    # The motion.
    reach_time: tuple[float, float] = (0.9, 1.4)  # giver's reach [s]
    reach_distance: tuple[float, float] = (0.2, 0.4)  # along the handover [m]
    reach_lift: tuple[float, float] = (0.1, 0.35)  # upwards [m]
    withdraw_time: tuple[float, float] = (0.8, 1.4)  # taker's withdrawal [s]
    withdraw_distance: tuple[float, float] = (0.2, 0.4)  # along the handover [m]
    withdraw_drop: tuple[float, float] = (0.1, 0.3)  # downwards [m]
    p_regrasp: float = 0.3  # per trial: the giver first puts the baton down and picks it up again [-]
    p_putdown: float = 0.3  # per trial: the taker puts the baton down before the recording ends [-]
    # Sensors.
    grip_noise: float = 0.12  # grip channels, before quantisation at 0.136 N [N]
    idle_offset: tuple[float, float] = (0.1, 0.4)  # grip reading with nobody holding, per trial [N]
    force_noise: tuple[float, float] = (0.03, 0.09)  # interaction force noise, per trial and channel [N]
    torque_noise: float = 0.002  # interaction torque noise [N·m]
    bias_force: float = 0.25  # interaction force offset with nobody holding, per trial (std) [N]
    bias_torque: float = 0.01  # interaction torque offset with nobody holding, per trial (std) [N·m]


def _validate(config: SynthConfig) -> None:
    if isinstance(config.seed, bool) or not isinstance(config.seed, int) or config.seed < 0:
        raise ValueError(f"seed: expected an integer >= 0, got {config.seed!r}")
    if config.pairs < 1:
        raise ValueError(f"pairs: must be >= 1, got {config.pairs}")
    if config.per_set < 1:
        raise ValueError(f"per_set: must be >= 1, got {config.per_set}")
    bad = [s for s in config.settings if s not in SETTING_MASS_KG]
    if bad or not config.settings:
        raise ValueError(f"settings: expected some of {sorted(SETTING_MASS_KG)}, got {list(config.settings)}")
    if not all(isinstance(m, int | float) and 0.2 <= m <= 5.0 for m in config.masses):
        raise ValueError(f"masses: expected masses in [0.2, 5] kg, got {list(config.masses)}")
    if len({round(m, 6) for m in config.masses}) != len(config.masses):
        raise ValueError(f"masses: repeated weight class in {list(config.masses)}")
    if not config.rate_hz > 0:
        raise ValueError(f"rate_hz: must be > 0, got {config.rate_hz}")
    for f in dc.fields(config):
        v = getattr(config, f.name)
        if isinstance(v, tuple) and f.name not in ("settings", "masses") and (len(v) != 2 or v[0] > v[1]):
            raise ValueError(f"{f.name}: expected (low, high) with low <= high, got {v}")


# --- smooth building blocks -------------------------------------------------------------------------------


def _mj(u: np.ndarray) -> np.ndarray:
    """Minimum-jerk position profile on [0, 1] (0 before, 1 after)."""
    u = np.clip(u, 0.0, 1.0)
    return u**3 * (10 - 15 * u + 6 * u**2)


def _mj_acc(u: np.ndarray) -> np.ndarray:
    """Second derivative of :func:`_mj` with respect to u (0 outside (0, 1))."""
    inside = (u > 0) & (u < 1)
    return np.where(inside, 60 * u - 180 * u**2 + 120 * u**3, 0.0)


def _ramp(u: np.ndarray, edge: float = 0.25) -> np.ndarray:
    """Trapezoidal-velocity profile on [0, 1]: constant acceleration for ``edge`` of the time at each end."""
    u = np.clip(u, 0.0, 1.0)
    v = 1.0 / (1.0 - edge)
    return np.where(
        u < edge,
        0.5 * v * u * u / edge,
        np.where(u > 1.0 - edge, 1.0 - 0.5 * v * (1.0 - u) ** 2 / edge, v * (u - 0.5 * edge)),
    )


def _softplus(x: np.ndarray, beta: float) -> np.ndarray:
    return np.logaddexp(0.0, beta * x) / beta


def _sat(x: np.ndarray, beta: float = 8.0) -> np.ndarray:
    """Smooth clip of x to [0, 1]."""
    return _softplus(x, beta) - _softplus(x - 1.0, beta)


def _bump(x: np.ndarray) -> np.ndarray:
    return np.exp(-0.5 * x * x)


def _drift(rng: np.random.Generator, tau: np.ndarray, amplitude: float, n: int = 3) -> np.ndarray:
    """Slow random drift: a few sinusoids between 0.2 and 2 Hz with random phases."""
    f = rng.uniform(0.2, 2.0, n)
    ph = rng.uniform(0, 2 * np.pi, n)
    a = rng.normal(0, amplitude / math.sqrt(n), n)
    return (a[:, None] * np.sin(2 * np.pi * f[:, None] * tau[None, :] + ph[:, None])).sum(axis=0)


def _quantise(x: np.ndarray, step: np.ndarray | float, offset: np.ndarray | float) -> np.ndarray:
    return offset + np.round((x - offset) / step) * step


# --- participants and trials ------------------------------------------------------------------------------


def _uniform(rng: np.random.Generator, bounds: tuple[float, float]) -> float:
    return float(rng.uniform(bounds[0], bounds[1]))


def _participant_style(config: SynthConfig, pair: int, participant: int) -> dict[str, float]:
    """One participant's style, used whenever they give or take (deterministic in seed, pair, participant)."""
    rng = np.random.default_rng([config.seed, pair, participant, 7])
    c = config
    return {
        "grip_margin": _uniform(rng, c.grip_margin),
        "release_share": _uniform(rng, c.release_share),
        "anticipation": _uniform(rng, c.anticipation),
        "transfer_speed": _uniform(rng, c.transfer_speed),
        "touch_lead": _uniform(rng, c.touch_lead),
        "taker_hold": _uniform(rng, c.taker_hold_grip),
        "taker_offset": _uniform(rng, c.taker_offset),
        "taker_gain_share": _uniform(rng, c.taker_gain_share),
        "contact_grip": _uniform(rng, c.contact_grip),
        "push": _uniform(rng, c.push),
        "pull": _uniform(rng, c.pull),
        "reach_time": _uniform(rng, c.reach_time),
        "reach_distance": _uniform(rng, c.reach_distance),
        "reach_lift": _uniform(rng, c.reach_lift),
        "withdraw_time": _uniform(rng, c.withdraw_time),
        "withdraw_distance": _uniform(rng, c.withdraw_distance),
        "withdraw_drop": _uniform(rng, c.withdraw_drop),
        "heading": float(rng.uniform(0, 2 * np.pi)),
    }


@dc.dataclass
class _Trial:
    """Every scalar of one synthetic handover (times [s] relative to the onset of the load transfer)."""

    mass: float
    hold_grip: float
    coupling: float
    unload_ratio: float
    transfer_time: float
    release_share: float
    anticipation: float
    touch: float
    contact_delay: float
    taker_hold: float
    taker_offset: float
    taker_gain_share: float
    contact_grip: float
    push: float
    push_time: float
    push_width: float
    pull: float
    knock: np.ndarray  # (6,) lateral/torque knock at contact [N, N·m]
    transfer_moment: np.ndarray  # (6,) torques while both hold (peak at half share) [N·m]
    shear_giver: float
    shear_taker: float
    tilt: np.ndarray  # (6,) cross-talk of the static shear Fy into each channel [-, m]
    held_moment: np.ndarray  # (6,) offset per held weight [N/N, N·m/N]
    reach_end: float
    reach_time: float
    reach: np.ndarray  # (3,) reach displacement (x lateral, y up, z along) [m]
    withdraw_start: float
    withdraw_time: float
    withdraw: np.ndarray  # (3,) [m]
    wobble: tuple[float, float, float]  # lateral wobble amplitude [m], frequency [Hz], phase [rad]
    taker_relax: float = 0.0  # fraction of the taker's hold grip relaxed over the seconds after [-]
    heading: float = 0.0  # direction of the handover in the motion-capture frame [rad]
    regrasp: tuple[float, float] | None = None  # (put down, pick up) times [s]
    putdown: float | None = None  # taker puts the baton down at this time [s]


def _jit(rng: np.random.Generator, value: float, spread: float) -> float:
    return float(value * (1.0 + spread * np.clip(rng.standard_normal(), -2.5, 2.5)))


def _draw_trial(
    config: SynthConfig, rng: np.random.Generator, giver: dict, taker: dict, mass: float
) -> _Trial:
    """One trial's parameters, drawn around the giver's and taker's styles, for a baton of ``mass`` [kg].

    Long for a reason: it is one ``_Trial(...)`` call whose keyword arguments are drawn in the order they are
    written, and that order is the random stream's (the same seed writes the same files), so each draw stays
    beside the field it fills.
    """
    c, sp = config, config.trial_spread
    weight = mass * GRAVITY
    extra_kg = mass - 0.8
    touch = -max(0.02, taker["touch_lead"] + 0.02 * rng.standard_normal())
    # Anticipation is bounded by the touch: the giver starts to let go only once the taker has made contact.
    anticipation = min(giver["anticipation"] + 0.02 * float(rng.standard_normal()), -touch - c.reaction)
    push_scale = math.sqrt(mass / 0.8)
    reach_end = touch + rng.uniform(-0.05, 0.1)
    transfer = _jit(rng, (c.transfer_time + c.transfer_time_per_kg * extra_kg) * taker["transfer_speed"], sp)
    return _Trial(
        mass=mass,
        hold_grip=_jit(rng, (c.grip_base + c.grip_per_weight * weight) * giver["grip_margin"], sp),
        coupling=c.grip_load_coupling,
        unload_ratio=c.grip_unload_ratio,
        transfer_time=transfer,
        release_share=float(np.clip(giver["release_share"] + 0.04 * rng.standard_normal(), 0.4, 0.95)),
        anticipation=anticipation,
        touch=touch,
        contact_delay=c.contact_delay,
        taker_hold=_jit(rng, taker["taker_hold"] + c.taker_hold_per_kg * extra_kg, sp),
        taker_offset=float(np.clip(taker["taker_offset"] + 0.02 * rng.standard_normal(), 0.0, 0.3)),
        taker_gain_share=_jit(rng, taker["taker_gain_share"], sp),
        contact_grip=_jit(rng, taker["contact_grip"], 2 * sp),
        push=_jit(rng, taker["push"] * push_scale, 2 * sp),
        push_time=touch + rng.uniform(0.2, 0.32),  # sample: knock at -0.36 s, push peak at -0.07 s
        push_width=rng.uniform(0.05, 0.09),
        pull=max(0.0, _jit(rng, taker["pull"] * push_scale, 2 * sp)),
        knock=rng.normal(0, 1, 6) * np.array([0.25, 0.15, 0.0, 0.04, 0.03, 0.03]) * push_scale,
        # Sample: Tx dips by ≈0.15 N·m and Ty rises by ≈0.08 N·m around the crossing.
        transfer_moment=np.array(
            [0.0, 0.0, 0.0, rng.normal(-0.1, 0.05), rng.normal(0.06, 0.04), rng.normal(0.0, 0.02)]
        )
        * (mass / 0.8),
        shear_giver=_jit(rng, c.shear_giver, sp / 2),
        shear_taker=_jit(rng, c.shear_taker, sp / 2),
        # Fit to the sample: Fx ≈ 0.17 Fy + 0.009 W, Tx ≈ 0.011 Fy + 0.0145 W, Tz ≈ -0.015 Fy + 0.0046 W.
        tilt=np.array([0.17, 0.0, 0.15, 0.011, 0.0, -0.015]) * rng.uniform(0.6, 1.4, 6)
        + rng.normal(0, 1, 6) * np.array([0.04, 0.0, 0.04, 0.003, 0.003, 0.003]),
        held_moment=np.array([0.009, 0.0, 0.0, 0.0145, 0.0, 0.0046]) * rng.uniform(0.6, 1.4, 6)
        + rng.normal(0, 1, 6) * np.array([0.005, 0.0, 0.0, 0.002, 0.001, 0.002]),
        reach_end=reach_end,
        reach_time=_jit(rng, giver["reach_time"] + c.reach_time_per_kg * extra_kg, sp),
        reach=np.array(
            [
                0.03 * rng.standard_normal(),
                _jit(rng, giver["reach_lift"], sp),
                _jit(rng, giver["reach_distance"], sp),
            ]
        ),
        withdraw_start=transfer * rng.uniform(0.75, 1.0),
        withdraw_time=_jit(rng, taker["withdraw_time"], sp),
        withdraw=np.array(
            [
                0.03 * rng.standard_normal(),
                -_jit(rng, taker["withdraw_drop"], sp),
                _jit(rng, taker["withdraw_distance"], sp),
            ]
        ),
        wobble=(rng.uniform(0.002, 0.007), rng.uniform(0.5, 1.5), rng.uniform(0, 2 * np.pi)),
        taker_relax=rng.uniform(0.0, 0.2),
    )


def _motion(tr: _Trial, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Baton position offset (T, 3) [m] and acceleration (T, 3) [m/s²] in I (x lateral, y up, z along)."""
    pos = np.zeros((len(tau), 3))
    acc = np.zeros((len(tau), 3))
    start = tr.reach_end - tr.reach_time
    if tr.regrasp is not None:
        start = max(start, tr.regrasp[1] + 0.1)
    pieces = [(start, tr.reach_end - start, tr.reach), (tr.withdraw_start, tr.withdraw_time, tr.withdraw)]
    for t0, dur, disp in pieces:
        u = (tau - t0) / dur
        pos += _mj(u)[:, None] * disp
        acc += (_mj_acc(u) / dur**2)[:, None] * disp
    amp, freq, phase = tr.wobble
    w = 2 * np.pi * freq
    pos[:, 0] += amp * np.sin(w * tau + phase)
    acc[:, 0] += -amp * w * w * np.sin(w * tau + phase)
    return pos, acc


def _envelopes(tr: _Trial, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(giver holds, taker may hold) factors in [0, 1] (baton resting on the table when 0), shape (T,)."""
    giver = np.ones_like(tau)
    if tr.regrasp is not None:
        down, up = tr.regrasp
        giver = 1.0 - _mj((tau - down) / 0.2) + _mj((tau - up) / 0.25)  # sample: ≈0.2 s down, ≈0.3 s up
    taker = np.ones_like(tau)
    if tr.putdown is not None:
        taker = 1.0 - _mj((tau - tr.putdown) / 0.25)
    return giver, taker


def _clean_grips(tr: _Trial, tau: np.ndarray, acc: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Noise-free (giver, taker) grips [N] at times ``tau``."""
    if acc is None:
        acc = _motion(tr, tau)[1]
    giver_env, taker_env = _envelopes(tr, tau)
    load = np.sqrt((GRAVITY + acc[:, 1]) ** 2 + acc[:, 0] ** 2 + acc[:, 2] ** 2) / GRAVITY
    share = _ramp(tau / tr.transfer_time)
    giver_share = _ramp((tau + tr.anticipation) / tr.transfer_time)
    release = _softplus(1.0 - giver_share / tr.release_share, 25.0)
    overshoot = 1.0
    if tr.regrasp is not None:  # grip overshoot while lifting the baton again (sample: 22.9 N peak)
        x = tau - tr.regrasp[1]
        overshoot = 1.0 + 0.2 * np.where(x > 0, np.exp(-x / 0.3) * (1 - np.exp(-x / 0.05)), 0.0)
    # Grip-load coupling: people raise their grip with the inertial load, and lower it less readily.
    load = 1.0 + np.maximum(load - 1.0, 0.0) + tr.unload_ratio * np.minimum(load - 1.0, 0.0)
    giver = tr.hold_grip * load**tr.coupling * release * giver_env * overshoot
    # Saturating linear law in the share, exactly 0 before the transfer starts.
    rest = _sat(np.array(-tr.taker_offset / tr.taker_gain_share), 6.0)
    follow = (_sat((share - tr.taker_offset) / tr.taker_gain_share, 6.0) - rest) / (1.0 - rest)
    contact = tr.contact_grip * _mj((tau - tr.touch - tr.contact_delay) / 0.2) * (1.0 - follow)
    taker_load = 1.0 + (load**tr.coupling - 1.0) * share
    # After taking the load the taker slowly relaxes the grip (sample: 37 N peak, ≈30 N two seconds later).
    relax = 1.0 - tr.taker_relax * (1.0 - np.exp(-np.maximum(tau - tr.transfer_time, 0.0) / 1.0))
    taker = (tr.taker_hold * follow * taker_load * relax + contact) * taker_env
    return giver, taker


def _crossing_time(tr: _Trial) -> float:
    """Time [s] of the noise-free grip crossing (giver falling through the taker's rising grip)."""
    tau = np.arange(-0.4, 2.0 * tr.transfer_time + 0.5, 1e-3)
    g, k = _clean_grips(tr, tau)
    d = g - k
    idx = np.flatnonzero((d[:-1] > 0) & (d[1:] <= 0) & (g[1:] > GRIP_THRESHOLD))
    if len(idx) == 0:  # cannot happen with the configured ranges; be loud if someone widens them too far
        raise ValueError(
            "SynthConfig: the grips of a trial never cross; check release_share and taker_hold_grip"
        )
    i = idx[-1]
    return float(tau[i] + 1e-3 * d[i] / (d[i] - d[i + 1]))


def _draw_events(
    config: SynthConfig, tr: _Trial, rng: np.random.Generator, t_cross: float, t_start: float, t_end: float
) -> None:
    """Draw the trial's regrasp and put-down (times [s]; None if drawn but out of the recording), in place."""
    if rng.uniform() < config.p_regrasp:
        pick = t_cross - rng.uniform(1.45, 2.0)
        tr.regrasp = (max(t_start + 0.2, pick - rng.uniform(0.8, 1.3)), pick)
        if tr.regrasp[0] >= pick - 0.3:
            tr.regrasp = None
    if rng.uniform() < config.p_putdown:
        tr.putdown = max(tr.withdraw_start + tr.withdraw_time + 0.2, t_cross + rng.uniform(1.8, 2.8))
        if tr.putdown > t_end:
            tr.putdown = None


def _interaction_wrench(
    config: SynthConfig,
    tr: _Trial,
    rng: np.random.Generator,
    tau: np.ndarray,
    acc: np.ndarray,
    share: np.ndarray,
    envelopes: tuple[np.ndarray, np.ndarray],
    carried: tuple[np.ndarray, np.ndarray],
) -> np.ndarray:
    """The (T, 6) interaction wrench [N, N·m] in I: shear, tilt, push, pull, knock, drift, bias, noise,
    quantised."""
    giver_env, taker_env = envelopes
    carried_giver, carried_taker = carried
    n = len(tau)
    m = tr.mass
    fy = m * (GRAVITY + acc[:, 1]) * (tr.shear_taker * carried_taker - tr.shear_giver * carried_giver)
    fz = m * acc[:, 2] * (tr.shear_taker * carried_taker - tr.shear_giver * carried_giver)
    fx = m * acc[:, 0] * (tr.shear_taker * carried_taker - tr.shear_giver * carried_giver)
    held = m * GRAVITY * (carried_giver + carried_taker)
    wrench = fy[:, None] * tr.tilt[None, :] + held[:, None] * tr.held_moment[None, :]
    wrench[:, 1] += fy
    wrench[:, 0] += fx
    wrench[:, 2] += fz
    wrench[:, 2] -= tr.push * _bump((tau - tr.push_time) / tr.push_width)
    wrench[:, 2] += tr.pull * 4.0 * share * (1.0 - share) * taker_env
    both = (4.0 * share * (1.0 - share) * giver_env * taker_env) ** 2
    wrench += both[:, None] * tr.transfer_moment[None, :]
    knock = _bump((tau - tr.touch - 0.04) / 0.05) - 0.6 * _bump((tau - tr.touch - 0.14) / 0.07)
    wrench += knock[:, None] * tr.knock[None, :]
    hold_any = np.clip(giver_env + carried_taker, 0, 1)
    for c in range(6):
        force = c < 3
        wrench[:, c] += _drift(rng, tau, (0.08 if force else 0.004)) * hold_any
        wrench[:, c] += rng.normal(0, config.bias_force if force else config.bias_torque)
        sigma = rng.uniform(*config.force_noise) if force else config.torque_noise
        wrench[:, c] += rng.normal(0, sigma, n)
    return _quantise(wrench, _Q_INTERACTION, rng.uniform(0, 1, 6) * _Q_INTERACTION)


def _handle_reading(
    config: SynthConfig,
    rng: np.random.Generator,
    tau: np.ndarray,
    grip: np.ndarray,
    carried: np.ndarray,
    m: float,
) -> np.ndarray:
    """The (T, 6) handle sensor table of one hand: its grip [N] (on -z) and the share ``carried`` of the
    baton's mass ``m`` [kg] it bears, with offset, drift, noise, quantised."""
    n = len(tau)
    idle = rng.uniform(*config.idle_offset)
    reading = grip + idle + _drift(rng, tau, 0.8) * np.clip(grip / 10.0, 0, 1)  # physiological
    reading = reading + rng.normal(0, config.grip_noise, n)
    out = np.zeros((n, 6))
    out[:, 2] = -reading
    load = m * GRAVITY * carried
    out[:, 0] = load * rng.uniform(-0.1, 0.2) + rng.normal(0, 0.03, n)
    out[:, 1] = load * rng.uniform(0.1, 0.25) + rng.normal(0, 0.03, n)
    out[:, 3:] = (load[:, None] * rng.uniform(-0.03, 0.05, 3)) + rng.normal(0, 0.002, (n, 3))
    return _quantise(out, _Q_HANDLE, rng.uniform(0, 1, 6) * _Q_HANDLE)


def _baton_pose(tr: _Trial, rng: np.random.Generator, tau: np.ndarray, pos: np.ndarray) -> np.ndarray:
    """The (T, 7) baton pose table: position [m] and quaternion in the motion-capture frame (z up), from
    near the giver along the trial's heading."""
    n = len(tau)
    heading = tr.heading
    along = np.array([math.cos(heading), math.sin(heading), 0.0])
    lateral = np.array([-math.sin(heading), math.cos(heading), 0.0])
    start = np.array([-0.25, -0.45, 0.82]) - 0.5 * (tr.reach[2] + tr.withdraw[2]) * along
    xyz = start + pos[:, 2:3] * along + pos[:, 0:1] * lateral + pos[:, 1:2] * np.array([0.0, 0.0, 1.0])
    angles = 0.5 * np.stack([np.full(n, 0.3 * tr.tilt[2]), 0.02 * np.sin(tau), 0.01 * pos[:, 2]], axis=1)
    quat = np.concatenate([angles, -np.sqrt(1.0 - (angles**2).sum(axis=1, keepdims=True))], axis=1)
    return np.concatenate([xyz + rng.normal(0, 2e-4, (n, 3)), quat], axis=1)


def _render(config: SynthConfig, tr: _Trial, rng: np.random.Generator) -> dict[str, np.ndarray]:
    """The four CSV tables of one handover (rows at config.rate_hz, crossing near row 400)."""
    t_cross = _crossing_time(tr)
    n, dt = _ROWS, 1.0 / config.rate_hz
    shift = rng.uniform(-1.0, 1.0)
    tau = t_cross + (np.arange(n) - _CROSSING_ROW + shift) * dt
    _draw_events(config, tr, rng, t_cross, tau[0], tau[-1])
    pos, acc = _motion(tr, tau)
    grip_giver, grip_taker = _clean_grips(tr, tau, acc)
    giver_env, taker_env = _envelopes(tr, tau)
    share = _ramp(tau / tr.transfer_time)
    carried_giver = giver_env * (1.0 - share)
    carried_taker = taker_env * share
    envelopes, carried = (giver_env, taker_env), (carried_giver, carried_taker)
    wrench = _interaction_wrench(config, tr, rng, tau, acc, share, envelopes, carried)
    giver = _handle_reading(config, rng, tau, grip_giver, carried_giver, tr.mass)
    taker = _handle_reading(config, rng, tau, grip_taker, carried_taker, tr.mass)
    pose = _baton_pose(tr, rng, tau, pos)
    return {INTERACTION_FILE: wrench, GIVER_FILE: giver, TAKER_FILE: taker, POSE_FILE: pose}


def draw_handover_trial(
    config: SynthConfig, pair: int, set_number: int, reverse: bool, index: int, mass_kg: float | None = None
) -> tuple[_Trial, np.random.Generator]:
    """Every scalar of the handover :func:`synthesize_handover` writes for these arguments, and the random
    stream its rendering goes on to draw from (the recording's noise, offsets and events)."""
    setting = (set_number + 1) // 2 if mass_kg is None else 0
    mass = SETTING_MASS_KG[setting] if mass_kg is None else float(mass_kg)
    giver_p, taker_p = (2, 1) if reverse else (1, 2)
    giver = _participant_style(config, pair, giver_p)
    taker = _participant_style(config, pair, taker_p)
    key = [config.seed, pair, set_number, int(reverse), index]
    if mass_kg is not None:
        key.append(round(mass * 1000))
    rng = np.random.default_rng(key)
    trial = _draw_trial(config, rng, giver, taker, mass)
    if setting == 3:  # giver's vision impaired: later, less anticipatory release
        trial.anticipation -= 0.05
    trial.heading = giver["heading"] + (math.pi if reverse else 0.0)
    if reverse:
        # The sensor's shear asymmetry belongs to the baton's halves, not to the roles: participant 2 now
        # holds the half whose hold reads +0.55·m·g forward. The data set sign-transforms reverse recordings
        # (all six components) into the giver->taker sense, so the giver-only hold reads -0.55·m·g and the
        # taker-only hold +0.28·m·g there; the tared rise is the same.
        trial.shear_giver, trial.shear_taker = trial.shear_taker, trial.shear_giver
    return trial, rng


def synthesize_handover(
    config: SynthConfig,
    pair: int,
    set_number: int,
    reverse: bool,
    index: int,
    mass_kg: float | None = None,
) -> dict[str, np.ndarray]:
    """The four CSV tables (name -> (801, 6 or 7) array) of one synthetic handover, deterministically.

    Args:
        config: the generator's configuration.
        pair: pair number (1-based).
        set_number: Handovers@RPL set (setting k has sets 2k-1 and 2k; a weight class has sets 1 and 2).
        reverse: participant 2 gives (the data set's ``handovers_reverse``).
        index: the handover's index within its set and direction (0-based).
        mass_kg: baton mass [kg] of a weight class outside the published settings; None = the setting's
            (from ``set_number``). A weight class draws its own random stream (its mass in grams is part
            of the seed), so 0.8 kg as ``mass_kg`` differs from setting 1.

    Returns:
        {file name: table}: ``Wrench_interaction_saved.csv`` etc.; grip = −Fz of the handle tables.
    """
    trial, rng = draw_handover_trial(config, pair, set_number, reverse, index, mass_kg)
    return _render(config, trial, rng)


_PUBLISHED = {0.8: 1, 1.8: 2}  # weight class [kg] -> the published setting that holds it


def _classes(config: SynthConfig) -> list[tuple[str, int, float | None]]:
    """(class folder, setting, mass_kg or None for a setting's own) of every weight class to write."""
    if not config.masses:
        return [(f"Setting{k}", k, None) for k in sorted(set(config.settings))]
    out = []
    for m in sorted(config.masses):
        setting = _PUBLISHED.get(round(m, 6))
        out.append((f"Setting{setting}", setting, None) if setting else (mass_folder(m), 0, float(m)))
    return out


def _layout(config: SynthConfig) -> list[tuple[int, str, str, int, bool, str, float | None]]:
    """(pair, pair folder, class folder, set, reverse, zip stem, mass_kg or None) of every set file."""
    out = []
    for pair in range(1, config.pairs + 1):
        for class_folder, setting, mass in _classes(config):
            sets = (2 * setting - 1, 2 * setting) if setting else (1, 2)
            for k, set_number in enumerate(sets):
                folder = f"Pair{pair}" if pair != 13 else f"Pair13_part{k + 1}"
                for reverse in (False, True):
                    stem = f"handovers_{'reverse_' if reverse else ''}P{pair}_S{set_number}"
                    if pair == 1 and set_number == 1 and not reverse and setting == 1:
                        stem += "_new"  # as in the published data set
                    out.append((pair, folder, class_folder, set_number, reverse, stem, mass))
    return out


def _metadata(config: SynthConfig, pair: int) -> str:
    lines = [
        f"pair: {pair}",
        "source: gripmpc synthetic generator (gripmpc.data.synthetic), not a recording",
        f"seed: {config.seed}",
        "rate_hz: " + f"{config.rate_hz:g}",
    ]
    for participant in (1, 2):
        style = _participant_style(config, pair, participant)
        lines.append(
            f"participant {participant}: "
            + ", ".join(f"{k}={v:.3f}" for k, v in style.items() if k != "heading")
        )
    return "\n".join(lines) + "\n"


def write_synthetic(
    out: str | Path, config: SynthConfig | None = None, *, zipped: bool = False, progress: bool = True
) -> int:
    """Write a synthetic data set in the Handovers@RPL layout under ``out/dataset_pairwise/``.

    Args:
        out: output folder (created); gets ``dataset_pairwise/PairN/...`` and ``config.json``.
        config: what to generate (default: SynthConfig()).
        zipped: write ``handovers_*.zip`` files (as published) instead of extracted folders.
        progress: report progress on stderr (:class:`gripmpc.progress.Progress`: a bar on a terminal,
            a line every few seconds otherwise).

    Returns:
        Number of handovers written: pairs × weight classes (``masses``, else ``settings``) × 2 sets ×
        2 directions × per_set.

    Raises:
        ValueError: an invalid config field (named).
    """
    import json

    from gripmpc.progress import Progress

    config = config or SynthConfig()
    _validate(config)
    root = Path(out) / "dataset_pairwise"
    root.mkdir(parents=True, exist_ok=True)
    (Path(out) / "config.json").write_text(json.dumps(dc.asdict(config), indent=2) + "\n")
    layout = _layout(config)
    written = 0
    bar = Progress(len(layout) * config.per_set, "synth", "handover", enabled=progress)
    try:
        for pair in range(1, config.pairs + 1):
            for folder in sorted({f for p, f, *_ in layout if p == pair}):
                (root / folder).mkdir(exist_ok=True)
                (root / folder / "metadata.txt").write_text(_metadata(config, pair))
        for pair, folder, class_folder, set_number, reverse, stem, mass in layout:
            set_dir = root / folder / class_folder / f"Set{set_number}"
            set_dir.mkdir(parents=True, exist_ok=True)
            files = {}
            for i in range(config.per_set):
                tables = synthesize_handover(config, pair, set_number, reverse, i, mass)
                for name, table in tables.items():
                    header = POSE_HEADER if name == POSE_FILE else WRENCH_HEADER
                    fmt = "%.9f" if name == POSE_FILE else "%.6f"
                    files[f"{stem}/handover_{i + 1:03d}/{name}"] = format_table(header, table, fmt)
                written += 1
                bar.update()
            if zipped:
                buf = io.BytesIO()
                with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED, compresslevel=1) as zf:
                    for name, text in files.items():
                        zf.writestr(name, text)
                (set_dir / f"{stem}.zip").write_bytes(buf.getvalue())
            else:
                for name, text in files.items():
                    f = set_dir / name
                    f.parent.mkdir(parents=True, exist_ok=True)
                    f.write_text(text)
    finally:
        bar.close()
    log.info("wrote %d synthetic handovers under %s", written, root)
    return written
