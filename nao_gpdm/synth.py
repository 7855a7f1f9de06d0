"""Synthetic NAO joint recordings: the demo's default data and the tests' fixture.

Model (all 26 ``BODY_JOINT_NAMES``, radians; hands an opening ratio):

- A gait or wave phase ``phi = 2 pi t / T + phi0`` with a constant period ``T``
  (:data:`PERIODS_S`) and a seeded start phase ``phi0``. The right leg runs half a
  cycle behind the left.
- Joint curves are sums of harmonics and raised-cosine bumps, so the data lie on
  a nonlinear (not elliptic) loop. Amplitudes drift slowly (a few percent, periods
  of 5-13 s, seeded); the period never changes.
- walk_forward: crouched stance (HipPitch -0.45, KneePitch 0.9, AnklePitch -0.45,
  as in Webots' Forwards50), hip pitch swinging the leg, knee flexion peaking in
  swing, AnklePitch = -(HipPitch + KneePitch) plus a small push-off so the foot
  stays flat; hip and ankle roll sway together at the gait frequency (ankle roll
  opposite to hip roll); each shoulder pitch follows the opposite leg's hip pitch
  (counter-phase arm swing); small head motion.
- lateral_walk: side steps; each leg in turn lifts (knee bump, hip/ankle
  compensating) and abducts (hip roll bump, ankle roll opposite); roll dominates
  pitch; arms held at the sides with a tiny sway.
- hand_wave: right arm raised (RShoulderPitch about -1.0) and waving: shoulder
  roll, elbow yaw and elbow roll oscillate at 1/T (about 1.4 Hz); everything else
  stands still but for a tiny reaction to the wave (0.012 rad) and a slow sway.
- Balance jerks: a Poisson process (mean one per :data:`JERK_INTERVAL_S`) of short
  (60-150 ms) Hann-shaped perturbations of 2-4 leg/arm joints, 0.02-0.06 rad.
- Then: clip into the joint limits with a margin, add gaussian sensor noise
  (:data:`SENSOR_NOISE_RAD`), quantise to the 12-bit encoder grid
  (:data:`ENCODER_STEP_RAD`, also applied to the hand ratio) staying inside the
  limits, and copy LHipYawPitch into RHipYawPitch (one motor).

The same seed gives identical bytes; another seed gives other noise, start
phase, drift and jerks.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from types import MappingProxyType

import numpy as np

from nao_gpdm.joints import BODY_JOINT_NAMES, HAND_JOINT_NAMES, limits_arrays
from nao_gpdm.motion import Motion

MOTIONS: tuple[str, ...] = ("walk_forward", "lateral_walk", "hand_wave")

PERIODS_S: Mapping[str, float] = MappingProxyType(
    {"walk_forward": 1.0, "lateral_walk": 1.2, "hand_wave": 0.7}
)

SENSOR_NOISE_RAD = 0.002
ENCODER_STEP_RAD = 2.0 * np.pi / 4096.0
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

# Crouched NAO stance ("StandInit"-like), arms hanging slightly forward.
_STANCE: Mapping[str, float] = MappingProxyType(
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

Pose = dict[str, np.ndarray]


def _drift(rng: np.random.Generator, t: np.ndarray, depth: float) -> np.ndarray:
    """Slow multiplicative amplitude variation around 1 (two incommensurate sines)."""
    periods = rng.uniform(5.0, 13.0, size=2)
    phases = rng.uniform(0.0, 2.0 * np.pi, size=2)
    weights = np.array([0.6, 0.4]) * depth
    return 1.0 + sum(
        w * np.sin(2.0 * np.pi * t / p + q) for w, p, q in zip(weights, periods, phases)
    )


def _bump(phase: np.ndarray, centre: float, sharpness: int) -> np.ndarray:
    """Raised-cosine bump in 0..1 peaking at ``centre`` once per cycle."""
    return ((1.0 + np.cos(phase - centre)) / 2.0) ** sharpness


def _stance(n_frames: int) -> Pose:
    return {name: np.full(n_frames, value) for name, value in _STANCE.items()}


def _leg_pitch(pose: Pose, side: str, hip: np.ndarray, knee: np.ndarray, push: np.ndarray) -> None:
    pose[f"{side}HipPitch"] = hip
    pose[f"{side}KneePitch"] = knee
    # The shank-foot angle cancels thigh and shank pitch so the sole stays level.
    pose[f"{side}AnklePitch"] = -(hip + knee) + push


def _walk_forward(t: np.ndarray, phi: np.ndarray, rng: np.random.Generator) -> Pose:
    pose = _stance(t.size)
    stride = _drift(rng, t, 0.06)
    sway_gain = _drift(rng, t, 0.05)
    arm_gain = _drift(rng, t, 0.08)
    for side, p in (("L", phi), ("R", phi + np.pi)):
        # Knee flexion peaks mid-swing (phase pi/2); the hip reaches furthest forward
        # (most negative) a little later, just before heel strike.
        knee = 0.9 + stride * (0.32 * _bump(p, np.pi / 2, 3) + 0.03 * np.sin(2 * p + 0.4))
        hip = -0.45 - stride * (0.17 * np.cos(p - np.pi / 2 - 0.5) + 0.02 * np.cos(2 * p - 1.0))
        push = 0.05 * stride * np.sin(p + 0.9)
        _leg_pitch(pose, side, hip, knee, push)
    sway = 0.065 * sway_gain * (np.sin(phi) + 0.18 * np.sin(3 * phi + 0.3))
    pose["LHipRoll"] = sway
    pose["RHipRoll"] = sway
    pose["LAnkleRoll"] = -sway
    pose["RAnkleRoll"] = -sway
    # The pelvis twists a little with each stride (one motor for both sides).
    pose["LHipYawPitch"] = -0.01 + 0.03 * stride * np.sin(phi + 0.6)
    # Counter-phase arm swing: each arm follows the opposite leg's hip pitch; the
    # forearm flexes and rotates a little as the arm swings forward.
    for side, other, sign in (("L", "R", 1.0), ("R", "L", -1.0)):
        swing = (pose[f"{other}HipPitch"] - _STANCE[f"{other}HipPitch"]) * arm_gain
        pose[f"{side}ShoulderPitch"] = 1.45 + 0.9 * swing
        pose[f"{side}ShoulderRoll"] = sign * (0.2 + 0.03 * sway_gain * np.sin(phi + 0.8 * sign))
        pose[f"{side}ElbowRoll"] = sign * (-0.5 + 0.35 * swing)
        pose[f"{side}ElbowYaw"] = sign * (-1.2 - 0.25 * swing)
        pose[f"{side}WristYaw"] = sign * 0.2 * swing
    pose["HeadYaw"] = 0.04 * sway_gain * np.sin(phi + 0.3)
    pose["HeadPitch"] = 0.05 + 0.02 * np.sin(phi + 2.0) + 0.01 * np.sin(2 * phi + 0.7)
    return pose


def _lateral_walk(t: np.ndarray, phi: np.ndarray, rng: np.random.Generator) -> Pose:
    pose = _stance(t.size)
    step = _drift(rng, t, 0.06)
    for side, p, sign in (("L", phi, 1.0), ("R", phi + np.pi, -1.0)):
        lift = _bump(p, np.pi / 2, 2)
        knee = 0.9 + step * (0.22 * lift + 0.02 * np.sin(2 * p))
        hip = -0.45 - step * 0.11 * lift
        _leg_pitch(pose, side, hip, knee, 0.02 * step * np.sin(p))
        # Abduction of the lifted leg (positive LHipRoll / negative RHipRoll opens the
        # leg); the ankle rolls back so the foot lands flat.
        roll = sign * step * (0.2 * _bump(p, np.pi / 2 + 0.3, 3) + 0.03 * np.sin(2 * p + 0.5))
        pose[f"{side}HipRoll"] = roll
        pose[f"{side}AnkleRoll"] = -roll
    torso = 0.04 * step * np.sin(phi - 0.4)
    for name in ("LHipRoll", "RHipRoll"):
        pose[name] = pose[name] + torso
    for name in ("LAnkleRoll", "RAnkleRoll"):
        pose[name] = pose[name] - torso
    pose["LHipYawPitch"] = -0.01 + 0.02 * step * np.sin(phi + 1.2)
    # Arms held at the sides (as in Webots' SideStepLeft), rocked slightly by the
    # torso sway.
    held = {
        "LShoulderPitch": (1.6, 0.03),
        "LShoulderRoll": (0.3, 0.04),
        "LElbowYaw": (-1.4, 0.03),
        "LElbowRoll": (-1.2, 0.03),
        "LWristYaw": (0.0, 0.03),
        "RShoulderPitch": (1.6, 0.03),
        "RShoulderRoll": (-0.3, 0.04),
        "RElbowYaw": (1.4, -0.03),
        "RElbowRoll": (1.2, -0.03),
        "RWristYaw": (0.0, -0.03),
    }
    for name, (value, amplitude) in held.items():
        pose[name] = value + amplitude * step * np.sin(phi - 0.4 + 0.1 * len(name))
    pose["HeadYaw"] = 0.03 * np.sin(phi + 0.5)
    pose["HeadPitch"] = 0.05 + 0.02 * np.sin(phi - 0.2) + 0.008 * np.sin(2 * phi)
    return pose


def _hand_wave(t: np.ndarray, phi: np.ndarray, rng: np.random.Generator) -> Pose:
    pose = _stance(t.size)
    wave = _drift(rng, t, 0.06)
    pose["RShoulderPitch"] = -1.0 + 0.06 * wave * np.sin(phi + 0.2)
    pose["RShoulderRoll"] = -0.3 + wave * (0.22 * np.sin(phi) + 0.05 * np.sin(2 * phi + 0.6))
    pose["RElbowYaw"] = 1.3 + wave * (0.3 * np.sin(phi + 0.5) + 0.06 * np.sin(3 * phi))
    pose["RElbowRoll"] = 0.75 + wave * (0.35 * np.cos(phi + 0.3) + 0.08 * np.cos(2 * phi + 1.1))
    pose["RWristYaw"] = 0.25 * wave * np.sin(phi + 1.0)
    pose["RHand"] = np.full(t.size, 0.9)
    pose["HeadYaw"] = np.full(t.size, -0.2)
    pose["HeadPitch"] = np.full(t.size, -0.1)
    # Everything else stands still, but for a tiny reaction to the waving arm (at the
    # wave frequency) and a slow sway (seeded period).
    sway_period = rng.uniform(3.0, 5.0)
    sway = 0.006 * np.sin(2 * np.pi * t / sway_period + rng.uniform(0.0, 2.0 * np.pi))
    for k, name in enumerate(n for n in BODY_JOINT_NAMES if n not in _WAVING_JOINTS):
        if name in HAND_JOINT_NAMES:
            continue
        pose[name] = pose[name] + 0.012 * wave * np.sin(phi + 0.35 * k) + sway
    return pose


_GENERATORS: Mapping[str, Callable[[np.ndarray, np.ndarray, np.random.Generator], Pose]] = (
    MappingProxyType(
        {
            "walk_forward": _walk_forward,
            "lateral_walk": _lateral_walk,
            "hand_wave": _hand_wave,
        }
    )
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


def synthesize(motion: str, n_frames: int = 1000, rate_hz: float = 100.0, seed: int = 0) -> Motion:
    """A synthetic NAO recording of ``motion`` (one of :data:`MOTIONS`), all 26 joints."""
    if motion not in _GENERATORS:
        raise ValueError(f"unknown motion {motion!r}; choose one of {', '.join(MOTIONS)}")
    if isinstance(n_frames, bool) or int(n_frames) != n_frames or n_frames < 1:
        raise ValueError(f"n_frames must be a positive integer, got {n_frames!r}")
    rate_hz = float(rate_hz)
    if not np.isfinite(rate_hz) or rate_hz <= 0:
        raise ValueError(f"rate_hz must be positive, got {rate_hz}")
    n_frames = int(n_frames)
    rng = np.random.default_rng(seed)
    t = np.arange(n_frames) / rate_hz
    phi = 2.0 * np.pi * t / PERIODS_S[motion] + rng.uniform(0.0, 2.0 * np.pi)
    pose = _GENERATORS[motion](t, phi, rng)
    # Own copies: a generator may store one array under several joints (the sway).
    pose = {name: np.array(np.broadcast_to(pose[name], t.shape)) for name in BODY_JOINT_NAMES}
    _add_jerks(pose, t, rng)

    positions = np.column_stack([pose[name] for name in BODY_JOINT_NAMES])
    lower, upper, _ = limits_arrays(BODY_JOINT_NAMES)
    positions = np.clip(positions, lower + LIMIT_MARGIN_RAD, upper - LIMIT_MARGIN_RAD)
    positions = positions + rng.normal(0.0, SENSOR_NOISE_RAD, size=positions.shape)
    # Round to the encoder grid, then keep the result on-grid and inside the limits.
    steps = np.round(positions / ENCODER_STEP_RAD)
    steps = np.clip(steps, np.ceil(lower / ENCODER_STEP_RAD), np.floor(upper / ENCODER_STEP_RAD))
    positions = steps * ENCODER_STEP_RAD
    left = BODY_JOINT_NAMES.index("LHipYawPitch")
    right = BODY_JOINT_NAMES.index("RHipYawPitch")
    positions[:, right] = positions[:, left]
    return Motion(BODY_JOINT_NAMES, positions, t, source=f"synth:{motion}:seed={seed}")
