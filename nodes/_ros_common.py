"""What the recorder and player share: message types by name, QoS to and from bags.

rclpy's :class:`~rclpy.qos.QoSProfile` on one side, rosbag2's offered-QoS dicts (see
:mod:`nao_gpdm.bag.qos`) on the other.
"""

from __future__ import annotations

import importlib
import re
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    LivelinessPolicy,
    QoSProfile,
    ReliabilityPolicy,
)

from nao_gpdm.bag.qos import normalize_qos_profile
from nao_gpdm.ros_params import NodeParameterError, check_at_least
from nao_gpdm.validation import check_choice

# rosbag2 and the rmw graph spell "infinite" as INT64_MAX nanoseconds.
_INFINITE_NS = 2**63 - 1
_NS_PER_S = 1_000_000_000
_MSGTYPE = re.compile(r"^(?P<package>[A-Za-z]\w*)/(?:msg/)?(?P<name>[A-Za-z]\w*)$")

_POLICY_ENUMS: dict[str, type] = {
    "history": HistoryPolicy,
    "reliability": ReliabilityPolicy,
    "durability": DurabilityPolicy,
    "liveliness": LivelinessPolicy,
}
_DURATION_KEYS = ("deadline", "lifespan", "liveliness_lease_duration")
RELIABILITIES = ("reliable", "best_effort")


class UnknownMessageTypeError(ValueError):
    """A message type whose Python module cannot be imported here."""


def import_message_type(msgtype: str) -> type:
    """The Python class of ``pkg/msg/Type`` (``pkg/Type`` is accepted too).

    Raises :class:`UnknownMessageTypeError` naming the type and the reason, e.g. the
    message package is not installed in this Python environment.
    """
    match = _MSGTYPE.match(msgtype)
    if match is None:
        raise UnknownMessageTypeError(
            f"{msgtype!r} is not a message type name of the form 'package/msg/Type'"
        )
    package, name = match["package"], match["name"]
    try:
        module = importlib.import_module(f"{package}.msg")
    except ImportError as exc:
        raise UnknownMessageTypeError(
            f"message type {msgtype}: cannot import Python module {package}.msg ({exc})"
        ) from None
    msg_class = getattr(module, name, None)
    if not isinstance(msg_class, type):
        raise UnknownMessageTypeError(f"message type {msgtype}: {package}.msg has no {name}")
    return msg_class


def _duration_to_dict(duration: Duration) -> dict[str, int]:
    sec, nsec = divmod(duration.nanoseconds, _NS_PER_S)
    return {"sec": sec, "nsec": nsec}


def _duration_from_dict(value: Mapping[str, int]) -> Duration:
    nanoseconds = value["sec"] * _NS_PER_S + value["nsec"]
    # rmw's "unspecified" (0) means the middleware default, which is infinite; giving the
    # rmw INT64_MAX back is refused by some rmw implementations.
    return Duration(nanoseconds=0 if nanoseconds >= _INFINITE_NS else nanoseconds)


def qos_profile_to_dict(profile: QoSProfile) -> dict[str, Any]:
    """An rclpy profile as a rosbag2 version-9 offered-QoS dict."""
    raw: dict[str, Any] = {key: getattr(profile, key).name for key in _POLICY_ENUMS}
    raw["depth"] = int(profile.depth)
    for key in _DURATION_KEYS:
        raw[key] = _duration_to_dict(getattr(profile, key))
    raw["avoid_ros_namespace_conventions"] = bool(profile.avoid_ros_namespace_conventions)
    return normalize_qos_profile(raw)


