"""load_joint_states: crafted bags with every problem kind, and resampling against np.interp.

The bags are built here with rosbags' serialiser (not the library's converter), and the
expected segments are computed here from the messages the test knows are good.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from rosbags.typesys import Stores, get_typestore

from nao_gpdm.bag.convert import write_motion_bag
from nao_gpdm.bag.dataset import ProblemKind, load_joint_states
from nao_gpdm.bag.writer import BagWriter
from nao_gpdm.motion import Motion

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
JS = "sensor_msgs/msg/JointState"
JointState = TYPESTORE.types[JS]
Header = TYPESTORE.types["std_msgs/msg/Header"]
Time = TYPESTORE.types["builtin_interfaces/msg/Time"]
JOINTS = ("HeadYaw", "HeadPitch", "LHipYawPitch", "RHipRoll")
T0 = 1_700_000_000_000_000_000
RATE = 100.0


def cdr(names, positions, stamp_ns: int) -> bytes:
    sec, nanosec = divmod(stamp_ns, 10**9)
    message = JointState(
        header=Header(stamp=Time(sec=sec, nanosec=nanosec), frame_id=""),
        name=list(names),
        position=np.asarray(positions, dtype=np.float64),
        velocity=np.zeros(0),
        effort=np.zeros(0),
    )
    return bytes(TYPESTORE.serialize_cdr(message, JS))


def pose(t_s: float) -> np.ndarray:
    # Within the joints' limits (HeadPitch -0.67..0.51): a reading outside is a problem.
    return np.array([np.sin(3 * t_s), 0.5 * np.cos(2 * t_s), 0.3 * t_s, -0.1 + 0.05 * np.sin(t_s)])


class CraftedBag:
    """Writes messages and remembers which are good and which problem each bad one is."""

    def __init__(self, path: Path) -> None:
        self.writer = BagWriter(path, flush_interval_s=None)
        self.writer.add_topic("/joint_states", JS)
        self.index = 0
        self.good: list[tuple[int, int, np.ndarray]] = []  # index, stamp, values in JOINTS order
        self.expected: list[tuple[ProblemKind, int]] = []
        self.last_stamp = T0

    def put(self, data: bytes, log_time: int, problem: ProblemKind | None = None) -> None:
        self.writer.write("/joint_states", data, log_time)
        if problem is not None:
            self.expected.append((problem, self.index))
        self.index += 1

    def good_message(self, stamp: int, order=JOINTS) -> None:
        values = pose((stamp - T0) / 1e9)
        by_name = dict(zip(JOINTS, values))
        names = list(order)
        # RHipYawPitch carries the (shared) LHipYawPitch angle; anything else is unselected.
        partner = {"RHipYawPitch": by_name["LHipYawPitch"]}
        positions = [by_name.get(n, partner.get(n, np.nan)) for n in names]
        self.good.append((self.index, stamp, values))
        # Received 3 ms after it was stamped.
        self.put(cdr(names, positions, stamp), log_time=stamp + 3_000_000)
        self.last_stamp = stamp


def build_crafted(path: Path, seed: int = 3) -> CraftedBag:
    rng = np.random.default_rng(seed)
    bag = CraftedBag(path)
    t = T0

    def next_stamp(step_s: float = 0.01) -> int:
        nonlocal t
        t += int(step_s * 1e9) + int(rng.integers(-2_000_000, 2_000_000))
        return t

    for _ in range(10):
        bag.good_message(next_stamp())
    bag.put(cdr(JOINTS, [0.1, 0.2, 0.3], next_stamp()), t, ProblemKind.LENGTH_MISMATCH)  # 10
    for _ in range(4):
        bag.good_message(next_stamp())
    bag.put(cdr(JOINTS, [0.0, np.nan, 0.0, 0.0], next_stamp()), t, ProblemKind.NAN)  # 15
    bag.put(cdr([], [], next_stamp()), t, ProblemKind.EMPTY)  # 16
    bag.put(cdr(JOINTS[:3], [0.0] * 3, next_stamp()), t, ProblemKind.MISSING_JOINT)  # 17
    last = bag.last_stamp
    bag.put(cdr(JOINTS, [0.0] * 4, last), last, ProblemKind.DUPLICATE_STAMP)  # 18
    bag.put(cdr(JOINTS, [0.0] * 4, last - 5_000_000), last, ProblemKind.NON_MONOTONIC)  # 19
    bag.put(b"\x00\x01\x00\x00garbage", t, ProblemKind.DECODE_ERROR)  # 20
    doubled = ("HeadYaw", "HeadYaw", "HeadPitch", "LHipYawPitch", "RHipRoll")
    bag.put(cdr(doubled, [0.0] * 5, next_stamp()), t, ProblemKind.DUPLICATE_JOINT)  # 21
    for k in range(18):  # 22..39, half of them in reversed order: mapped by name
        bag.good_message(next_stamp(), order=JOINTS[::-1] if k % 2 else JOINTS)
    bag.expected.append((ProblemKind.GAP, bag.index))  # 40: after half a second
    bag.good_message(next_stamp(0.5))
    for _ in range(19):  # 41..59
        bag.good_message(next_stamp())
    bag.expected.append((ProblemKind.GAP, bag.index))  # 60: alone between two gaps
    bag.expected.append((ProblemKind.SHORT_SEGMENT, bag.index))
    bag.good_message(next_stamp(0.3))
    bag.expected.append((ProblemKind.GAP, bag.index))  # 61
    bag.good_message(next_stamp(0.3))
    for _ in range(15):  # 62..76
        bag.good_message(next_stamp())
    # 77: stamp 0 in the header of a stamped bag: an outlier, dropped (the log time, 3 ms
    # after the send time, would put it out of step with the others).
    bag.put(cdr(JOINTS, pose((next_stamp() - T0) / 1e9), 0), t + 3_000_000, ProblemKind.ZERO_STAMP)
    bag.put(cdr(JOINTS, [0.0, np.inf, 0.0, 0.0], next_stamp()), t, ProblemKind.NAN)  # 78
    # 79: extra unselected joint with NaN is fine; 80: RHipYawPitch stands in for the left.
    bag.good_message(next_stamp(), order=(*JOINTS, "LHand"))
    bag.good_message(next_stamp(), order=("HeadYaw", "HeadPitch", "RHipYawPitch", "RHipRoll"))
    for _ in range(5):
        bag.good_message(next_stamp())
    bag.writer.close()
    # The single message at 60 is dropped as a short segment: it is not "good" for resampling.
    bag.good = [g for g in bag.good if g[0] != 60]
    return bag


def reference_segments(good, rate_hz: float) -> list[tuple[np.ndarray, np.ndarray]]:
    """Split at steps > 0.1 s and interpolate with np.interp onto t0 + k / rate."""
    origin = good[0][1]
    runs, current = [], [good[0]]
    for item in good[1:]:
        if item[1] - current[-1][1] > 100_000_000:
            runs.append(current)
            current = []
        current.append(item)
    runs.append(current)
    out = []
    for run in runs:
        times = np.array([(s - origin) / 1e9 for _, s, _ in run])
        values = np.array([v for _, _, v in run])
        n = int(np.floor((times[-1] - times[0]) * rate_hz + 1e-9)) + 1
        grid = times[0] + np.arange(n) / rate_hz
        out.append(
            (grid, np.column_stack([np.interp(grid, times, values[:, j]) for j in range(4)]))
        )
    return out


@pytest.fixture(scope="module")
def crafted(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, CraftedBag]:
    path = tmp_path_factory.mktemp("data") / "crafted"
    return path, build_crafted(path)


def test_every_problem_is_reported_precisely(crafted: tuple[Path, CraftedBag]) -> None:
    path, bag = crafted
    data = load_joint_states(path, joint_names=JOINTS, rate_hz=RATE)
    assert [(p.kind, p.index) for p in data.problems] == bag.expected
    by_index = {(p.kind, p.index): p for p in data.problems}
    assert "4 names but 3 positions" in by_index[(ProblemKind.LENGTH_MISMATCH, 10)].detail
    assert "HeadPitch=nan" in by_index[(ProblemKind.NAN, 15)].detail
    assert "HeadPitch=inf" in by_index[(ProblemKind.NAN, 78)].detail
    assert "RHipRoll" in by_index[(ProblemKind.MISSING_JOINT, 17)].detail
    assert "HeadYaw" in by_index[(ProblemKind.DUPLICATE_JOINT, 21)].detail
    assert "5.000 ms before" in by_index[(ProblemKind.NON_MONOTONIC, 19)].detail
    assert by_index[(ProblemKind.GAP, 40)].dropped == 0
    for problem in data.problems:
        assert problem.topic == "/joint_states" and problem.bag == str(path)
    assert data.message_count == bag.index
    assert data.used_count == len(bag.good)
    assert data.used_count + data.dropped_count == data.message_count
    summary = data.summary()
    assert "3 segment(s)" in summary and "1 decode_error" in summary and "3 gap" in summary


def test_segments_equal_np_interp_of_the_good_messages(crafted: tuple[Path, CraftedBag]) -> None:
    path, bag = crafted
    for rate in (RATE, 37.0):
        data = load_joint_states(path, joint_names=JOINTS, rate_hz=rate)
        expected = reference_segments(bag.good, rate)
        assert len(data.segments) == len(expected) == 3
        assert data.origin_ns == bag.good[0][1]
        for segment, (grid, values) in zip(data.segments, expected):
            assert segment.joint_names == JOINTS
            np.testing.assert_allclose(segment.times, grid, rtol=0, atol=1e-12)
            np.testing.assert_allclose(segment.positions, values, rtol=0, atol=1e-12)


def test_default_joint_names_are_the_first_usable_message(crafted: tuple[Path, CraftedBag]) -> None:
    path, _ = crafted
    data = load_joint_states(path)
    assert data.joint_names == JOINTS
    # Message 79 carries LHand too: not a problem, it is just not selected.
    assert ProblemKind.MISSING_JOINT not in {p.kind for p in data.problems if p.index > 20}


def test_synthetic_bag_round_trips_exactly(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    times = np.arange(200) / 100.0
    positions = rng.uniform(-0.6, 0.5, size=(200, 3))  # within the limits (+ margin)
    motion = Motion(("HeadYaw", "HeadPitch", "LHipYawPitch"), positions, times, "test")
    write_motion_bag(motion, tmp_path / "m")
    data = load_joint_states(tmp_path / "m")
    assert data.problems == [] and len(data.segments) == 1
    np.testing.assert_array_equal(data.segments[0].positions, positions)
    np.testing.assert_allclose(data.segments[0].times, times, rtol=0, atol=1e-12)
    half = load_joint_states(tmp_path / "m", rate_hz=50.0).segments[0]
    np.testing.assert_allclose(half.positions, positions[::2], rtol=0, atol=1e-12)


def test_segments_never_span_bags(tmp_path: Path) -> None:
    times = np.arange(50) / 100.0
    motion = Motion(JOINTS, np.tile(pose(0.0), (50, 1)), times, "flat")
    write_motion_bag(motion, tmp_path / "a")
    write_motion_bag(motion, tmp_path / "b", epoch_ns=T0 + 500_000_000)  # continues a
    data = load_joint_states([tmp_path / "a", tmp_path / "b"])
    assert [s.n_frames for s in data.segments] == [50, 50]
    assert data.segments[1].times[0] == pytest.approx(0.5)
    assert data.problems == []


def test_bad_requests_are_value_errors(tmp_path: Path, crafted: tuple[Path, CraftedBag]) -> None:
    path, _ = crafted
    with pytest.raises(ValueError, match="not in bag"):
        load_joint_states(path, topic="/other")
    with BagWriter(tmp_path / "strings") as writer:
        writer.add_topic("/joint_states", "std_msgs/msg/String")
    with pytest.raises(ValueError, match="has type std_msgs/msg/String"):
        load_joint_states(tmp_path / "strings")
    with pytest.raises(ValueError, match="rate_hz"):
        load_joint_states(path, rate_hz=-1.0)
    with pytest.raises(ValueError, match="duplicate"):
        load_joint_states(path, joint_names=["HeadYaw", "HeadYaw"])


def test_out_of_range_positions_are_a_problem_only_when_a_margin_is_given(tmp_path: Path) -> None:
    bag = CraftedBag(tmp_path / "range")
    for k in range(10):
        stamp = T0 + k * 10_000_000
        if k == 4:
            # HeadPitch far beyond its upper limit (0.51 rad): 1e308 is finite.
            bag.put(cdr(JOINTS, [0.0, 1e308, 0.0, 0.0], stamp), stamp, ProblemKind.OUT_OF_RANGE)
        elif k == 6:
            # Just inside the margin: a reading, used as it is.
            values = [0.0, 0.51487 + 0.24, 0.0, 0.0]
            bag.good.append((bag.index, stamp, np.array(values)))
            bag.put(cdr(JOINTS, values, stamp), stamp)
        else:
            bag.good_message(stamp)
    bag.writer.close()
    checked = load_joint_states(bag.writer.path, joint_names=JOINTS, limit_margin_rad=0.25)
    assert [(p.kind, p.index) for p in checked.problems] == bag.expected
    assert "HeadPitch=1e+308" in checked.problems[0].detail
    assert checked.used_count == 9
    plain = load_joint_states(bag.writer.path, joint_names=JOINTS)
    assert plain.problems == [] and plain.used_count == 10
    with pytest.raises(ValueError, match="margin"):
        load_joint_states(bag.writer.path, limit_margin_rad=-1.0)


def test_outlier_and_zero_stamps_are_held_then_dropped_or_start_a_run(tmp_path: Path) -> None:
    bag = CraftedBag(tmp_path / "stamps")
    t = T0
    for k in range(30):
        t += 10_000_000
        if k == 10:  # far in the future, received on time
            far = t + 10**15
            bag.put(cdr(JOINTS, pose(0.1), far), t, ProblemKind.OUTLIER_STAMP)
        elif k == 15:  # unstamped in a stamped bag
            bag.put(cdr(JOINTS, pose(0.15), 0), t, ProblemKind.ZERO_STAMP)
        else:
            bag.good_message(t)
    bag.writer.close()
    data = load_joint_states(bag.writer.path, joint_names=JOINTS)
    assert [(p.kind, p.index) for p in data.problems] == bag.expected
    assert "+1000000.0" in data.problems[0].detail
    # The good messages around them are one run.
    assert len(data.segments) == 1 and data.used_count == 28


def _jittered_bag(path: Path, rate_hz: float, n: int, jitter: float, seed: int = 0) -> list[int]:
    """``n`` good messages at ``rate_hz``, each step off by up to ``jitter`` of itself
    (NAOqi's ALMemory read from a Python loop); their stamps."""
    rng = np.random.default_rng(seed)
    bag = CraftedBag(path)
    step = 1e9 / rate_hz
    stamps = [T0 + int(k * step + rng.uniform(-jitter, jitter) * step) for k in range(n)]
    for stamp in stamps:
        bag.good_message(stamp)
    bag.writer.close()
    return stamps


@pytest.mark.parametrize(("rate_hz", "jitter"), [(10.0, 0.3), (20.0, 0.2), (100.0, 0.1)])
def test_rate_zero_keeps_the_recordings_own_rate_and_its_jitter_cuts_nothing(
    tmp_path: Path, rate_hz: float, jitter: float
) -> None:
    stamps = _jittered_bag(tmp_path / "slow", rate_hz, 200, jitter)
    data = load_joint_states(tmp_path / "slow", rate_hz=0)
    # The median of the jittered steps, to three digits.
    assert data.rate_hz == pytest.approx(rate_hz, rel=0.02)
    assert data.rate_hz == float(f"{1e9 / np.median(np.diff(stamps)):.3g}")
    # One segment (a 10 Hz recording's 130 ms steps are bridged: three frames), with
    # about as many frames as messages, not five or ten times as many.
    assert len(data.segments) == 1 and not data.problems
    frames = data.segments[0].n_frames
    assert abs(frames - 200) <= 5, frames
    if rate_hz < 100:  # what a 100 Hz grid makes of it: interpolated frames
        upsampled = load_joint_states(tmp_path / "slow", rate_hz=100.0).segments
        assert sum(s.n_frames for s in upsampled) >= 3 * frames
