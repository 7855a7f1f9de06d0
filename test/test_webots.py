"""The Webots .motion reader on the real Webots NAO files and on hand-made ones."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from nao_gpdm.webots import WebotsFormatError, read_webots_motion


@pytest.fixture(scope="module")
def webots_dir(shared_data: Path) -> Path:
    return shared_data / "webots_nao"


def raw_rows(path: Path) -> tuple[list[str], list[list[str]]]:
    """Header joint names and data rows, read with the csv module."""
    with path.open(newline="") as stream:
        rows = [row for row in csv.reader(stream) if row]
    return rows[0][2:], rows[1:]


def seconds(stamp: str) -> float:
    minutes, secs, millis = (int(part) for part in stamp.split(":"))
    return minutes * 60 + secs + millis / 1000


@pytest.mark.parametrize(
    ("name", "n_joints", "duration"),
    [("Forwards50", 12, 6.76), ("SideStepLeft", 20, 4.92), ("HandWave", 3, 5.0)],
)
def test_real_files_parse(webots_dir: Path, name: str, n_joints: int, duration: float) -> None:
    path = webots_dir / f"{name}.motion"
    joints, rows = raw_rows(path)
    motion = read_webots_motion(path)
    assert motion.joint_names == tuple(joints)
    assert len(motion.joint_names) == n_joints
    assert motion.pose_names == tuple(row[1] for row in rows)
    np.testing.assert_allclose(motion.times, [seconds(row[0]) for row in rows])
    assert motion.duration == pytest.approx(duration)
    expected = [[np.nan if v == "*" else float(v) for v in row[2:]] for row in rows]
    np.testing.assert_array_equal(motion.values, np.array(expected))

    played = motion.to_motion(rate_hz=100.0)
    assert played.joint_names == tuple(joints)
    assert played.n_frames == round(duration * 100) + 1
    assert played.times[-1] == pytest.approx(duration)
    assert played.rate_hz == pytest.approx(100.0)


def test_forwards50_interpolates_linearly_between_keyframes(webots_dir: Path) -> None:
    path = webots_dir / "Forwards50.motion"
    joints, rows = raw_rows(path)
    played = read_webots_motion(path).to_motion(rate_hz=100.0)
    knee = joints.index("LKneePitch")
    # Keyframes every 40 ms; 10 ms steps land at 1/4, 1/2, 3/4 of each segment.
    for k in (0, 1, 50, 168):
        t0, t1 = seconds(rows[k][0]), seconds(rows[k + 1][0])
        v0, v1 = float(rows[k][2 + knee]), float(rows[k + 1][2 + knee])
        for frame in range(round(t0 * 100), round(t1 * 100) + 1):
            t = frame / 100
            expected = v0 + (t - t0) / (t1 - t0) * (v1 - v0)
            assert played.positions[frame, knee] == pytest.approx(expected, abs=1e-12)
    # Crouched walk: mean knee flexion near the NAO's walking crouch.
    assert 0.8 < played.select(["LKneePitch"]).mean() < 1.3


def test_handwave_star_joint_holds_and_long_segments(webots_dir: Path) -> None:
    path = webots_dir / "HandWave.motion"
    joints, rows = raw_rows(path)
    played = read_webots_motion(path).to_motion(rate_hz=100.0)
    # LShoulderPitch is given in Pose1 only, '*' afterwards: it holds that value.
    left = played.select(["LShoulderPitch"])[:, 0]
    np.testing.assert_array_equal(left, float(rows[0][2 + joints.index("LShoulderPitch")]))
    # Pose35 (1.36 s, -1.5) to Pose36 (2.0 s, 1.4) for RShoulderPitch, at 1.68 s.
    right = played.select(["RShoulderPitch"])[:, 0]
    assert right[168] == pytest.approx(-1.5 + (1.68 - 1.36) / (2.0 - 1.36) * 2.9, abs=1e-12)
    assert right[-1] == 1.4


def write(tmp_path: Path, text: str, name: str = "test.motion") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def test_star_semantics_and_holds(tmp_path: Path) -> None:
    path = write(
        tmp_path,
        "#WEBOTS_MOTION,V1.0,A,B,C,Never\n"
        "00:00:500,P1,0,*,5,*\n"
        "00:01:500,P2,1,*,*,*\n"
        "00:02:500,P3,*,7,6,*\n"
        "00:03:500,P4,3,8,*,*\n"
        "00:04:500,P5,4,9,*,*\n",
    )
    motion = read_webots_motion(path)
    assert motion.unspecified_joint_names == ("Never",)
    played = motion.to_motion(rate_hz=4.0)
    assert played.joint_names == ("A", "B", "C")
    assert played.n_frames == 19  # 0 .. 4.5 s in 0.25 s steps
    samples = {round(t, 2): row for t, row in zip(played.times, played.positions)}
    # A: before the first keyframe the first pose; linear on P1-P2; held on the
    # segments touching the '*' of P3; linear again from P4.
    assert samples[0.0][0] == 0.0
    assert samples[1.0][0] == pytest.approx(0.5)
    assert samples[2.0][0] == 1.0
    assert samples[3.0][0] == 1.0
    assert samples[4.0][0] == pytest.approx(3.5)
    assert samples[4.5][0] == 4.0
    # B starts '*': it starts at its first value (7) and holds until P3-P4 is linear.
    assert samples[0.0][1] == 7.0
    assert samples[2.5][1] == 7.0
    assert samples[3.0][1] == pytest.approx(7.5)
    assert samples[4.25][1] == pytest.approx(8.75)
    # C: every segment touches a '*', so the 6 of P3 is never commanded: it holds 5.
    np.testing.assert_array_equal(played.positions[:, 2], 5.0)


def test_last_pose_held_after_the_end(tmp_path: Path) -> None:
    path = write(tmp_path, "#WEBOTS_MOTION,V1.0,A\n0:000,P1,0\n1:000,P2,2\n")
    motion = read_webots_motion(path)
    values = motion.joint_positions(np.array([-1.0, 0.0, 0.25, 1.0, 3.0]))[:, 0]
    np.testing.assert_allclose(values, [0.0, 0.0, 0.5, 2.0, 2.0])


def test_all_joints_unspecified_is_an_error(tmp_path: Path) -> None:
    path = write(tmp_path, "#WEBOTS_MOTION,V1.0,A\n00:00:000,P1,*\n00:01:000,P2,*\n")
    with pytest.raises(ValueError, match="no joint is specified"):
        read_webots_motion(path).to_motion()


@pytest.mark.parametrize(
    ("text", "line", "message"),
    [
        ("", 1, "empty file"),
        ("#MOTION,V1.0,A\n00:00:000,P,1\n", 1, "expected header"),
        ("#WEBOTS_MOTION,V2.0,A\n00:00:000,P,1\n", 1, "unsupported version"),
        ("#WEBOTS_MOTION,V1.0\n00:00:000,P\n", 1, "joint names"),
        ("#WEBOTS_MOTION,V1.0,A,A\n00:00:000,P,1,2\n", 1, "duplicate"),
        ("#WEBOTS_MOTION,V1.0,A,B\n00:00:000,P,1,2\n00:00:040,Q,1\n", 3, "2 values"),
        ("#WEBOTS_MOTION,V1.0,A\n00:00:040,P,1\n00:00:040,Q,2\n", 3, "times must increase"),
        ("#WEBOTS_MOTION,V1.0,A\n00:01:000,P,1\n00:00:500,Q,2\n", 3, "times must increase"),
        ("#WEBOTS_MOTION,V1.0,A\n00:00:000,P,1\n00:00:040,Q,abc\n", 3, "'abc' for A"),
        ("#WEBOTS_MOTION,V1.0,A\n00:00:000,P,1\n00:00:040,Q,nan\n", 3, "not finite"),
        ("#WEBOTS_MOTION,V1.0,A\n00:0x:000,P,1\n", 2, "expected a time"),
        ("#WEBOTS_MOTION,V1.0,A\n", 2, "no keyframes"),
    ],
)
def test_malformed_files(tmp_path: Path, text: str, line: int, message: str) -> None:
    path = write(tmp_path, text, "bad.motion")
    with pytest.raises(WebotsFormatError, match=message) as info:
        read_webots_motion(path)
    assert info.value.line == line
    assert str(info.value).startswith(f"{path}:{line}:")
    assert isinstance(info.value, ValueError)