def qos_profile_from_dict(profile: Mapping[str, Any], default_depth: int = 10) -> QoSProfile:
    """An rclpy profile from an offered-QoS dict (any rosbag2 version's spelling).

    The graph does not tell a publisher's history, so recorded offers say
    ``unknown`` / depth 0; those become KEEP_LAST ``default_depth``.
    """
    normalized = normalize_qos_profile(profile)
    history = normalized["history"]
    depth = normalized["depth"]
    if history in ("unknown", "system_default") or (history == "keep_last" and depth <= 0):
        history, depth = "keep_last", default_depth
    return QoSProfile(
        history=HistoryPolicy[history.upper()],
        depth=depth,
        reliability=_enum("reliability", normalized["reliability"], ReliabilityPolicy.RELIABLE),
        durability=_enum("durability", normalized["durability"], DurabilityPolicy.VOLATILE),
        liveliness=_enum("liveliness", normalized["liveliness"], LivelinessPolicy.SYSTEM_DEFAULT),
        deadline=_duration_from_dict(normalized["deadline"]),
        lifespan=_duration_from_dict(normalized["lifespan"]),
        liveliness_lease_duration=_duration_from_dict(normalized["liveliness_lease_duration"]),
        avoid_ros_namespace_conventions=normalized["avoid_ros_namespace_conventions"],
    )


def _enum(key: str, name: str, fallback: Any) -> Any:
    # "unknown" and "best_available" cannot be offered by a publisher, and rclpy has
    # dropped "manual_by_node": those take the default.
    if name in ("unknown", "best_available"):
        return fallback
    members: Mapping[str, Any] = getattr(_POLICY_ENUMS[key], "__members__", {})
    return members.get(name.upper(), fallback)


def offered_qos_profiles(node: Node, topic: str) -> list[dict[str, Any]]:
    """The QoS offered by each publisher of ``topic`` now, as rosbag2 records them."""
    return [
        qos_profile_to_dict(info.qos_profile) for info in node.get_publishers_info_by_topic(topic)
    ]


def type_description_hash(node: Node, topic: str) -> str:
    """The ``RIHS01_...`` type hash the publishers of ``topic`` announce, or ``""``."""
    for info in node.get_publishers_info_by_topic(topic):
        text = str(info.topic_type_hash)
        if text.startswith("RIHS"):
            return text
    return ""


def recording_qos(
    offered: Sequence[Mapping[str, Any]], reliability: str, depth: int
) -> tuple[QoSProfile, str]:
    """The subscription profile that receives from the ``offered`` publishers; and why.

    A RELIABLE subscription does not match a BEST_EFFORT publisher (a DDS rule), so
    ``reliability="reliable"`` falls back to best effort when every publisher offers
    only that, as ``ros2 bag record`` does; ``"best_effort"`` always subscribes best
    effort. Durability is transient-local only when every publisher offers it, so
    latched topics keep their last message.

    Raises:
        NodeParameterError: ``reliability`` is neither, or ``depth`` is below 1.
    """
    check_choice("qos_reliability", reliability, RELIABILITIES, error=NodeParameterError)
    check_at_least("qos_depth", depth, 1)
    offers = [normalize_qos_profile(profile) for profile in offered]
    reason = f"{reliability} as requested"
    policy = ReliabilityPolicy.RELIABLE
    if reliability == "best_effort":
        policy = ReliabilityPolicy.BEST_EFFORT
    elif offers and all(offer["reliability"] == "best_effort" for offer in offers):
        policy = ReliabilityPolicy.BEST_EFFORT
        reason = "best_effort: every publisher offers only best effort"
    durability = DurabilityPolicy.VOLATILE
    if offers and all(offer["durability"] == "transient_local" for offer in offers):
        durability = DurabilityPolicy.TRANSIENT_LOCAL
    profile = QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=policy, durability=durability
    )
    return profile, reason


def playback_qos(offered: Iterable[Mapping[str, Any]], default_depth: int) -> QoSProfile:
    """The publisher profile that replays a topic recorded with the ``offered`` profiles.

    One offer (or several that agree) is used as recorded; offers that disagree on
    reliability or durability fall back to RELIABLE / VOLATILE, which every
    subscription that matched any of them at recording time still matches from a
    reliable publisher (as ``ros2 bag play`` does).
    """
    offers = [normalize_qos_profile(profile) for profile in offered]
    if not offers:
        return QoSProfile(depth=default_depth)
    first = offers[0]
    if all(
        offer["reliability"] == first["reliability"] and offer["durability"] == first["durability"]
        for offer in offers
    ):
        return qos_profile_from_dict(first, default_depth)
    return QoSProfile(
        depth=default_depth,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.VOLATILE,
    )
