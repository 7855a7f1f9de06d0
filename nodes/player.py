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
not add up; what goes out when is :class:`nao_gpdm.bag.playback.Playback`, which
also checks the parameters (:class:`~nao_gpdm.bag.playback.PlaybackSettings`). Ends with exit code 0 at the end of the bag (unless looping), after
reliable subscribers acknowledged everything; 64 for a bad parameter, 66
(EX_NOINPUT) for a bag that cannot be read.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Sequence
from typing import Any

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.duration import Duration
from rclpy.exceptions import ParameterException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.publisher import Publisher
from rclpy.qos import ReliabilityPolicy
from rclpy.serialization import deserialize_message

from nao_gpdm.bag.errors import BagReadError
from nao_gpdm.bag.playback import Playback, PlaybackSettings, PlayedTopic, parse_remappings
from nao_gpdm.bag.reader import BagMessage
from nao_gpdm.nodes._main import BAD_PARAMETER, EXIT_NOINPUT, ExitOn, run_node
from nao_gpdm.nodes._ros_common import (
    UnknownMessageTypeError,
    import_message_type,
    playback_qos,
)

EXITS = (
    ExitOn((BagReadError,), EXIT_NOINPUT, "cannot play"),
    BAD_PARAMETER,
    ExitOn((OSError,), EXIT_NOINPUT, "cannot play"),
)
_ACK_TIMEOUT = Duration(seconds=5)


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

        value = self._value
        self.settings = PlaybackSettings(
            bags=tuple(self._string_array("bags")),
            topics=tuple(self._string_array("topics")),
            rate=value("rate"),
            loop=value("loop"),
            start_offset=value("start_offset"),
            remap=parse_remappings(self._string_array("remap")),
            restamp=value("restamp"),
            wait_for_subscribers=value("wait_for_subscribers"),
            wait_for_subscribers_timeout=value("wait_for_subscribers_timeout"),
            qos_depth=value("qos_depth"),
        )
        self.playback = Playback(self.settings)
        self._publishers_by_topic: dict[str, tuple[Publisher, type, bool]] = {}
        for topic in self.playback.topics.values():
            self._create_publisher(topic)
        if self.playback.unused_remaps:
            self.get_logger().warning(
                f"remap names topics not played: {self.playback.unused_remaps}"
            )

    def _value(self, name: str) -> Any:
        return self.get_parameter(name).value

    def _string_array(self, name: str) -> list[str]:
        try:
            value = self.get_parameter(name).value
        except ParameterException:  # declared without a default and not given
            return []
        return [str(item) for item in value]

    def _create_publisher(self, topic: PlayedTopic) -> None:
        try:
            msg_class = import_message_type(topic.msgtype)
        except UnknownMessageTypeError as exc:
            self.get_logger().error(f"not playing {topic.name}: {exc}")
            return
        qos = playback_qos(topic.offered_qos_profiles, self.settings.qos_depth)
        publisher = self.create_publisher(msg_class, topic.target, qos)
        # Only restamping deserializes; otherwise the recorded CDR bytes go out as they are.
        restamp = self.settings.restamp and hasattr(msg_class, "header")
        self._publishers_by_topic[topic.name] = (publisher, msg_class, restamp)
        renamed = f" as {topic.target}" if topic.target != topic.name else ""
        self.get_logger().info(
            f"publishing {topic.name}{renamed} [{topic.msgtype}] "
            f"({qos.reliability.name.lower()}, {qos.durability.name.lower()})"
        )

    def _publish(self, message: BagMessage) -> None:
        publisher, msg_class, restamp = self._publishers_by_topic[message.topic]
        if restamp:
            msg = deserialize_message(message.data, msg_class)
            msg.header.stamp = self.get_clock().now().to_msg()
            publisher.publish(msg)
        else:
            publisher.publish(message.data)

    def wait_for_subscribers_to_match(self) -> bool:
        """Wait until each topic has ``wait_for_subscribers`` subscribers; False on timeout."""
        wanted = self.settings.wait_for_subscribers
        timeout = self.settings.wait_for_subscribers_timeout
        publishers = [publisher for publisher, _, _ in self._publishers_by_topic.values()]
        if not wanted or not publishers:
            return True
        deadline = time.monotonic() + timeout
        while self.context.ok():
            if all(p.get_subscription_count() >= wanted for p in publishers):
                return True
            if time.monotonic() > deadline:
                self.get_logger().warning(
                    f"fewer than {wanted} subscriber(s) after {timeout} s; playing anyway"
                )
                return False
            time.sleep(0.01)
        return False

    def play(self) -> int:
        """Play the bags (again and again when looping); returns the messages published."""
        settings = self.settings
        self.wait_for_subscribers_to_match()
        self.get_logger().info(
            f"playing {', '.join(settings.bags)} at rate {settings.rate:g}"
            f"{' in a loop' if settings.loop else ''}"
        )
        published = self.playback.play(self._publish, self._publishers_by_topic, ok=self.context.ok)
        self._wait_for_acks()
        return published

    def _wait_for_acks(self) -> None:
        for name, (publisher, _, _) in self._publishers_by_topic.items():
            if publisher.qos_profile.reliability != ReliabilityPolicy.RELIABLE:
                continue
            if self.context.ok() and not publisher.wait_for_all_acked(_ACK_TIMEOUT):
                self.get_logger().warning(f"not every subscriber of {name} acknowledged")

    def summary(self) -> str:
        return self.playback.summary()


def main(args: Sequence[str] | None = None) -> int:
    # Spinning beside the playback keeps the parameter and graph services answering.
    return run_node("player", PlayerNode, args, EXITS, job=PlayerNode.play)


if __name__ == "__main__":
    sys.exit(main())
