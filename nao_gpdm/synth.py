"""Synthetic NAO joint recordings: the demo's default data and the tests' fixture.

Built to be hard on linear predictors the way real recordings are (METHOD.md §6),
not to be a sum of sinusoids. Model (all 26 ``BODY_JOINT_NAMES``, radians; hands an
opening ratio):

- **Strides that vary.** Cycle ``k`` lasts ``T_k = T (1 + STRIDE_PERIOD_CV z_k)``
  and has the amplitude factor ``a_k = 1 + STRIDE_AMPLITUDE_CV u_k``, with ``z``
  and ``u`` independent standard AR(1) sequences over the cycles (correlation
  :data:`STRIDE_CORRELATION`: a robot speeds up or slows down for a few strides,
  it does not flip every stride), clipped to 3 standard deviations. The phase is
  a monotone C1 interpolant (PCHIP) through the cycle boundaries ``(t_k, 2 pi k)``,
  so the gait's tempo changes smoothly within a stride; the amplitude factor and
  the stride's relative duration ``T_k / T`` are PCHIP in the phase through the
  middles of the cycles (so they hold still in a pause as the phase does).
  ``T`` is :data:`PERIODS_S`, the mean time between cycles while the motion runs.
  The start phase is seeded.
- **Pauses.** The side step stops in double support after each leg's step, for
  :data:`STEP_PAUSE_S` (uniform); the wave comes in bouts of :data:`WAVE_BOUT_WAVES`
  waves with the arm held for :data:`WAVE_PAUSE_S` between bouts. A pause is two
  equal phase knots, so the motion decelerates into it and the phase holds still.
- **Nonlinear couplings** (none of them a linear map of another joint):
  walk_forward: the knee's swing flexion grows as ``a^1.6`` while the hip's stride
  grows as ``a``; the ankle keeps the sole level (AnklePitch = -(HipPitch +
  KneePitch)) plus a one-sided push-off (``max(0, sin)^2``); the hip roll sway is
  a flattened sine (``tanh(2 sin phi)``: the weight rests on the stance leg) whose
  amplitude grows as ``(T_k / T)^1.5`` (slower strides shift the weight further),
  and the ankle roll counters it as ``-s (1 + 4 |s|)``; each shoulder pitch
  follows the opposite leg's hip pitch (counter-phase arm swing), the elbow flexes
  only as the arm swings forward (a softplus of the swing) and the forearm turns
  with the square of the swing.
  lateral_walk: each leg in turn lifts (compact bump in its half of the cycle, knee
  lift ``a^1.5``) and abducts (hip roll), the ankle rolling back as
  ``-r (1 + 1.5 |r|)``; the pelvis shifts the weight.
  hand_wave: right shoulder roll, elbow yaw/roll and wrist yaw wave; the shoulder
  roll runs into its joint limit on the larger waves and holds there; the elbow
  yaw turns with the square of the shoulder roll; the wrist yaw saturates
  (``tanh``).
- **Held joints** (:data:`HELD_JOINTS`): joints that do not take part in a motion
  stay exactly at the stance (:data:`STANCE`), so all they show is the sensor's
  jitter of one or two encoder counts: the head, wrists and hands while walking;
  head, arms and hands in the side step; everything but the waving arm while
  waving.
- Balance jerks: a Poisson process (mean one per :data:`JERK_INTERVAL_S`) of short
  (60-150 ms) Hann-shaped perturbations of 2-4 leg/arm joints, 0.02-0.06 rad.
- Then the true angles are clipped into the joint limits with a margin
  (:data:`LIMIT_MARGIN_RAD`), which is where the wave's shoulder holds; that is
  :func:`true_angles`. :func:`synthesize` reads them through the sensor: gaussian
  noise (:data:`SENSOR_NOISE_RAD`), rounding to the 12-bit encoder grid
  (:data:`ENCODER_STEP_RAD`, also applied to the hand ratio) staying inside the
  limits, and LHipYawPitch copied into RHipYawPitch (one motor).

How linear-friendly, measured (the ridge AR(p) of :mod:`nao_gpdm.baselines` fitted
on frames 0-499 of a shipped bag, RMSE 10 steps ahead on frames 500-999, the 23
default joints; the old sum-of-harmonics synthesiser -> this one): walk 0.0063 ->
0.0067 rad, side step 0.0065 -> 0.0196, wave 0.0046 -> 0.0179. Ten steps at 100 Hz
are 0.1 s, a tenth of a stride, too short for the stride variation to show; the
pauses and the limit hold are what a linear predictor cannot see coming.

The same seed gives identical bytes; another seed gives other noise, start phase,
strides, pauses and jerks.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np
from scipy.interpolate import PchipInterpolator

from nao_gpdm.joints import BODY_JOINT_NAMES, limits_arrays
from nao_gpdm.motion import Motion

MOTIONS: tuple[str, ...] = ("walk_forward", "lateral_walk", "hand_wave")

#: Mean time (s) from one cycle to the next while the motion runs (pauses included
#: for the side step, whose every step pauses; between the waves of a bout for the wave).
PERIODS_S: Mapping[str, float] = MappingProxyType(
    {"walk_forward": 1.0, "lateral_walk": 1.2, "hand_wave": 0.7}
)

#: Stride-to-stride variation: coefficient of variation of the period and the amplitude.
STRIDE_PERIOD_CV = 0.05
STRIDE_AMPLITUDE_CV = 0.08
#: Correlation of one stride's variation with the previous one's (AR(1) over strides).
STRIDE_CORRELATION = 0.5
#: Double-support pause after each side step (s, uniform).
STEP_PAUSE_S = (0.05, 0.2)
#: Waves per bout (uniform integers, inclusive) and the pause between bouts (s, uniform).
WAVE_BOUT_WAVES = (3, 5)
WAVE_PAUSE_S = (0.3, 0.9)

ENCODER_STEP_RAD = 2.0 * np.pi / 4096.0
#: Encoder read noise (rad) before rounding to the grid: half a count (0.00077 rad)
#: makes a still joint read its own count about 60 % of the time, the next one up or
#: down otherwise and two counts off in about 0.4 % of the frames, the one- or
#: two-count jitter of a physical NAO's still joints (METHOD.md §6).
SENSOR_NOISE_RAD = 0.5 * ENCODER_STEP_RAD
JERK_INTERVAL_S = 3.0
LIMIT_MARGIN_RAD = 0.02

_JERK_JOINTS: tuple[str, ...] = (
    "LHipRoll",
    "LHipPitch",
    "LAnklePitch",
    "LAnkleRoll",
    "RHipRoll",
    "RHipPitch",
    "RAnklePitch",
    "RAnkleRoll",
    "LShoulderRoll",
    "RShoulderRoll",
    "HeadPitch",
)

_WAVING_JOINTS: tuple[str, ...] = (
    "RShoulderPitch",
    "RShoulderRoll",
    "RElbowYaw",
    "RElbowRoll",
    "RWristYaw",
)

_ARMS: tuple[str, ...] = tuple(
    f"{side}{joint}"
    for side in "LR"
    for joint in ("ShoulderPitch", "ShoulderRoll", "ElbowYaw", "ElbowRoll", "WristYaw", "Hand")
)

#: Joints that hold still (at :data:`STANCE`, or the wave's raised-arm pose) in each motion.
HELD_JOINTS: Mapping[str, tuple[str, ...]] = MappingProxyType(
    {
        "walk_forward": ("HeadYaw", "HeadPitch", "LWristYaw", "LHand", "RWristYaw", "RHand"),
        "lateral_walk": ("HeadYaw", "HeadPitch", *_ARMS),
        "hand_wave": tuple(n for n in BODY_JOINT_NAMES if n not in _WAVING_JOINTS),
    }
)

#: Crouched NAO stance ("StandInit"-like), arms hanging slightly forward.
STANCE: Mapping[str, float] = MappingProxyType(
    {
        "HeadYaw": 0.0,
        "HeadPitch": 0.05,
        "LShoulderPitch": 1.45,
        "LShoulderRoll": 0.2,
        "LElbowYaw": -1.2,
        "LElbowRoll": -0.5,
        "LWristYaw": 0.0,
        "LHand": 0.3,
        "LHipYawPitch": 0.0,
        "LHipRoll": 0.0,
        "LHipPitch": -0.45,
        "LKneePitch": 0.9,
        "LAnklePitch": -0.45,
        "LAnkleRoll": 0.0,
        "RHipYawPitch": 0.0,
        "RHipRoll": 0.0,
        "RHipPitch": -0.45,
        "RKneePitch": 0.9,
        "RAnklePitch": -0.45,
        "RAnkleRoll": 0.0,
        "RShoulderPitch": 1.45,
        "RShoulderRoll": -0.2,
        "RElbowYaw": 1.2,
        "RElbowRoll": 0.5,
        "RWristYaw": 0.0,
        "RHand": 0.3,
    }
)

# Side-step arms, held at the sides as in Webots' SideStepLeft.
_SIDE_STEP_ARMS: Mapping[str, float] = MappingProxyType(
    {
        "LShoulderPitch": 1.6,
        "LShoulderRoll": 0.3,
        "LElbowYaw": -1.4,
        "LElbowRoll": -1.2,
        "RShoulderPitch": 1.6,
        "RShoulderRoll": -0.3,
        "RElbowYaw": 1.4,
        "RElbowRoll": 1.2,
    }
)

Pose = dict[str, np.ndarray]


@dataclass(frozen=True)
class _Rhythm:
    """How a motion's phase advances: cycles, their variation, and where it pauses."""

    period_s: float  # mean time between cycle starts, pauses included
    knots_per_cycle: int  # phase knots a cycle (2: a pause may follow each half)
    pause_s: tuple[float, float] = (0.0, 0.0)  # after every knot (uniform)
    bout: tuple[int, int] | None = None  # pause only after this many cycles (a bout)


