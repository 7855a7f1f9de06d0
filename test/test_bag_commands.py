"""``nao-gpdm import``, ``nao-gpdm bag info|recover|check`` and the shipped bags."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

from nao_gpdm.bag.dataset import load_joint_states
from nao_gpdm.bag.writer import BagWriter
from nao_gpdm.cli import main
from nao_gpdm.joints import BODY_JOINT_NAMES
from nao_gpdm.synth import MOTIONS, synthesize
from nao_gpdm.webots import read_webots_motion

REPO_ROOT = Path(__file__).resolve().parents[1]
BAGS = REPO_ROOT / "bags"
TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
JS = "sensor_msgs/msg/JointState"


def rosbags_joint_states(bag: Path) -> tuple[list[tuple[str, ...]], np.ndarray, np.ndarray]:
    """Names, positions and header stamps (ns) as the independent rosbags reader sees them."""
    names, positions, stamps = [], [], []
    with Reader(bag) as reader:
        for connection, _, data in reader.messages():
            assert connection.msgtype == JS
            message = TYPESTORE.deserialize_cdr(data, JS)
            names.append(tuple(message.name))
            positions.append(message.position)
            stamps.append(message.header.stamp.sec * 10**9 + message.header.stamp.nanosec)
    return names, np.array(positions), np.array(stamps)


def test_import_synth_then_info(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bag = tmp_path / "wave"
    assert (
        main(
            ["import", "--synth", "hand_wave", "--frames", "300", "--seed", "4", "--out", str(bag)]
        )
        == 0
    )
    names, positions, stamps = rosbags_joint_states(bag)
    reference = synthesize("hand_wave", n_frames=300, seed=4)
    assert set(names) == {BODY_JOINT_NAMES}
    np.testing.assert_array_equal(positions, reference.positions)
    assert np.all(np.diff(stamps) == 10_000_000) and stamps[0] == 1_700_000_000 * 10**9
    capsys.readouterr()
    assert main(["bag", "info", str(bag)]) == 0
    out = capsys.readouterr().out
    assert "Files:             wave_0.mcap\n" in out
    assert "Duration:          2.990000000s\n" in out
    assert "Messages:          300\n" in out
    assert "Topic: /joint_states | Type: sensor_msgs/msg/JointState | Count: 300 |" in out
    assert "Offered QoS: reliable, keep_last(10), volatile" in out
    assert "(1700000000.000000000)" in out


def test_import_webots_matches_webots_playback(
    shared_data: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    source = shared_data / "webots_nao" / "SideStepLeft.motion"
    bag = tmp_path / "side"
    assert main(["import", "--webots", str(source), "--out", str(bag), "--rate", "50"]) == 0
    reference = read_webots_motion(source).to_motion(50.0)
    names, positions, stamps = rosbags_joint_states(bag)
    assert set(names) == {reference.joint_names}
    np.testing.assert_array_equal(positions, reference.positions)
    assert np.all(np.diff(stamps) == 20_000_000)
    data = load_joint_states(bag, rate_hz=50.0)
    assert data.problems == []
    np.testing.assert_array_equal(data.segments[0].positions, reference.positions)


def test_import_rejects_bad_input(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["import", "--synth", "moonwalk", "--out", str(tmp_path / "a")]) == 2
    assert "unknown motion" in capsys.readouterr().err
    assert not (tmp_path / "a").exists()
    existing = tmp_path / "b"
    existing.mkdir()
    assert main(["import", "--synth", "hand_wave", "--out", str(existing)]) == 2
    assert "refusing to overwrite" in capsys.readouterr().err
    motion = tmp_path / "x.motion"
    motion.write_text("#WEBOTS_MOTION,V1.0,HeadYaw\n00:00:000,P,0.1\n")
    assert (
        main(["import", "--webots", str(motion), "--seed", "3", "--out", str(tmp_path / "c")]) == 2
    )
    assert "--synth only" in capsys.readouterr().err


def test_recover_then_info_on_a_killed_bag(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bag = tmp_path / "killed"
    writer = BagWriter(bag, flush_interval_s=None)
    writer.add_topic("/joint_states", JS)
    with Reader(BAGS / "walk_forward") as reader:
        for _, log_time, data in reader.messages():
            writer.write("/joint_states", bytes(data), log_time)
            if log_time % 1_000_000_000 == 500_000_000:
                writer.flush()
    # Abandoned without close(): what SIGKILL leaves.
    assert main(["bag", "info", str(bag)]) == 2
    assert "nao-gpdm bag recover" in capsys.readouterr().err
    assert main(["bag", "recover", str(bag)]) == 0
    out = capsys.readouterr().out
    assert "killed_0.mcap: recovered, 951 messages" in out  # flushed at 9.5 s of 9.99 s
    assert main(["bag", "info", str(bag)]) == 0
    assert "Messages:          951\n" in capsys.readouterr().out
    with Reader(bag) as reader:
        assert reader.message_count == 951


def test_check_reports_dataset(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["bag", "check", str(BAGS / "walk_forward"), "--rate", "50"]) == 0
    out = capsys.readouterr().out
    assert "1000 messages, 1000 used, 0 dropped; 1 segment(s), 500 frames at 50 Hz" in out


def test_shipped_bags_are_what_they_claim(capsys: pytest.CaptureFixture[str]) -> None:
    for motion in MOTIONS:
        names, positions, stamps = rosbags_joint_states(BAGS / motion)
        assert len(names) == 1000 and set(names) == {BODY_JOINT_NAMES}
        assert np.all(np.diff(stamps) == 10_000_000)
        np.testing.assert_array_equal(positions, synthesize(motion, 1000, 100.0, seed=0).positions)


def test_shipped_bags_remake_byte_for_byte(tmp_path: Path) -> None:
    spec = importlib.util.spec_from_file_location("remake", BAGS / "remake.py")
    assert spec is not None and spec.loader is not None
    remake = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(remake)
    assert remake.main(["--out-dir", str(tmp_path)]) == 0
    for motion in MOTIONS:
        shipped = sorted(p.name for p in (BAGS / motion).iterdir())
        assert sorted(p.name for p in (tmp_path / motion).iterdir()) == shipped
        for name in shipped:
            assert (tmp_path / motion / name).read_bytes() == (BAGS / motion / name).read_bytes()
    with pytest.raises(FileExistsError, match="--force"):
        remake.main(["--out-dir", str(tmp_path)])
