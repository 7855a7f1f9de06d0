"""The player node: bags written by rosbags (not by this project) are replayed into the
recorder over real DDS on loopback, and the recording is compared with the source.
"""

from __future__ import annotations

import signal
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rclpy")
pytest.importorskip("rosbags")

from ros_helpers import (  # noqa: E402
    next_domain_id,
    node_command,
    read_metadata_yaml,
    read_with_rosbags,
    ros_args,
    ros_process,
)
from ros_publisher import joint_state_fields  # noqa: E402

EX_USAGE, EX_NOINPUT = 64, 66
START_NS = 1_700_000_000_000_000_000


def _write_source_bag(
    path: Path,
    *,
    count: int,
    period_s: float = 0.01,
    jitter_s: float = 0.003,
    chatter_every: int = 0,
    seed: int = 0,
    durability: str = "TRANSIENT_LOCAL",
) -> list[tuple[str, int, int]]:
    """A JointState bag written by rosbags; returns ``(topic, seq, log_time_ns)`` rows.

    Log times are a 100 Hz grid with random jitter, so replayed timing is checked
    against irregular intervals. ``chatter_every`` adds a std_msgs/String topic.
    """
    from rosbags.interfaces import (
        Qos,
        QosDurability,
        QosHistory,
        QosLiveliness,
        QosReliability,
        QosTime,
    )
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    typestore = get_typestore(Stores.ROS2_JAZZY)
    JointState = typestore.types["sensor_msgs/msg/JointState"]
    Header = typestore.types["std_msgs/msg/Header"]
    Time = typestore.types["builtin_interfaces/msg/Time"]
    String = typestore.types["std_msgs/msg/String"]
    infinite = QosTime(sec=9223372036, nsec=854775807)
    qos = Qos(
        history=QosHistory.UNKNOWN,
        depth=0,
        reliability=QosReliability.RELIABLE,
        durability=QosDurability[durability],
        deadline=infinite,
        lifespan=infinite,
        liveliness=QosLiveliness.AUTOMATIC,
        liveliness_lease_duration=infinite,
        avoid_ros_namespace_conventions=False,
    )
    rng = np.random.default_rng(seed)
    rows = []
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        states = writer.add_connection(
            "/joint_states", JointState.__msgtype__, typestore=typestore, offered_qos_profiles=[qos]
        )
        chatter = None
        if chatter_every:
            chatter = writer.add_connection(
                "/chatter", String.__msgtype__, typestore=typestore, offered_qos_profiles=[qos]
            )
        for seq in range(count):
            log_ns = START_NS + int((seq * period_s + rng.uniform(0, jitter_s)) * 1e9)
            fields = joint_state_fields(seq)
            sec, nanosec = divmod(log_ns - 5_000_000, 10**9)
            message = JointState(
                header=Header(stamp=Time(sec=sec, nanosec=nanosec), frame_id=fields["frame_id"]),
                name=fields["name"],
                position=np.asarray(fields["position"]),
                velocity=np.asarray(fields["velocity"]),
                effort=np.asarray(fields["effort"], dtype=float),
            )
            writer.write(states, log_ns, typestore.serialize_cdr(message, JointState.__msgtype__))
            rows.append(("/joint_states", seq, log_ns))
            if chatter is not None and seq % chatter_every == 0:
                chatter_ns = log_ns + 4_000_000
                data = typestore.serialize_cdr(String(data=f"chatter {seq}"), String.__msgtype__)
                writer.write(chatter, chatter_ns, data)
                rows.append(("/chatter", seq, chatter_ns))
    return rows


def _record_playback(
    tmp_path: Path,
    player_parameters: dict[str, object],
    *,
    topics: tuple[str, ...] = ("/joint_states",),
    name: str = "replayed",
) -> tuple[Path, str]:
    """Start a recorder, play into it until the player ends, stop the recorder."""
    bag = tmp_path / name
    domain = next_domain_id()
    recorder_argv = node_command("recorder") + ros_args(output=str(bag), topics=list(topics))
    with ros_process(recorder_argv, domain, "recorder") as recorder:
        recorder.wait_for_line("recording")
        player_argv = node_command("player") + ros_args(wait_for_subscribers=1, **player_parameters)
        with ros_process(player_argv, domain, "player") as player:
            assert player.wait(timeout=60) == 0, player.output
        assert recorder.stop(signal.SIGINT, timeout=15) == 0, recorder.output
    return bag, player.output


