"""The synthesiser's kinematics, measured independently of how it builds them."""

from __future__ import annotations

import numpy as np
import pytest

from nao_gpdm.joints import BODY_JOINT_NAMES, limits_arrays
from nao_gpdm.synth import MOTIONS, PERIODS_S, synthesize

STEP = 2 * np.pi / 4096


@pytest.fixture(scope="module")
def motions() -> dict[str, np.ndarray]:
    return {name: synthesize(name) for name in MOTIONS}


def column(motion, name: str) -> np.ndarray:
    return motion.positions[:, BODY_JOINT_NAMES.index(name)]


def dominant_period(x: np.ndarray) -> float:
    """Lag (frames) of the first autocorrelation peak after it has gone negative."""
    x = x - x.mean()
    n = x.size
    # The biased estimate tapers with the lag, so the first period wins over its multiples.
    ac = np.correlate(x, x, mode="full")[n - 1 :] / n
    start = int(np.argmax(ac < 0))
    stop = n // 2
    k = start + int(np.argmax(ac[start:stop]))
    # Parabolic refinement of the peak between samples.
    y0, y1, y2 = ac[k - 1], ac[k], ac[k + 1]
    return k + 0.5 * (y0 - y2) / (y0 - 2 * y1 + y2)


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
def test_dominant_period_is_the_documented_one(motion: str, joint: str, rate_hz: float) -> None:
    data = synthesize(motion, n_frames=int(10 * rate_hz), rate_hz=rate_hz, seed=3)
    expected = PERIODS_S[motion] * rate_hz
    assert dominant_period(column(data, joint)) == pytest.approx(expected, rel=0.05)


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
    assert dominant_period(sway) == pytest.approx(PERIODS_S["walk_forward"] * 100, rel=0.05)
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


def test_sensor_noise_is_present_but_small(motions) -> None:
    # Third differences remove the smooth motion; what remains is noise + quantisation.
    still = column(motions["walk_forward"], "LElbowYaw")
    residual = np.diff(still, 3)
    noise = np.std(residual) / np.sqrt(20.0)  # var of a 3rd difference = 20 sigma^2
    assert 0.001 < noise < 0.004


def test_bad_arguments() -> None:
    with pytest.raises(ValueError, match="unknown motion"):
        synthesize("moonwalk")
    with pytest.raises(ValueError, match="n_frames"):
        synthesize("walk_forward", n_frames=0)
    with pytest.raises(ValueError, match="rate_hz"):
        synthesize("walk_forward", rate_hz=-1.0)