_RHYTHMS: Mapping[str, _Rhythm] = MappingProxyType(
    {
        "walk_forward": _Rhythm(PERIODS_S["walk_forward"], 1),
        "lateral_walk": _Rhythm(PERIODS_S["lateral_walk"], 2, STEP_PAUSE_S),
        "hand_wave": _Rhythm(PERIODS_S["hand_wave"], 1, WAVE_PAUSE_S, WAVE_BOUT_WAVES),
    }
)


@dataclass(frozen=True)
class _Gait:
    """The phase (rad) and the stride's amplitude factor and relative duration at each frame."""

    phase: np.ndarray
    amplitude: np.ndarray
    duration: np.ndarray  # T_k / T


def _ar1(rng: np.random.Generator, n: int) -> np.ndarray:
    """A standard (unit-variance) AR(1) sequence with :data:`STRIDE_CORRELATION`, clipped at 3."""
    rho = STRIDE_CORRELATION
    shocks = rng.standard_normal(n)
    out = np.empty(n)
    out[0] = shocks[0]
    for k in range(1, n):
        out[k] = rho * out[k - 1] + np.sqrt(1.0 - rho**2) * shocks[k]
    return np.clip(out, -3.0, 3.0)


def _gait(t: np.ndarray, rhythm: _Rhythm, rng: np.random.Generator) -> _Gait:
    mean_pause = float(np.mean(rhythm.pause_s))
    if rhythm.bout is None:
        pause_per_cycle = rhythm.knots_per_cycle * mean_pause
    else:
        # A bout's pause, shared among its waves, is not part of the period.
        pause_per_cycle = 0.0
    active_s = rhythm.period_s - pause_per_cycle
    # Cycles from two before t = 0 (the seeded start phase) to two after the end.
    n_cycles = int(np.ceil((t[-1] - t[0]) / (0.6 * rhythm.period_s))) + 5
    periods = active_s * (1.0 + STRIDE_PERIOD_CV * _ar1(rng, n_cycles))
    amplitudes = 1.0 + STRIDE_AMPLITUDE_CV * _ar1(rng, n_cycles)
    start = float(t[0]) - (1.0 + rng.uniform()) * rhythm.period_s
    bout_left = int(rng.integers(rhythm.bout[0], rhythm.bout[1] + 1)) if rhythm.bout else 0
    times, phases = [start], [0.0]
    step = 2.0 * np.pi / rhythm.knots_per_cycle
    for k in range(n_cycles):
        for _ in range(rhythm.knots_per_cycle):
            times.append(times[-1] + periods[k] / rhythm.knots_per_cycle)
            phases.append(phases[-1] + step)
            if rhythm.bout is None and rhythm.pause_s[1] > 0:
                times.append(times[-1] + rng.uniform(*rhythm.pause_s))
                phases.append(phases[-1])
        if rhythm.bout is not None:
            bout_left -= 1
            if bout_left == 0:
                times.append(times[-1] + rng.uniform(*rhythm.pause_s))
                phases.append(phases[-1])
                bout_left = int(rng.integers(rhythm.bout[0], rhythm.bout[1] + 1))
    phase = PchipInterpolator(times, phases)(t)
    # Stride properties follow the phase, not the clock, so a pause holds them too.
    mid_cycle = 2.0 * np.pi * (np.arange(n_cycles) + 0.5)
    amplitude = PchipInterpolator(mid_cycle, amplitudes, extrapolate=True)(phase)
    duration = PchipInterpolator(mid_cycle, periods / active_s, extrapolate=True)(phase)
    return _Gait(phase, amplitude, duration)


