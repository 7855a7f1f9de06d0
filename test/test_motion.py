"""The Motion container: validation, selection by name, slicing, resampling."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.interpolate import interp1d

from nao_gpdm.joints import MissingJointError
from nao_gpdm.motion import Motion


def _motion(n: int = 11, rate: float = 10.0) -> Motion:
    times = np.arange(n) / rate
    positions = np.column_stack([np.sin(times), np.cos(2 * times), times**2])
    return Motion(("LHipYawPitch", "HeadYaw", "LKneePitch"), positions, times, "test")


@pytest.mark.parametrize(
    ("names", "positions", "times", "message"),
    [
        (("a", "b"), np.zeros((3, 3)), np.arange(3.0), "3 columns but there are 2"),
        (("a",), np.zeros(3), np.arange(3.0), "2-D"),
        (("a",), np.zeros((3, 1)), np.arange(4.0), r"shape \(3,\)"),
        (("a",), np.zeros((3, 1)), np.array([0.0, 1.0, 1.0]), "strictly increasing"),
        (("a",), np.array([[0.0], [np.nan], [1.0]]), np.arange(3.0), "non-finite.*frame 1"),
        (("a", "a"), np.zeros((3, 2)), np.arange(3.0), "duplicate.*a"),
        (("a",), np.zeros((0, 1)), np.zeros(0), "no frames"),
    ],
)
def test_invalid_motions_are_rejected(names, positions, times, message) -> None:
    with pytest.raises(ValueError, match=message):
        Motion(names, positions, times)


def test_rate_and_frames() -> None:
    motion = _motion(n=21, rate=50.0)
    assert motion.n_frames == 21
    assert motion.rate_hz == pytest.approx(50.0)
    assert motion.duration == pytest.approx(0.4)
    with pytest.raises(ValueError, match="single frame"):
        _ = motion.slice(0, 1).rate_hz


def test_select_by_name_with_fold() -> None:
    motion = _motion()
    selected = motion.select(["LKneePitch", "RHipYawPitch", "HeadYaw"])
    np.testing.assert_array_equal(selected[:, 0], motion.times**2)
    np.testing.assert_array_equal(selected[:, 1], np.sin(motion.times))
    np.testing.assert_array_equal(selected[:, 2], np.cos(2 * motion.times))
    with pytest.raises(MissingJointError, match="RKneePitch"):
        motion.select(["RKneePitch"])


def test_slice() -> None:
    motion = _motion()
    part = motion.slice(2, 5)
    assert part.n_frames == 3
    np.testing.assert_array_equal(part.times, motion.times[2:5])
    np.testing.assert_array_equal(part.positions, motion.positions[2:5])
    part.positions[0, 0] = 99.0
    assert motion.positions[2, 0] != 99.0
    with pytest.raises(ValueError, match="no frames"):
        motion.slice(5, 5)


def test_resample_matches_scipy_linear_interpolation() -> None:
    rng = np.random.default_rng(0)
    times = np.cumsum(rng.uniform(0.005, 0.015, size=200))
    positions = rng.normal(size=(200, 3))
    motion = Motion(("a", "b", "c"), positions, times)
    resampled = motion.resample(100.0)
    step = np.diff(resampled.times)
    np.testing.assert_allclose(step, 0.01, rtol=1e-9)
    assert resampled.times[0] == times[0]
    assert resampled.times[-1] <= times[-1] + 1e-12
    assert times[-1] - resampled.times[-1] < 0.01
    reference = interp1d(times, positions, axis=0, kind="linear")(resampled.times)
    np.testing.assert_allclose(resampled.positions, reference, rtol=0, atol=1e-12)
    with pytest.raises(ValueError, match="positive"):
        motion.resample(0.0)


def test_resample_keeps_the_last_frame_on_whole_steps() -> None:
    motion = _motion(n=11, rate=10.0)  # 0.0 .. 1.0 s
    resampled = motion.resample(100.0)
    assert resampled.n_frames == 101
    assert resampled.positions[-1, 2] == pytest.approx(1.0)