def _intervals_ms(times_ns: list[int]) -> np.ndarray:
    return np.diff(np.asarray(times_ns, dtype=np.int64)) / 1e6


def test_replay_reproduces_messages_qos_and_timing(tmp_path: Path) -> None:
    source_a = tmp_path / "source_a"
    source_b = tmp_path / "source_b"
    _write_source_bag(source_a, count=150, seed=1)
    _write_source_bag(source_b, count=0, chatter_every=1)  # an empty bag is played too
    bag, output = _record_playback(tmp_path, {"bags": [str(source_a), str(source_b)]})
    assert "published 150 messages" in output

    source = read_with_rosbags(source_a)
    replayed = read_with_rosbags(bag)
    # Published as raw bytes: what arrives is the source, byte for byte, in order.
    assert [m.data for m in replayed] == [m.data for m in source]
    error_ms = np.abs(
        _intervals_ms([m.log_time_ns for m in replayed])
        - _intervals_ms([m.log_time_ns for m in source])
    )
    print(f"interval error ms: median {np.median(error_ms):.3f}, max {error_ms.max():.3f}")
    assert np.median(error_ms) < 5.0
    # The recorder saw the player offer the QoS the source bag recorded.
    (offered,) = read_metadata_yaml(bag)["topics_with_message_count"][0]["topic_metadata"][
        "offered_qos_profiles"
    ]
    assert (offered["reliability"], offered["durability"]) == ("reliable", "transient_local")


def test_rate_start_offset_remap_and_restamp(tmp_path: Path) -> None:
    source = tmp_path / "source"
    rows = _write_source_bag(source, count=150, chatter_every=10, seed=2)
    rate, offset_s = 2.0, 0.5
    bag, _ = _record_playback(
        tmp_path,
        {
            "bags": [str(source)],
            "rate": rate,
            "start_offset": offset_s,
            "remap": ["/joint_states:=/replayed_states"],
            "restamp": True,
        },
        topics=("/replayed_states", "/chatter"),
    )
    first_ns = min(t for _, _, t in rows)
    kept = [(topic, seq, t) for topic, seq, t in rows if t >= first_ns + offset_s * 1e9]
    replayed = read_with_rosbags(bag)
    states = [m for m in replayed if m.topic == "/replayed_states"]
    chatter = [m for m in replayed if m.topic == "/chatter"]
    assert [int(m.decoded.header.frame_id) for m in states] == [
        seq for topic, seq, _ in kept if topic == "/joint_states"
    ]
    assert [m.decoded.data for m in chatter] == [
        f"chatter {seq}" for topic, seq, _ in kept if topic == "/chatter"
    ]
    # Twice as fast: every interval halves.
    source_times = [t for topic, _, t in kept if topic == "/joint_states"]
    error_ms = np.abs(
        _intervals_ms([m.log_time_ns for m in states]) - _intervals_ms(source_times) / rate
    )
    assert np.median(error_ms) < 5.0
    # Restamped: header.stamp is the time of publishing (just before receipt), not the
    # recorded stamp; everything else is unchanged.
    for message in states:
        stamp = message.decoded.header.stamp
        stamp_ns = stamp.sec * 10**9 + stamp.nanosec
        assert 0 <= message.log_time_ns - stamp_ns < 200_000_000
        fields = joint_state_fields(int(message.decoded.header.frame_id))
        assert list(message.decoded.name) == fields["name"]
        np.testing.assert_array_equal(message.decoded.position, fields["position"])
    topics = {
        t["topic_metadata"]["name"]: t["topic_metadata"]["type"]
        for t in read_metadata_yaml(bag)["topics_with_message_count"]
    }
    assert topics == {
        "/replayed_states": "sensor_msgs/msg/JointState",
        "/chatter": "std_msgs/msg/String",
    }