def _bump(phase: np.ndarray, centre: float, sharpness: int) -> np.ndarray:
    """Raised-cosine bump in 0..1 peaking at ``centre`` once per cycle."""
    return ((1.0 + np.cos(phase - centre)) / 2.0) ** sharpness


def _window(phase: np.ndarray, centre: float, half_width: float) -> np.ndarray:
    """A C1 bump (cos^2) of ``half_width`` around ``centre`` each cycle, exactly 0 elsewhere."""
    offset = np.mod(phase - centre + np.pi, 2.0 * np.pi) - np.pi
    inside = np.abs(offset) < half_width
    return np.where(inside, np.cos(np.pi * offset / (2.0 * half_width)) ** 2, 0.0)


def _softplus(x: np.ndarray, width: float) -> np.ndarray:
    """A smooth ``max(0, x)`` with a knee ``width`` wide."""
    return width * np.logaddexp(0.0, x / width)


def _stance(n_frames: int) -> Pose:
    return {name: np.full(n_frames, value) for name, value in STANCE.items()}


def _leg_pitch(pose: Pose, side: str, hip: np.ndarray, knee: np.ndarray, push: np.ndarray) -> None:
    pose[f"{side}HipPitch"] = hip
    pose[f"{side}KneePitch"] = knee
    # The shank-foot angle cancels thigh and shank pitch so the sole stays level.
    pose[f"{side}AnklePitch"] = -(hip + knee) + push


