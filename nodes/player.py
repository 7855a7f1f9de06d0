"""Replay rosbag2 (MCAP) bags onto their topics, at the recorded timing.

Run as ``player --ros-args -p bags:="['my_bag']"`` (or ``nao-gpdm play my_bag``).
Parameters:

- ``bags`` (string array, required): bag directories (or single ``.mcap`` files);
  several are merged by log time.
- ``topics`` (string array, default all): only these recorded topics.
- ``rate`` (default 1.0): speed multiplier of the recorded timing.
- ``loop`` (default false): start again at the end, until interrupted.
- ``start_offset`` (s, default 0.0): skip this much of the beginning.
- ``remap`` (string array of ``from:=to``): publish a recorded topic under another name.
- ``restamp`` (default false): set ``header.stamp`` of messages that have one to
  the time of publishing (the only case that deserializes; otherwise the recorded
  CDR bytes are published as they are).
- ``wait_for_subscribers`` (int, default 0) and ``wait_for_subscribers_timeout``
  (s, default 10.0): before the first message, wait until every topic has this many
  subscribers (so a freshly started recorder or viewer does not miss the start); on
  timeout a warning is logged and playing starts anyway.
- ``qos_depth`` (default 1000): the history depth when the bag does not know the
  publisher's (the ROS graph does not tell it, so recordings say ``depth: 0``).

Each topic is published with its recorded type and offered QoS. Messages go out
on a monotonic-clock schedule fixed at the start of each pass, so timing errors do
not add up. Ends with exit code 0 at the end of the bag (unless looping), after
reliable subscribers acknowledged everything; 64 for a bad parameter, 66
(EX_NOINPUT) for a bag that cannot be read.
"""

from __future__ import annotations

import heapq
import os
import sys
import threading
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

import rclpy
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.duration import Duration
from rclpy.exceptions import NameValidationException, ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.publisher import Publisher
from rclpy.qos import ReliabilityPolicy
from rclpy.serialization import deserialize_message

from nao_gpdm.bag.reader import BagMessage, BagReadError, bag_info, read_messages
from nao_gpdm.nodes._ros_common import (
    UnknownMessageTypeError,
    import_message_type,
    parse_remappings,
    playback_qos,
)

EXIT_USAGE = os.EX_USAGE
EXIT_NOINPUT = os.EX_NOINPUT

# Sleep in slices this long at most, so a shutdown is noticed while waiting.
_MAX_SLEEP_S = 0.05
_ACK_TIMEOUT = Duration(seconds=5)


@dataclass
class _Topic:
    name: str  # as recorded
    msgtype: str
    offered: list[dict[str, Any]] = field(default_factory=list)
    publisher: Publisher | None = None
    msg_class: type | None = None
    restamp: bool = False
    published: int = 0


