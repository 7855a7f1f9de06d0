"""The recorder node, as separate processes over real DDS on loopback.

Every bag is read back through two readers that share no code with the
recorder: rosbags (its own rosbag2 reader and CDR decoder) and mcap with
mcap-ros2-support. Each decoded message is checked field by field against what the
test publisher says it sent; the raw bytes must agree between the two readers.
"""

from __future__ import annotations

import math
import random
import resource
import signal
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip("rclpy")
pytest.importorskip("mcap_ros2")
pytest.importorskip("rosbags")

import yaml  # noqa: E402
from mcap.reader import make_reader  # noqa: E402
from ros_helpers import (  # noqa: E402
    next_domain_id,
    node_command,
    publisher_command,
    read_metadata_yaml,
    read_send_log,
    read_with_mcap,
    read_with_rosbags,
    ros_args,
    ros_process,
)
from ros_publisher import BAD_KINDS, HUGE_LENGTH, chatter_text, joint_state_fields  # noqa: E402

EX_USAGE, EX_CANTCREAT, EX_IOERR = 64, 73, 74
FLUSH_INTERVAL_S = 0.1


def assert_joint_state(decoded: Any, seq: int, sent_ns: int, bad: bool = False) -> None:
    """``decoded`` (any reader's JointState object) is message ``seq`` sent at ``sent_ns``.

    Compared field by field: CDR padding bytes are not defined, so a re-serialized
    reference need not equal the received bytes.
    """
    fields = joint_state_fields(seq, bad)
    stamp = decoded.header.stamp
    assert (stamp.sec, stamp.nanosec) == divmod(sent_ns, 10**9), f"stamp of {seq}"
    assert decoded.header.frame_id == fields["frame_id"]
    assert list(decoded.name) == fields["name"], f"names of {seq}"
    for key in ("position", "velocity", "effort"):
        # assert_array_equal treats NaN as equal to NaN (and checks lengths).
        np.testing.assert_array_equal(
            np.asarray(getattr(decoded, key), dtype=float),
            np.asarray(fields[key], dtype=float),
            err_msg=f"{key} of {seq}",
        )


def _recorder(bag: Path, **parameters: object) -> list[str]:
    return node_command("recorder") + ros_args(output=str(bag), **parameters)


def _frame_seqs(messages: list) -> list[int]:
    return [int(m.decoded.header.frame_id) for m in messages]


def _topic(messages: list, topic: str) -> list:
    return [m for m in messages if m.topic == topic]