def _walk_forward(gait: _Gait) -> Pose:
    phi, a = gait.phase, gait.amplitude
    pose = _stance(phi.size)
    for side, p in (("L", phi), ("R", phi + np.pi)):
        # Knee flexion peaks mid-swing (phase pi/2) and grows faster than the stride;
        # the hip reaches furthest forward (most negative) just before heel strike.
        knee = 0.9 + a**1.6 * 0.32 * _bump(p, np.pi / 2, 3) + 0.03 * a * np.sin(2 * p + 0.4)
        hip = -0.45 - a * (0.17 * np.cos(p - np.pi / 2 - 0.5) + 0.02 * np.cos(2 * p - 1.0))
        # Push-off only in late stance.
        push = 0.06 * a * np.maximum(0.0, np.sin(p + 0.9)) ** 2
        _leg_pitch(pose, side, hip, knee, push)
    # The weight rests on the stance leg (a flattened sine); longer strides sway further.
    sway = 0.065 * gait.duration**1.5 * np.tanh(2.0 * np.sin(phi)) / np.tanh(2.0)
    ankle = -sway * (1.0 + 4.0 * np.abs(sway))
    for side in "LR":
        pose[f"{side}HipRoll"] = sway
        pose[f"{side}AnkleRoll"] = ankle
    # The pelvis twists a little with each stride (one motor for both sides).
    pose["LHipYawPitch"] = -0.01 + 0.03 * a * np.sin(phi + 0.6)
    # Counter-phase arm swing: each arm follows the opposite leg's hip pitch; the
    # elbow flexes only while the arm is forward, the forearm turns with the swing's square.
    for side, other, sign in (("L", "R", 1.0), ("R", "L", -1.0)):
        swing = pose[f"{other}HipPitch"] - STANCE[f"{other}HipPitch"]
        forward = _softplus(-swing, 0.03)
        pose[f"{side}ShoulderPitch"] = 1.45 + 0.9 * swing
        pose[f"{side}ShoulderRoll"] = sign * (0.2 + 0.02 * a * np.sin(phi + 0.8 * sign))
        pose[f"{side}ElbowRoll"] = sign * (-0.45 - 1.4 * forward)
        pose[f"{side}ElbowYaw"] = sign * (-1.2 - 2.5 * swing**2)
    return pose