@pytest.mark.parametrize("stop_signal", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_loop_plays_again_until_stopped(tmp_path: Path, stop_signal: int) -> None:
    source = tmp_path / "source"
    _write_source_bag(source, count=20, jitter_s=0.0, durability="VOLATILE")
    bag = tmp_path / "looped"
    domain = next_domain_id()
    with ros_process(
        node_command("recorder") + ros_args(output=str(bag)), domain, "recorder"
    ) as recorder:
        recorder.wait_for_line("recording")
        player_argv = node_command("player") + ros_args(
            bags=[str(source)], loop=True, wait_for_subscribers=1
        )
        with ros_process(player_argv, domain, "player") as player:
            player.wait_for_line("playing")
            recorder.wait_for_line("receiving")
            # 20 messages span 0.19 s; three passes need about 0.6 s.
            time.sleep(1.5)
            assert player.popen.poll() is None, "a looping player must not end by itself"
            assert player.stop(stop_signal, timeout=15) == 0, player.output
        assert recorder.stop(signal.SIGINT, timeout=15) == 0
    seqs = [int(m.decoded.header.frame_id) for m in read_with_rosbags(bag)]
    passes = len(seqs) // 20
    assert passes >= 3, seqs
    assert seqs[: passes * 20] == list(range(20)) * passes


@pytest.mark.parametrize(
    ("parameters", "expected_code", "message"),
    [
        ({}, EX_USAGE, "bags is empty"),
        ({"bags": ["{missing}"]}, EX_NOINPUT, "missing"),
        ({"bags": ["{source}"], "remap": ["/joint_states=/x"]}, EX_USAGE, "from:=to"),
        ({"bags": ["{source}"], "rate": 0.0}, EX_USAGE, "rate must be > 0"),
        ({"bags": ["{source}"], "topics": ["/nope"]}, EX_USAGE, "/nope"),
    ],
    ids=["no-bags", "missing-bag", "bad-remap", "zero-rate", "unknown-topic"],
)
def test_bad_parameters_are_clear_errors(
    tmp_path: Path, parameters: dict[str, object], expected_code: int, message: str
) -> None:
    source = tmp_path / "source"
    _write_source_bag(source, count=3)
    paths = {"source": str(source), "missing": str(tmp_path / "missing")}
    resolved = {
        key: [item.format(**paths) for item in value] if isinstance(value, list) else value
        for key, value in parameters.items()
    }
    with ros_process(
        node_command("player") + ros_args(**resolved), next_domain_id(), "player"
    ) as player:
        code = player.wait(timeout=30)
    assert code == expected_code, player.output
    assert message in player.output


def test_cli_play_passes_parameters_to_the_node(tmp_path: Path) -> None:
    # A rate of 0 passes the CLI and reaches the node, which refuses it: the
    # wrapper hands its options over as ROS parameters.
    source = tmp_path / "source"
    _write_source_bag(source, count=3)
    argv = [sys.executable, "-m", "nao_gpdm.cli", "play", str(source), "--rate", "0"]
    with ros_process(argv, next_domain_id(), "nao-gpdm play") as play:
        code = play.wait(timeout=30)
    assert code == EX_USAGE, play.output
    assert "rate must be > 0" in play.output


@pytest.mark.parametrize("name", ["walk_forward"])
def test_shipped_bag_replays_byte_for_byte(tmp_path: Path, name: str) -> None:
    source = Path(__file__).resolve().parents[1] / "bags" / name
    if not (source / "metadata.yaml").is_file():
        pytest.skip(f"{source} is not there")
    rate = 5.0  # 10 s of motion in 2 s
    bag, output = _record_playback(tmp_path, {"bags": [str(source)], "rate": rate})
    original = read_with_rosbags(source)
    replayed = read_with_rosbags(bag)
    assert len(replayed) == len(original) == 1000
    assert [m.data for m in replayed] == [m.data for m in original]
    error_ms = np.abs(
        _intervals_ms([m.log_time_ns for m in replayed])
        - _intervals_ms([m.log_time_ns for m in original]) / rate
    )
    assert np.median(error_ms) < 5.0
    (offered,) = read_metadata_yaml(bag)["topics_with_message_count"][0]["topic_metadata"][
        "offered_qos_profiles"
    ]
    assert (offered["reliability"], offered["durability"]) == ("reliable", "volatile")