@pytest.mark.parametrize(
    ("stop_signal", "split"),
    [
        (signal.SIGINT, {}),
        (signal.SIGTERM, {}),
        (signal.SIGINT, {"max_bag_size": 60_000}),  # 200 messages of ~0.9 kB
        (signal.SIGTERM, {"max_bag_duration": 0.5}),  # 2 s of messages
    ],
    ids=["SIGINT", "SIGTERM", "SIGINT-split-by-size", "SIGTERM-split-by-duration"],
)
def test_clean_stop_keeps_every_message_intact_and_in_order(
    tmp_path: Path, stop_signal: int, split: dict[str, float]
) -> None:
    bag = tmp_path / "clean"
    send_log = tmp_path / "sent.log"
    count = 200
    domain = next_domain_id()
    with ros_process(_recorder(bag, **split), domain, "recorder") as recorder:
        recorder.wait_for_line("recording")
        with ros_process(
            publisher_command(rate_hz=100.0, count=count, log=send_log), domain, "publisher"
        ) as publisher:
            publisher.wait_for_line("DONE", timeout=30)
        assert recorder.stop(stop_signal, timeout=15) == 0, recorder.output
    assert f"closed {bag}" in recorder.output

    sent = read_send_log(send_log)
    assert [seq for seq, _ in sent] == list(range(count))
    by_rosbags = read_with_rosbags(bag)
    by_mcap = read_with_mcap(bag)
    assert [m.data for m in by_rosbags] == [m.data for m in by_mcap]
    for messages in (by_rosbags, by_mcap):
        assert {m.topic for m in messages} == {"/joint_states"}
        assert {m.msgtype for m in messages} == {"sensor_msgs/msg/JointState"}
        assert _frame_seqs(messages) == list(range(count))
        # Content through each reader's own CDR decoder, in the order sent.
        for message, (seq, sent_ns) in zip(messages, sent):
            assert_joint_state(message.decoded, seq, sent_ns)
        # Log time = receive time: after the send, on the same clock.
        log_times = [m.log_time_ns for m in messages]
        assert log_times == sorted(log_times)
        assert all(0 <= log - sent_ns < 2 * 10**9 for log, (_, sent_ns) in zip(log_times, sent))

    meta = read_metadata_yaml(bag)
    assert meta["version"] == 9
    assert meta["storage_identifier"] == "mcap"
    assert meta["message_count"] == count
    (topic_entry,) = meta["topics_with_message_count"]
    assert topic_entry["message_count"] == count
    topic_meta = topic_entry["topic_metadata"]
    assert topic_meta["name"] == "/joint_states"
    assert topic_meta["type"] == "sensor_msgs/msg/JointState"
    assert topic_meta["serialization_format"] == "cdr"
    assert topic_meta["type_description_hash"].startswith("RIHS01_")
    (offered,) = topic_meta["offered_qos_profiles"]  # one publisher, reliable, volatile
    assert offered["reliability"] == "reliable"
    assert offered["durability"] == "volatile"
    assert sum(f["message_count"] for f in meta["files"]) == count
    n_files = len(meta["relative_file_paths"])
    assert meta["relative_file_paths"] == [f"{bag.name}_{i}.mcap" for i in range(n_files)]
    assert sorted(p.name for p in bag.glob("*.mcap")) == sorted(meta["relative_file_paths"])
    if not split:
        assert n_files == 1
    else:
        assert n_files >= 3, meta["files"]
        for entry in meta["files"]:
            with open(bag / entry["path"], "rb") as stream:
                in_file = [m.log_time for _, _, m in make_reader(stream).iter_messages()]
            assert entry["message_count"] == len(in_file)
            assert entry["starting_time"]["nanoseconds_since_epoch"] == min(in_file)
            if "max_bag_size" in split:  # closed before the first message past the limit
                assert (bag / entry["path"]).stat().st_size < split["max_bag_size"] + 10_000
            else:
                assert max(in_file) - min(in_file) < split["max_bag_duration"] * 1e9
    times = [m.log_time_ns for m in read_with_mcap(bag)]
    assert meta["starting_time"]["nanoseconds_since_epoch"] == times[0]
    assert meta["duration"]["nanoseconds"] == times[-1] - times[0]

    # The MCAP channel carries the same offered QoS (as rosbag2's YAML string).
    with open(bag / f"{bag.name}_0.mcap", "rb") as stream:
        reader = make_reader(stream)
        header = reader.get_header()
        summary = reader.get_summary()
    assert header.profile == "ros2"
    (channel,) = summary.channels.values()
    assert channel.message_encoding == "cdr"
    assert yaml.safe_load(channel.metadata["offered_qos_profiles"]) == [offered]
    (schema,) = summary.schemas.values()
    assert schema.encoding == "ros2msg"
    assert b"MSG: std_msgs/Header" in schema.data