def _lateral_walk(gait: _Gait) -> Pose:
    phi, a = gait.phase, gait.amplitude
    pose = _stance(phi.size)
    for name, value in _SIDE_STEP_ARMS.items():
        pose[name] = np.full(phi.size, value)
    # The left leg steps in the first half of the cycle, the right leg closes in the
    # second; the phase pauses at 0 and pi, both feet down.
    for side, centre, sign in (("L", np.pi / 2, 1.0), ("R", 3 * np.pi / 2, -1.0)):
        lift = _window(phi, centre, np.pi / 2)
        knee = 0.9 + 0.22 * a**1.5 * lift
        hip = -0.45 - 0.11 * a * lift
        _leg_pitch(pose, side, hip, knee, 0.03 * a * lift**2)
        # Abduction of the lifted leg (positive LHipRoll / negative RHipRoll opens it),
        # peaking a little after the lift; the ankle rolls back so the foot lands flat.
        roll = sign * 0.2 * a * _window(phi, centre + 0.3, np.pi / 2 - 0.3)
        pose[f"{side}HipRoll"] = roll
        pose[f"{side}AnkleRoll"] = -roll * (1.0 + 1.5 * np.abs(roll))
    # The pelvis shifts the weight over the stance foot.
    shift = 0.04 * a * np.sin(phi - 0.4)
    for side in "LR":
        pose[f"{side}HipRoll"] = pose[f"{side}HipRoll"] + shift
        pose[f"{side}AnkleRoll"] = pose[f"{side}AnkleRoll"] - shift
    pose["LHipYawPitch"] = -0.01 + 0.02 * a * np.sin(phi + 1.2)
    return pose


def _hand_wave(gait: _Gait) -> Pose:
    phi, a = gait.phase, gait.amplitude
    pose = _stance(phi.size)
    pose["RShoulderPitch"] = -1.0 + 0.06 * a * np.sin(phi + 0.2)
    # The larger waves run into the shoulder roll's limit (0.314 rad, less the margin)
    # and hold there: the clip in true_angles does that.
    roll = a * (0.3 * np.sin(phi) + 0.05 * np.sin(2 * phi + 0.6))
    pose["RShoulderRoll"] = roll
    pose["RElbowYaw"] = 1.3 + 0.3 * a * np.sin(phi + 0.5) + 2.0 * roll**2
    pose["RElbowRoll"] = 0.75 + a * (0.35 * np.cos(phi + 0.3) + 0.08 * np.cos(2 * phi + 1.1))
    pose["RWristYaw"] = 0.3 * np.tanh(1.5 * a * np.sin(phi + 1.0))
    pose["RHand"] = np.full(phi.size, 0.9)
    pose["HeadYaw"] = np.full(phi.size, -0.2)
    pose["HeadPitch"] = np.full(phi.size, -0.1)
    return pose


_GENERATORS: Mapping[str, Callable[[_Gait], Pose]] = MappingProxyType(
    {
        "walk_forward": _walk_forward,
        "lateral_walk": _lateral_walk,
        "hand_wave": _hand_wave,
    }
)


def _add_jerks(pose: Pose, t: np.ndarray, rng: np.random.Generator) -> None:
    duration = float(t[-1] - t[0]) if t.size > 1 else 0.0
    start = float(t[0]) + rng.exponential(JERK_INTERVAL_S)
    while start < t[0] + duration:
        width = rng.uniform(0.06, 0.15)
        n_joints = int(rng.integers(2, 5))
        joints = rng.choice(len(_JERK_JOINTS), size=n_joints, replace=False)
        amplitudes = rng.uniform(0.02, 0.06, size=n_joints) * rng.choice([-1.0, 1.0], n_joints)
        inside = np.abs(t - start) < width / 2
        window = np.cos(np.pi * (t[inside] - start) / width) ** 2
        for j, amplitude in zip(joints, amplitudes):
            name = _JERK_JOINTS[j]
            pose[name][inside] += amplitude * window
        start += rng.exponential(JERK_INTERVAL_S)