class PlayerNode(Node):
    """Publish the messages of ``bags`` with their recorded types, QoS and timing."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("player", **kwargs)
        describe = ParameterDescriptor
        self.declare_parameter(
            "bags", Parameter.Type.STRING_ARRAY, describe(description="bags to play")
        )
        self.declare_parameter(
            "topics", Parameter.Type.STRING_ARRAY, describe(description="topics; default all")
        )
        self.declare_parameter("rate", 1.0, describe(description="speed multiplier"))
        self.declare_parameter("loop", False, describe(description="play again at the end"))
        self.declare_parameter("start_offset", 0.0, describe(description="s to skip"))
        self.declare_parameter(
            "remap", Parameter.Type.STRING_ARRAY, describe(description="'from:=to' topic names")
        )
        self.declare_parameter(
            "restamp", False, describe(description="set header.stamp to the time of publishing")
        )
        self.declare_parameter(
            "wait_for_subscribers", 0, describe(description="subscribers each topic waits for")
        )
        self.declare_parameter(
            "wait_for_subscribers_timeout", 10.0, describe(description="s to wait for them")
        )
        self.declare_parameter(
            "qos_depth", 1000, describe(description="history depth when the bag has none")
        )

        self.bags = self._string_array("bags")
        if not self.bags:
            raise ValueError("bags is empty: name at least one bag to play")
        wanted = self._string_array("topics")
        self.rate = float(self.get_parameter("rate").value)
        self.loop = bool(self.get_parameter("loop").value)
        self.start_offset = float(self.get_parameter("start_offset").value)
        self.remap = parse_remappings(self._string_array("remap"))
        self.restamp = bool(self.get_parameter("restamp").value)
        self.wait_for_subscribers = int(self.get_parameter("wait_for_subscribers").value)
        self.wait_timeout = float(self.get_parameter("wait_for_subscribers_timeout").value)
        self.qos_depth = int(self.get_parameter("qos_depth").value)
        if not self.rate > 0:
            raise ValueError(f"rate must be > 0, got {self.rate}")
        if not self.start_offset >= 0:
            raise ValueError(f"start_offset must be >= 0 s, got {self.start_offset}")
        if self.wait_for_subscribers < 0:
            raise ValueError(f"wait_for_subscribers must be >= 0, got {self.wait_for_subscribers}")
        if self.qos_depth < 1:
            raise ValueError(f"qos_depth must be at least 1, got {self.qos_depth}")

        self._topics = self._read_topics(wanted)
        # An empty bag has no meaningful starting time (rosbag2 writes 0 or INT64_MAX).
        starts = [info.starting_time_ns for info in map(bag_info, self.bags) if info.message_count]
        self._start_ns = min(starts, default=0)
        for topic in self._topics.values():
            self._create_publisher(topic)
        unused = sorted(set(self.remap) - set(self._topics))
        if unused:
            self.get_logger().warning(f"remap names topics not played: {unused}")
        self.published = 0

    def _string_array(self, name: str) -> list[str]:
        try:
            value = self.get_parameter(name).value
        except ParameterException:  # declared without a default and not given
            return []
        return [str(item) for item in value]

    def _read_topics(self, wanted: Sequence[str]) -> dict[str, _Topic]:
        topics: dict[str, _Topic] = {}
        for bag in self.bags:
            for entry in bag_info(bag).topics:
                if wanted and entry.name not in wanted:
                    continue
                if entry.serialization_format != "cdr":
                    raise ValueError(
                        f"{bag}: topic {entry.name} is {entry.serialization_format!r}, not cdr"
                    )
                known = topics.setdefault(entry.name, _Topic(entry.name, entry.type))
                if known.msgtype != entry.type:
                    raise ValueError(
                        f"topic {entry.name} is {known.msgtype} in one bag and {entry.type} in "
                        f"{bag}"
                    )
                known.offered.extend(entry.offered_qos_profiles)
        missing = sorted(set(wanted) - set(topics))
        if missing:
            raise ValueError(f"topics {missing} are not in {self.bags}")
        if not topics:
            raise ValueError(f"{self.bags} hold no topics to play")
        return topics

    def _create_publisher(self, topic: _Topic) -> None:
        try:
            topic.msg_class = import_message_type(topic.msgtype)
        except UnknownMessageTypeError as exc:
            self.get_logger().error(f"not playing {topic.name}: {exc}")
            return
        target = self.remap.get(topic.name, topic.name)
        qos = playback_qos(topic.offered, self.qos_depth)
        topic.publisher = self.create_publisher(topic.msg_class, target, qos)
        topic.restamp = self.restamp and hasattr(topic.msg_class, "header")
        self.get_logger().info(
            f"publishing {topic.name}{f' as {target}' if target != topic.name else ''} "
            f"[{topic.msgtype}] ({qos.reliability.name.lower()}, {qos.durability.name.lower()})"
        )

    def _messages(self) -> Iterator[BagMessage]:
        played = [name for name, t in self._topics.items() if t.publisher is not None]
        if not played:
            return iter(())
        streams = [read_messages(bag, played) for bag in self.bags]
        if len(streams) == 1:
            return streams[0]
        return heapq.merge(*streams, key=lambda message: message.log_time_ns)

    def wait_for_subscribers_to_match(self) -> bool:
        """Wait until each topic has ``wait_for_subscribers`` subscribers; False on timeout."""
        publishers = [t.publisher for t in self._topics.values() if t.publisher is not None]
        if not self.wait_for_subscribers or not publishers:
            return True
        deadline = time.monotonic() + self.wait_timeout
        while self.context.ok():
            if all(p.get_subscription_count() >= self.wait_for_subscribers for p in publishers):
                return True
            if time.monotonic() > deadline:
                self.get_logger().warning(
                    f"fewer than {self.wait_for_subscribers} subscriber(s) after "
                    f"{self.wait_timeout} s; playing anyway"
                )
                return False
            time.sleep(0.01)
        return False

    def play(self) -> int:
        """Play the bags (again and again when looping); returns the messages published."""
        self.wait_for_subscribers_to_match()
        self.get_logger().info(
            f"playing {', '.join(self.bags)} at rate {self.rate:g}"
            f"{' in a loop' if self.loop else ''}"
        )
        while self.context.ok():
            self._play_once()
            if not self.loop:
                break
        self._wait_for_acks()
        return self.published

    def _play_once(self) -> None:
        begin_ns = self._start_ns + int(round(self.start_offset * 1e9))
        origin: int | None = None  # monotonic ns at which log time begin_ns is due
        topics = self._topics
        for message in self._messages():
            if message.log_time_ns < begin_ns:
                continue
            if origin is None:
                origin = time.monotonic_ns()
            due = origin + (message.log_time_ns - begin_ns) / self.rate
            if not self._sleep_until(due):
                return
            topic = topics[message.topic]
            assert topic.publisher is not None
            if topic.restamp:
                msg = deserialize_message(message.data, topic.msg_class)
                msg.header.stamp = self.get_clock().now().to_msg()
                topic.publisher.publish(msg)
            else:
                topic.publisher.publish(message.data)
            topic.published += 1
            self.published += 1

    def _sleep_until(self, due_ns: float) -> bool:
        """Sleep until the monotonic time ``due_ns``; False when ROS shut down meanwhile."""
        while True:
            if not self.context.ok():
                return False
            remaining = (due_ns - time.monotonic_ns()) / 1e9
            if remaining <= 0:
                return True
            time.sleep(min(remaining, _MAX_SLEEP_S))

    def _wait_for_acks(self) -> None:
        for topic in self._topics.values():
            publisher = topic.publisher
            if publisher is None or publisher.qos_profile.reliability != ReliabilityPolicy.RELIABLE:
                continue
            if self.context.ok() and not publisher.wait_for_all_acked(_ACK_TIMEOUT):
                self.get_logger().warning(f"not every subscriber of {topic.name} acknowledged")

    def summary(self) -> str:
        counts = ", ".join(f"{t.name}: {t.published}" for t in self._topics.values())
        return f"published {self.published} messages ({counts})"


def _spin(executor: SingleThreadedExecutor) -> None:
    try:
        executor.spin()
    except (ExternalShutdownException, KeyboardInterrupt):
        pass  # the main thread sees the shutdown too and ends the playback


def _log(text: str, error: bool = False) -> None:
    logger = rclpy.logging.get_logger("player")
    (logger.error if error else logger.info)(text)


def main(args: Sequence[str] | None = None) -> int:
    rclpy.init(args=args)
    node: PlayerNode | None = None
    executor: SingleThreadedExecutor | None = None
    spinner: threading.Thread | None = None
    code = 0
    try:
        node = PlayerNode()
        # Spinning beside the playback keeps parameter and graph services answering.
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        spinner = threading.Thread(target=_spin, args=(executor,), daemon=True)
        spinner.start()
        node.play()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except BagReadError as exc:
        _log(f"cannot play: {exc}", error=True)
        code = EXIT_NOINPUT
    except (ValueError, ParameterException, NameValidationException) as exc:
        _log(f"bad parameter: {exc}", error=True)
        code = EXIT_USAGE
    except OSError as exc:
        _log(f"cannot play: {exc}", error=True)
        code = EXIT_NOINPUT
    finally:
        if executor is not None:
            executor.shutdown(timeout_sec=1.0)
        if spinner is not None:
            spinner.join(timeout=2.0)
        summary = node.summary() if node is not None else ""
        if node is not None:
            node.destroy_node()
        if summary:
            _log(summary)
        rclpy.try_shutdown()
    return code


if __name__ == "__main__":
    sys.exit(main())