def test_sigkill_then_recover_keeps_all_but_the_last_flush_interval(tmp_path: Path) -> None:
    from nao_gpdm.bag.recovery import recover_bag

    rng = random.Random(20240611)
    delays = [rng.uniform(0.3, 1.5) for _ in range(4)]
    send_log = tmp_path / "sent.log"
    domain = next_domain_id()
    kills: list[tuple[Path, int]] = []
    with ros_process(
        publisher_command(rate_hz=100.0, count=0, log=send_log, wait_subscribers=0),
        domain,
        "publisher",
    ) as publisher:
        publisher.wait_for_line("READY")
        for trial, delay in enumerate(delays):
            bag = tmp_path / f"killed_{trial}"
            with ros_process(_recorder(bag), domain, f"recorder {trial}") as recorder:
                # After earlier recorders were SIGKILLed the first message once took over
                # 20 s to come (in CI; presumably until the publisher's DDS participant
                # dropped the killed ones at their lease's end): waiting longer costs
                # nothing when it comes at once.
                recorder.wait_for_line("receiving /joint_states", timeout=60.0)
                time.sleep(delay)
                kill_ns = time.time_ns()
                recorder.popen.send_signal(signal.SIGKILL)
                assert recorder.wait(timeout=10) == -signal.SIGKILL
            assert not (bag / "metadata.yaml").exists()
            kills.append((bag, kill_ns))
        assert publisher.stop(signal.SIGINT) == 0
    sent = dict(read_send_log(send_log))

    losses_ms = []
    for bag, kill_ns in kills:
        report = recover_bag(bag)
        by_rosbags = read_with_rosbags(bag)
        by_mcap = read_with_mcap(bag)
        assert [m.data for m in by_rosbags] == [m.data for m in by_mcap]
        seqs = _frame_seqs(by_rosbags)
        assert len(seqs) >= 10, f"{bag}: only {len(seqs)} messages recovered"
        first = seqs[0]
        # Every message sent before kill - flush_interval, from the first one the
        # recorder received on, is there exactly once and in order; none is damaged.
        must_have = [
            seq for seq, t in sent.items() if seq >= first and t <= kill_ns - FLUSH_INTERVAL_S * 1e9
        ]
        assert seqs[: len(must_have)] == must_have, f"{bag}: lost messages before the kill"
        assert seqs == list(range(first, first + len(seqs)))
        for messages in (by_rosbags, by_mcap):
            for message, seq in zip(messages, seqs):
                assert_joint_state(message.decoded, seq, sent[seq])
        assert report.message_count == len(seqs)
        assert read_metadata_yaml(bag)["message_count"] == len(seqs)
        losses_ms.append((kill_ns - sent[seqs[-1]]) / 1e6)
    print(f"SIGKILL data loss per kill (ms): {[round(x, 1) for x in losses_ms]}")


def _shadow_package(root: Path, package: str) -> Path:
    """A directory that, first on PYTHONPATH, makes ``package`` unimportable."""
    shadow = root / "shadow" / package
    shadow.mkdir(parents=True)
    (shadow / "__init__.py").write_text(
        f"raise ImportError('{package} is hidden by the test (not installed here)')\n"
    )
    return shadow.parent