def _check(motion: str, n_frames: int, rate_hz: float) -> tuple[int, float]:
    if motion not in _GENERATORS:
        raise ValueError(f"unknown motion {motion!r}; choose one of {', '.join(MOTIONS)}")
    if isinstance(n_frames, bool) or int(n_frames) != n_frames or n_frames < 1:
        raise ValueError(f"n_frames must be a positive integer, got {n_frames!r}")
    rate_hz = float(rate_hz)
    if not np.isfinite(rate_hz) or rate_hz <= 0:
        raise ValueError(f"rate_hz must be positive, got {rate_hz}")
    return int(n_frames), rate_hz


def _true_positions(motion: str, t: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """The true angles (frames x 26, body order), inside the limits less the margin."""
    gait = _gait(t, _RHYTHMS[motion], rng)
    pose = _GENERATORS[motion](gait)
    # Own copies: a generator may store one array under several joints (the sway).
    pose = {name: np.array(np.broadcast_to(pose[name], t.shape)) for name in BODY_JOINT_NAMES}
    _add_jerks(pose, t, rng)
    positions = np.column_stack([pose[name] for name in BODY_JOINT_NAMES])
    lower, upper, _ = limits_arrays(BODY_JOINT_NAMES)
    positions = np.clip(positions, lower + LIMIT_MARGIN_RAD, upper - LIMIT_MARGIN_RAD)
    left = BODY_JOINT_NAMES.index("LHipYawPitch")
    positions[:, BODY_JOINT_NAMES.index("RHipYawPitch")] = positions[:, left]
    return positions


def true_angles(motion: str, n_frames: int = 1000, rate_hz: float = 100.0, seed: int = 0) -> Motion:
    """The true joint angles of ``motion`` before any sensor reads them (no noise, no grid).

    What a controller would command to play the motion (``bags/record_sim.py``
    sends it to the kinematic sim); :func:`synthesize` with the same arguments reads
    exactly these angles through the encoders.

    Raises:
        ValueError: an unknown motion, ``n_frames`` not a positive integer, or
            ``rate_hz`` not positive.
    """
    n_frames, rate_hz = _check(motion, n_frames, rate_hz)
    rng = np.random.default_rng(seed)
    t = np.arange(n_frames) / rate_hz
    positions = _true_positions(motion, t, rng)
    return Motion(BODY_JOINT_NAMES, positions, t, source=f"synth-true:{motion}:seed={seed}")


def synthesize(motion: str, n_frames: int = 1000, rate_hz: float = 100.0, seed: int = 0) -> Motion:
    """A synthetic NAO recording of ``motion`` (one of :data:`MOTIONS`), all 26 joints.

    Raises:
        ValueError: as :func:`true_angles`.
    """
    n_frames, rate_hz = _check(motion, n_frames, rate_hz)
    rng = np.random.default_rng(seed)
    t = np.arange(n_frames) / rate_hz
    positions = _true_positions(motion, t, rng)
    positions = positions + rng.normal(0.0, SENSOR_NOISE_RAD, size=positions.shape)
    # Round to the encoder grid, then keep the result on-grid and inside the limits.
    lower, upper, _ = limits_arrays(BODY_JOINT_NAMES)
    steps = np.round(positions / ENCODER_STEP_RAD)
    steps = np.clip(steps, np.ceil(lower / ENCODER_STEP_RAD), np.floor(upper / ENCODER_STEP_RAD))
    positions = steps * ENCODER_STEP_RAD
    left = BODY_JOINT_NAMES.index("LHipYawPitch")
    positions[:, BODY_JOINT_NAMES.index("RHipYawPitch")] = positions[:, left]
    return Motion(BODY_JOINT_NAMES, positions, t, source=f"synth:{motion}:seed={seed}")
