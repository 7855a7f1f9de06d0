"""The synthesiser's kinematics, measured independently of how it builds them."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import find_peaks
from scipy.stats import theilslopes

from nao_gpdm.joints import BODY_JOINT_NAMES, limits_arrays
from nao_gpdm.synth import (
    HELD_JOINTS,
    LIMIT_MARGIN_RAD,
    MOTIONS,
    PERIODS_S,
    SENSOR_NOISE_RAD,
    STANCE,
    STRIDE_AMPLITUDE_CV,
    STRIDE_PERIOD_CV,
    synthesize,
    true_angles,
)

STEP = 2 * np.pi / 4096


@pytest.fixture(scope="module")
def motions() -> dict[str, np.ndarray]:
    return {name: synthesize(name) for name in MOTIONS}


def column(motion, name: str) -> np.ndarray:
    return motion.positions[:, BODY_JOINT_NAMES.index(name)]


def peak_intervals(x: np.ndarray, min_distance: int) -> np.ndarray:
    """Frames between successive prominent maxima of ``x`` (at least half its range high)."""
    peaks, _ = find_peaks(x, prominence=0.5 * np.ptp(x), distance=min_distance)
    return np.diff(peaks)


def best_lag(x: np.ndarray, y: np.ndarray, max_lag: int) -> int:
    """Lag k in [0, max_lag) maximising sum x[t] y[t + k]."""
    x = x - x.mean()
    y = y - y.mean()
    n = x.size
    scores = [np.dot(x[: n - k], y[k:]) / (n - k) for k in range(max_lag)]
    return int(np.argmax(scores))


def test_shape_names_and_times(motions) -> None:
    for name, motion in motions.items():
        assert motion.joint_names == BODY_JOINT_NAMES
        assert motion.positions.shape == (1000, 26)
        np.testing.assert_allclose(np.diff(motion.times), 0.01, rtol=1e-9)
        assert motion.times[0] == 0.0
        assert name in motion.source
    other = synthesize("walk_forward", n_frames=300, rate_hz=50.0)
    assert other.positions.shape == (300, 26)
    assert other.rate_hz == pytest.approx(50.0)


def test_within_limits_and_on_the_encoder_grid(motions) -> None:
    lower, upper, _ = limits_arrays(BODY_JOINT_NAMES)
    for motion in motions.values():
        assert np.all(motion.positions >= lower)
        assert np.all(motion.positions <= upper)
        counts = motion.positions / STEP
        np.testing.assert_allclose(counts, np.round(counts), rtol=0, atol=1e-6)


def test_deterministic_by_seed() -> None:
    for name in MOTIONS:
        first = synthesize(name, n_frames=400, seed=7)
        again = synthesize(name, n_frames=400, seed=7)
        other = synthesize(name, n_frames=400, seed=8)
        assert first.positions.tobytes() == again.positions.tobytes()
        assert first.positions.tobytes() != other.positions.tobytes()


def test_hip_yaw_pitch_is_one_motor(motions) -> None:
    for motion in motions.values():
        np.testing.assert_array_equal(
            column(motion, "LHipYawPitch"), column(motion, "RHipYawPitch")
        )


def test_hands_are_ratios(motions) -> None:
    for motion in motions.values():
        for hand in ("LHand", "RHand"):
            values = column(motion, hand)
            assert values.min() >= 0.0 and values.max() <= 1.0


@pytest.mark.parametrize(
    ("motion", "joint"),
    [("walk_forward", "LKneePitch"), ("lateral_walk", "RKneePitch"), ("hand_wave", "RElbowRoll")],
)
@pytest.mark.parametrize("rate_hz", [100.0, 50.0])
def test_the_median_cycle_is_the_documented_period(motion: str, joint: str, rate_hz: float) -> None:
    # The median, because the wave's bouts end in pauses (one long interval a bout).
    data = synthesize(motion, n_frames=int(20 * rate_hz), rate_hz=rate_hz, seed=3)
    expected = PERIODS_S[motion] * rate_hz
    intervals = peak_intervals(column(data, joint), int(0.5 * expected))
    assert np.median(intervals) == pytest.approx(expected, rel=0.05)


@pytest.mark.parametrize(
    ("motion", "joint"), [("walk_forward", "LKneePitch"), ("hand_wave", "RElbowRoll")]
)
def test_strides_vary_in_period_and_amplitude(motion: str, joint: str) -> None:
    data = true_angles(motion, n_frames=6000, seed=4)  # 60 s, no sensor noise
    x = column(data, joint)
    expected = PERIODS_S[motion] * 100
    peaks, _ = find_peaks(x, prominence=0.5 * np.ptp(x), distance=int(0.5 * expected))
    # Intervals within a bout (the wave's pauses make the others longer).
    intervals = np.diff(peaks)
    intervals = intervals[intervals < 1.4 * expected]
    cv = np.std(intervals) / np.mean(intervals)
    assert 0.5 * STRIDE_PERIOD_CV < cv < 2 * STRIDE_PERIOD_CV
    heights = x[peaks] - np.median(x)
    assert np.std(heights) / np.mean(heights) > 0.5 * STRIDE_AMPLITUDE_CV
    # Not a sum of sinusoids: a fixed period would leave every interval within a frame.
    assert np.ptp(intervals) > 0.1 * expected


def test_knee_flexion_grows_faster_than_the_stride() -> None:
    # At each knee peak (mid-swing): how far the hip is forward of its stance against
    # how far the knee is flexed beyond its stance. A linear coupling would give a
    # log-log slope of 1 over the strides; the model's knee goes as a^1.6, its hip as a
    # (1.45-1.55 measured over seeds 0-5: the knee's second harmonic takes a little off).
    walk = true_angles("walk_forward", n_frames=6000, seed=5)
    hip, knee = column(walk, "LHipPitch"), column(walk, "LKneePitch")
    peaks, _ = find_peaks(knee, prominence=0.1, distance=60)
    forward = STANCE["LHipPitch"] - hip[peaks]
    flexion = knee[peaks] - STANCE["LKneePitch"]
    # Theil-Sen: robust to the strides a balance jerk of the hip happens to hit.
    slope = theilslopes(np.log(flexion), np.log(forward))[0]
    assert 1.35 < slope < 1.8


def test_walk_has_crouched_stance_and_level_feet(motions) -> None:
    walk = motions["walk_forward"]
    for side in "LR":
        hip = column(walk, f"{side}HipPitch")
        knee = column(walk, f"{side}KneePitch")
        ankle = column(walk, f"{side}AnklePitch")
        assert -0.55 < hip.mean() < -0.35
        assert 0.85 < knee.mean() < 1.1
        assert -0.65 < ankle.mean() < -0.35
        # The ankle cancels hip + knee: their sum varies far less than the knee does.
        assert np.std(ankle + hip + knee) < 0.4 * np.std(knee)


def test_left_and_right_legs_are_half_a_cycle_apart(motions) -> None:
    for name in ("walk_forward", "lateral_walk"):
        data = motions[name]
        period = PERIODS_S[name] * 100
        lag = best_lag(column(data, "LKneePitch"), column(data, "RKneePitch"), int(period))
        assert abs(lag - period / 2) <= 0.05 * period


def test_arm_swing_is_counter_phase_to_the_same_side_leg(motions) -> None:
    walk = motions["walk_forward"]
    for side, other in (("L", "R"), ("R", "L")):
        arm = column(walk, f"{side}ShoulderPitch")
        same_leg = column(walk, f"{side}HipPitch")
        opposite_leg = column(walk, f"{other}HipPitch")
        assert np.corrcoef(arm, same_leg)[0, 1] < -0.5
        assert np.corrcoef(arm, opposite_leg)[0, 1] > 0.5


def test_walk_sway_is_at_the_gait_frequency(motions) -> None:
    walk = motions["walk_forward"]
    sway = column(walk, "LHipRoll")
    period = PERIODS_S["walk_forward"] * 100
    assert np.median(peak_intervals(sway, int(period / 2))) == pytest.approx(period, rel=0.05)
    # Ankle roll counters hip roll.
    assert np.corrcoef(sway, column(walk, "LAnkleRoll"))[0, 1] < -0.8


def test_lateral_walk_is_roll_dominant_with_arms_held(motions) -> None:
    side = motions["lateral_walk"]
    for leg in "LR":
        assert np.std(column(side, f"{leg}HipRoll")) > np.std(column(side, f"{leg}HipPitch"))
    walk_arm = np.std(column(motions["walk_forward"], "LShoulderPitch"))
    assert np.std(column(side, "LShoulderPitch")) < 0.3 * walk_arm


def test_hand_wave_moves_the_right_arm_much_more_than_the_left(motions) -> None:
    wave = motions["hand_wave"]
    arm = ("ShoulderPitch", "ShoulderRoll", "ElbowYaw", "ElbowRoll", "WristYaw")
    right = sum(np.std(column(wave, f"R{j}")) for j in arm)
    left = sum(np.std(column(wave, f"L{j}")) for j in arm)
    assert right > 10 * left
    assert column(wave, "RShoulderPitch").mean() < -0.5  # raised
    legs = [n for n in BODY_JOINT_NAMES if "Hip" in n or "Knee" in n or "Ankle" in n]
    assert max(np.std(column(wave, n)) for n in legs) < 0.05


@pytest.mark.parametrize("motion", MOTIONS)
def test_the_sensor_adds_noise_then_rounds_to_the_grid(motion: str) -> None:
    measured = synthesize(motion, n_frames=2000, seed=6).positions
    true = true_angles(motion, n_frames=2000, seed=6).positions
    error = (measured - true) / STEP
    # Gaussian noise of sigma counts, then rounding (uniform, variance 1/12 count^2).
    expected = np.sqrt((SENSOR_NOISE_RAD / STEP) ** 2 + 1 / 12)
    assert np.std(error) == pytest.approx(expected, rel=0.05)
    assert np.abs(error).max() < 5  # noise of half a count never reaches 5 counts


def test_held_joints_hold_still_but_for_one_or_two_counts_of_jitter(motions) -> None:
    jerked = {"LHipRoll", "LHipPitch", "LAnklePitch", "LAnkleRoll", "RHipRoll", "RHipPitch"}
    jerked |= {"RAnklePitch", "RAnkleRoll", "LShoulderRoll", "RShoulderRoll", "HeadPitch"}
    for name, motion in motions.items():
        for joint in HELD_JOINTS[name]:
            counts = np.round(column(motion, joint) / STEP)
            off = np.abs(counts - np.median(counts))
            if joint in jerked:
                off = np.sort(off)[: int(0.9 * off.size)]  # balance jerks move these at times
            # Mostly on its own count, the rest one count off, two now and then.
            assert 0.3 < np.mean(off == 0) < 0.9, (name, joint)
            assert np.mean(off <= 1) > 0.97, (name, joint)
            assert off.max() <= 3, (name, joint)
    moving = [j for j in BODY_JOINT_NAMES if j not in HELD_JOINTS["walk_forward"]]
    walk = motions["walk_forward"]
    assert min(np.ptp(column(walk, j)) for j in moving if "Yaw" not in j) > 20 * STEP


def test_the_side_step_pauses_in_double_support() -> None:
    side = true_angles("lateral_walk", n_frames=2000, seed=7)
    knees = np.column_stack([column(side, "LKneePitch"), column(side, "RKneePitch")])
    # Both feet down (knees at the stance) and nothing moving: the pause.
    down = np.all(np.abs(knees - 0.9) < 1e-9, axis=1)
    still = np.concatenate(
        [[False], np.all(np.abs(np.diff(side.positions, axis=0)) < 1e-9, axis=1)]
    )
    paused = down & still
    runs = np.diff(np.flatnonzero(np.diff(np.concatenate([[0], paused.astype(int), [0]]))))[::2]
    # Two pauses a cycle of 1.2 s, each 0.05-0.2 s (less the frames the phase takes to stop).
    assert len(runs) == pytest.approx(2 * 20 / PERIODS_S["lateral_walk"], rel=0.15)
    assert 0.02 * 100 <= np.median(runs) <= 0.2 * 100


def test_the_wave_comes_in_bouts_and_the_shoulder_holds_at_its_limit() -> None:
    wave = true_angles("hand_wave", n_frames=3000, seed=8)
    arm = np.column_stack([column(wave, j) for j in ("RElbowYaw", "RElbowRoll", "RWristYaw")])
    still = np.all(np.abs(np.diff(arm, axis=0)) < 1e-6, axis=1)
    runs = np.diff(np.flatnonzero(np.diff(np.concatenate([[0], still.astype(int), [0]]))))[::2]
    pauses = runs[runs >= 20]  # 0.2 s or more of a still arm
    # 30 s of 3-5 waves of 0.7 s and a 0.3-0.9 s pause: 7 to 12 bouts.
    assert 6 <= len(pauses) <= 13
    roll = column(wave, "RShoulderRoll")
    _, upper, _ = limits_arrays(["RShoulderRoll"])
    held = np.isclose(roll, upper[0] - LIMIT_MARGIN_RAD, rtol=0, atol=1e-12)
    assert held.sum() > 10  # the bigger waves reach the limit and stay there
    assert held.mean() < 0.2  # but not all of them, nor for long


def test_bad_arguments() -> None:
    with pytest.raises(ValueError, match="unknown motion"):
        synthesize("moonwalk")
    with pytest.raises(ValueError, match="n_frames"):
        synthesize("walk_forward", n_frames=0)
    with pytest.raises(ValueError, match="rate_hz"):
        synthesize("walk_forward", rate_hz=-1.0)
    with pytest.raises(ValueError, match="unknown motion"):
        true_angles("moonwalk")