def test_bad_messages_are_recorded_faithfully_and_recording_goes_on(tmp_path: Path) -> None:
    bag = tmp_path / "bad"
    send_log = tmp_path / "sent.log"
    count = 20
    domain = next_domain_id()
    recorder_argv = _recorder(bag, topics=["/joint_states", "/chatter", "/mystery"])
    shadow = _shadow_package(tmp_path, "diagnostic_msgs")
    with ros_process(recorder_argv, domain, "recorder", python_path=[shadow]) as recorder:
        recorder.wait_for_line("recording")
        with ros_process(
            publisher_command(
                rate_hz=50.0, count=count, log=send_log, extra=["--bad", "--linger", "1.0"]
            ),
            domain,
            "publisher",
        ) as publisher:
            publisher.wait_for_line("DONE", timeout=30)
        assert recorder.stop(signal.SIGINT, timeout=15) == 0, recorder.output
    # The unimportable type is named, and the other topics were recorded anyway.
    assert "not recording /mystery" in recorder.output
    assert "diagnostic_msgs" in recorder.output

    sent = read_send_log(send_log)
    assert [seq for seq, _ in sent] == list(range(count))
    by_rosbags = read_with_rosbags(bag)
    by_mcap = read_with_mcap(bag)
    assert [m.data for m in by_rosbags] == [m.data for m in by_mcap]
    assert len(_topic(by_rosbags, "/joint_states")[9].data) > HUGE_LENGTH * 8  # over 1 MiB
    for messages in (by_rosbags, by_mcap):
        assert {m.topic for m in messages} == {"/joint_states", "/chatter"}
        states = _topic(messages, "/joint_states")
        assert len(states) == count
        for message, (seq, sent_ns) in zip(states, sent):
            assert_joint_state(message.decoded, seq, sent_ns, bad=True)
        decoded = [m.decoded for m in states]
        mismatch, nan, empty, huge = (decoded[seq] for seq in sorted(BAD_KINDS))
        assert (len(mismatch.name), len(mismatch.position)) == (26, 20)
        assert math.isnan(nan.position[4]) and math.isinf(nan.velocity[0])
        assert len(empty.name) == len(empty.position) == 0 and empty.header.frame_id == ""
        assert len(huge.position) == HUGE_LENGTH
        chatter = [m.decoded.data for m in _topic(messages, "/chatter")]
        assert chatter == [chatter_text(seq) for seq in range(0, count, 10)]
    meta = read_metadata_yaml(bag)
    counts = {
        t["topic_metadata"]["name"]: t["message_count"] for t in meta["topics_with_message_count"]
    }
    assert counts == {"/joint_states": count, "/chatter": count // 10}

    # The training-data loader names each bad message, by its index on the topic.
    from nao_gpdm.bag.dataset import load_joint_states

    dataset = load_joint_states(bag)
    found = {p.index: p.kind.value for p in dataset.problems if p.dropped}
    assert found == {3: "length_mismatch", 5: "nan", 7: "empty", 9: "length_mismatch"}
    assert dataset.used_count == count - len(BAD_KINDS)


def test_refuses_to_overwrite_an_existing_bag(tmp_path: Path) -> None:
    bag = tmp_path / "existing"
    bag.mkdir()
    (bag / "keep.txt").write_text("precious")
    with ros_process(_recorder(bag), next_domain_id(), "recorder") as recorder:
        code = recorder.wait(timeout=30)
    assert code == EX_CANTCREAT, recorder.output
    assert "exists" in recorder.output and str(bag) in recorder.output
    assert sorted(p.name for p in bag.iterdir()) == ["keep.txt"]
    assert (bag / "keep.txt").read_text() == "precious"


def test_unwritable_path_is_a_clear_error(tmp_path: Path) -> None:
    # Tests may run as root, which ignores permission bits: a path through a regular
    # file cannot be created by anyone.
    blocker = tmp_path / "not_a_directory"
    blocker.write_text("")
    bag = blocker / "bag"
    with ros_process(_recorder(bag), next_domain_id(), "recorder") as recorder:
        code = recorder.wait(timeout=30)
    assert code == EX_CANTCREAT, recorder.output
    assert "cannot record" in recorder.output and str(bag) in recorder.output


def test_bad_parameter_is_a_usage_error(tmp_path: Path) -> None:
    bag = tmp_path / "never"
    argv = _recorder(bag, qos_reliability="sometimes")
    with ros_process(argv, next_domain_id(), "recorder") as recorder:
        code = recorder.wait(timeout=30)
    assert code == EX_USAGE, recorder.output
    assert "qos_reliability" in recorder.output
    assert not bag.exists()


def test_disk_full_stops_with_an_error_and_keeps_what_was_flushed(tmp_path: Path) -> None:
    """A file-size limit (RLIMIT_FSIZE, EFBIG) stands in for a full disk (ENOSPC)."""
    from nao_gpdm.bag.recovery import recover_bag

    limit = 256 * 1024

    def limit_file_size() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    bag = tmp_path / "full"
    send_log = tmp_path / "sent.log"
    domain = next_domain_id()
    with ros_process(_recorder(bag), domain, "recorder", preexec_fn=limit_file_size) as recorder:
        recorder.wait_for_line("recording")
        with ros_process(
            publisher_command(rate_hz=200.0, count=2000, log=send_log), domain, "publisher"
        ):
            code = recorder.wait(timeout=30)
    assert code == EX_IOERR, recorder.output
    assert "File too large" in recorder.output
    assert "nao-gpdm bag recover" in recorder.output

    recover_bag(bag)
    sent = dict(read_send_log(send_log))
    by_rosbags = read_with_rosbags(bag)
    assert [m.data for m in by_rosbags] == [m.data for m in read_with_mcap(bag)]
    seqs = _frame_seqs(by_rosbags)
    assert seqs == list(range(seqs[0], seqs[0] + len(seqs)))
    for message, seq in zip(by_rosbags, seqs):
        assert_joint_state(message.decoded, seq, sent[seq])
    # What reached the disk before the limit is kept: at least half of the space.
    assert sum(len(m.data) for m in by_rosbags) >= limit // 2


def test_best_effort_publisher_is_recorded_with_a_matching_subscription(tmp_path: Path) -> None:
    # DDS never matches a RELIABLE subscription with a BEST_EFFORT publisher, so the
    # default "reliable" must adapt to what the publisher offers.
    bag = tmp_path / "best_effort"
    send_log = tmp_path / "sent.log"
    count = 100
    domain = next_domain_id()
    with ros_process(_recorder(bag), domain, "recorder") as recorder:
        recorder.wait_for_line("recording")
        publisher_argv = publisher_command(
            rate_hz=100.0, count=count, log=send_log, extra=["--best-effort"]
        )
        with ros_process(publisher_argv, domain, "publisher") as publisher:
            publisher.wait_for_line("DONE", timeout=30)
        assert recorder.stop(signal.SIGINT, timeout=15) == 0, recorder.output
    assert "every publisher offers only best effort" in recorder.output
    sent = dict(read_send_log(send_log))
    messages = read_with_rosbags(bag)
    # Best effort may drop on a busy machine; what arrived is intact.
    assert len(messages) >= 0.9 * count
    for message in messages:
        seq = int(message.decoded.header.frame_id)
        assert_joint_state(message.decoded, seq, sent[seq])
    (topic,) = read_metadata_yaml(bag)["topics_with_message_count"]
    assert topic["topic_metadata"]["offered_qos_profiles"][0]["reliability"] == "best_effort"


def test_cli_record_refuses_an_existing_bag(tmp_path: Path) -> None:
    import sys

    bag = tmp_path / "existing"
    bag.mkdir()
    argv = [sys.executable, "-m", "nao_gpdm.cli", "record", str(bag), "--topics", "/a", "/b"]
    with ros_process(argv, next_domain_id(), "nao-gpdm record") as record:
        code = record.wait(timeout=30)
    assert code == EX_CANTCREAT, record.output
    assert "exists" in record.output and str(bag) in record.output


# -- QoS and message types (no DDS) -------------------------------------------------------------


@pytest.fixture(scope="module")
def ros_common() -> Any:
    from nao_gpdm.nodes import _ros_common

    return _ros_common


INFINITE = {"sec": 9223372036, "nsec": 854775807}


def test_qos_profile_to_dict_is_rosbag2_version_9(ros_common: Any) -> None:
    from rclpy.duration import Duration
    from rclpy.qos import DurabilityPolicy, LivelinessPolicy, QoSProfile, ReliabilityPolicy

    profile = QoSProfile(
        depth=7,
        reliability=ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL,
        deadline=Duration(nanoseconds=1_500_000_000),
        lifespan=Duration(nanoseconds=2**63 - 1),
        liveliness=LivelinessPolicy.MANUAL_BY_TOPIC,
        liveliness_lease_duration=Duration(nanoseconds=3),
    )
    # Spelled as rosbag2 Jazzy writes metadata.yaml (rmw policy names, rmw_time_t).
    assert ros_common.qos_profile_to_dict(profile) == {
        "history": "keep_last",
        "depth": 7,
        "reliability": "best_effort",
        "durability": "transient_local",
        "deadline": {"sec": 1, "nsec": 500_000_000},
        "lifespan": INFINITE,
        "liveliness": "manual_by_topic",
        "liveliness_lease_duration": {"sec": 0, "nsec": 3},
        "avoid_ros_namespace_conventions": False,
    }
    back = ros_common.qos_profile_from_dict(ros_common.qos_profile_to_dict(profile))
    assert (back.history, back.depth, back.reliability, back.durability) == (
        profile.history,
        7,
        profile.reliability,
        profile.durability,
    )
    assert back.deadline.nanoseconds == 1_500_000_000
    assert back.liveliness == LivelinessPolicy.MANUAL_BY_TOPIC
    assert back.liveliness_lease_duration.nanoseconds == 3
    # Infinite comes back as rmw's "unspecified" (0), which the middleware reads as infinite.
    assert back.lifespan.nanoseconds == 0


def test_recorded_offer_with_unknown_history_gets_the_default_depth(ros_common: Any) -> None:
    from rclpy.qos import HistoryPolicy

    offer = {"history": "unknown", "depth": 0, "reliability": "reliable"}
    profile = ros_common.qos_profile_from_dict(offer, default_depth=123)
    assert (profile.history, profile.depth) == (HistoryPolicy.KEEP_LAST, 123)
    # rosbag2 up to version 8 wrote rmw enum integers: 3 = unknown history, 2 = best effort.
    old = ros_common.qos_profile_from_dict({"history": 3, "depth": 0, "reliability": 2})
    assert old.reliability.name == "BEST_EFFORT" and old.depth == 10


def test_recording_qos_matches_what_publishers_offer(ros_common: Any) -> None:
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

    best, reliable = {"reliability": "best_effort"}, {"reliability": "reliable"}
    latched = {"reliability": "reliable", "durability": "transient_local"}

    def policies(offers: list, reliability: str = "reliable") -> tuple:
        profile, _ = ros_common.recording_qos(offers, reliability, 50)
        assert profile.depth == 50
        return profile.reliability, profile.durability

    R, B = ReliabilityPolicy.RELIABLE, ReliabilityPolicy.BEST_EFFORT
    V, T = DurabilityPolicy.VOLATILE, DurabilityPolicy.TRANSIENT_LOCAL
    assert policies([]) == (R, V)
    assert policies([reliable]) == (R, V)
    assert policies([best, best]) == (B, V)
    assert policies([best, reliable]) == (R, V)  # the reliable one matches; as rosbag2
    assert policies([reliable], "best_effort") == (B, V)
    assert policies([latched, latched]) == (R, T)
    assert policies([latched, reliable]) == (R, V)
    with pytest.raises(ValueError, match="qos_reliability"):
        ros_common.recording_qos([], "sometimes", 10)
    with pytest.raises(ValueError, match="qos_depth"):
        ros_common.recording_qos([], "reliable", 0)


def test_playback_qos_uses_agreeing_offers_only(ros_common: Any) -> None:
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

    latched_best = {"reliability": "best_effort", "durability": "transient_local", "depth": 0}
    profile = ros_common.playback_qos([latched_best, latched_best], 77)
    assert (profile.reliability, profile.durability, profile.depth) == (
        ReliabilityPolicy.BEST_EFFORT,
        DurabilityPolicy.TRANSIENT_LOCAL,
        77,
    )
    mixed = ros_common.playback_qos([latched_best, {"reliability": "reliable"}], 77)
    assert (mixed.reliability, mixed.durability) == (
        ReliabilityPolicy.RELIABLE,
        DurabilityPolicy.VOLATILE,
    )
    kept = ros_common.playback_qos([{"history": "keep_last", "depth": 5}], 77)
    assert kept.depth == 5


def test_import_message_type(ros_common: Any) -> None:
    from sensor_msgs.msg import JointState

    assert ros_common.import_message_type("sensor_msgs/msg/JointState") is JointState
    assert ros_common.import_message_type("sensor_msgs/JointState") is JointState
    with pytest.raises(ros_common.UnknownMessageTypeError, match="nope_msgs"):
        ros_common.import_message_type("nope_msgs/msg/Thing")
    with pytest.raises(ros_common.UnknownMessageTypeError, match="has no Nope"):
        ros_common.import_message_type("sensor_msgs/msg/Nope")
    with pytest.raises(ValueError, match="package/msg/Type"):
        ros_common.import_message_type("not a type")
