"""Offered QoS profiles in the form rosbag2 (Jazzy, metadata version 9) stores them.

rosbag2 keeps each topic's offered QoS profiles twice: in ``metadata.yaml`` as a
YAML list of mappings, and in the MCAP channel metadata under
``offered_qos_profiles`` as the same list dumped to a YAML string. Version 9
spells the policies as the lower-case rmw names (``keep_last``, ``reliable``,
``volatile``, ``automatic``); versions up to 8 used the rmw enum integers. Both
are read here; only version 9 is written.

A profile is a plain dict with the keys of :data:`QOS_KEYS`; durations are
``{"sec": int, "nsec": int}`` (an int of nanoseconds is accepted on input).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

import yaml

from nao_gpdm.bag.errors import QosError

QOS_KEYS: tuple[str, ...] = (
    "history",
    "depth",
    "reliability",
    "durability",
    "deadline",
    "lifespan",
    "liveliness",
    "liveliness_lease_duration",
    "avoid_ros_namespace_conventions",
)

# rmw enum values (rmw/types.h) -> the names rmw_qos_*_policy_to_str gives them.
_POLICY_NAMES: dict[str, dict[int, str]] = {
    "history": {0: "system_default", 1: "keep_last", 2: "keep_all", 3: "unknown"},
    "reliability": {
        0: "system_default",
        1: "reliable",
        2: "best_effort",
        3: "unknown",
        4: "best_available",
    },
    "durability": {
        0: "system_default",
        1: "transient_local",
        2: "volatile",
        3: "unknown",
        4: "best_available",
    },
    "liveliness": {
        0: "system_default",
        1: "automatic",
        2: "manual_by_node",
        3: "manual_by_topic",
        4: "unknown",
        5: "best_available",
    },
}
_DURATION_KEYS: tuple[str, ...] = ("deadline", "lifespan", "liveliness_lease_duration")

# RMW_DURATION_INFINITE (INT64_MAX ns) as rmw_time_t, which is how Jazzy stores "infinite".
INFINITE_DURATION: dict[str, int] = {"sec": 9223372036, "nsec": 854775807}
_NS_PER_S = 1_000_000_000

# rclpy's QoSProfile(depth=10) defaults: what a key left out of a profile means.
_DEFAULTS: dict[str, Any] = {
    "history": "keep_last",
    "depth": 10,
    "reliability": "reliable",
    "durability": "volatile",
    "deadline": {"sec": 0, "nsec": 0},
    "lifespan": {"sec": 0, "nsec": 0},
    "liveliness": "system_default",
    "liveliness_lease_duration": {"sec": 0, "nsec": 0},
    "avoid_ros_namespace_conventions": False,
}


def _policy(key: str, value: Any) -> str:
    names = _POLICY_NAMES[key]
    if isinstance(value, bool):
        raise QosError(f"QoS {key} must be a policy name or rmw enum value, got {value!r}")
    if isinstance(value, int):
        if value not in names:
            raise QosError(f"QoS {key}: unknown rmw enum value {value}")
        return names[value]
    if isinstance(value, str):
        # Accept rclpy's enum spellings too ("RELIABLE", "ReliabilityPolicy.RELIABLE").
        name = value.rsplit(".", 1)[-1].strip().lower()
        if name not in names.values():
            raise QosError(
                f"QoS {key}: unknown policy {value!r}; expected one of {sorted(names.values())}"
            )
        return name
    raise QosError(f"QoS {key} must be a policy name or rmw enum value, got {value!r}")


def _duration(key: str, value: Any) -> dict[str, int]:
    if isinstance(value, bool):
        raise QosError(f"QoS {key} must be nanoseconds or {{sec, nsec}}, got {value!r}")
    if isinstance(value, int):
        if value < 0:
            raise QosError(f"QoS {key} must not be negative, got {value}")
        return {"sec": value // _NS_PER_S, "nsec": value % _NS_PER_S}
    if isinstance(value, Mapping) and set(value) == {"sec", "nsec"}:
        sec, nsec = value["sec"], value["nsec"]
        if not all(isinstance(v, int) and not isinstance(v, bool) and v >= 0 for v in (sec, nsec)):
            raise QosError(f"QoS {key}: sec and nsec must be non-negative integers, got {value!r}")
        return {"sec": int(sec), "nsec": int(nsec)}
    raise QosError(f"QoS {key} must be nanoseconds or {{sec, nsec}}, got {value!r}")


def normalize_qos_profile(profile: Mapping[str, Any]) -> dict[str, Any]:
    """One profile in rosbag2's version-9 spelling and key order; absent keys get defaults."""
    if not isinstance(profile, Mapping):
        raise QosError(f"a QoS profile must be a mapping, got {type(profile).__name__}")
    unknown = sorted(set(profile) - set(QOS_KEYS))
    if unknown:
        raise QosError(f"unknown QoS key(s) {unknown}; known: {list(QOS_KEYS)}")
    merged = {**_DEFAULTS, **profile}
    depth = merged["depth"]
    if isinstance(depth, bool) or not isinstance(depth, int) or depth < 0:
        raise QosError(f"QoS depth must be a non-negative integer, got {depth!r}")
    avoid = merged["avoid_ros_namespace_conventions"]
    if not isinstance(avoid, bool):
        raise QosError(f"QoS avoid_ros_namespace_conventions must be a bool, got {avoid!r}")
    out: dict[str, Any] = {}
    for key in QOS_KEYS:
        value = merged[key]
        if key in _POLICY_NAMES:
            out[key] = _policy(key, value)
        elif key in _DURATION_KEYS:
            out[key] = _duration(key, value)
        else:
            out[key] = value
    out["depth"] = int(depth)
    return out


def qos_profiles_to_metadata(profiles: Iterable[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """The list that goes under ``offered_qos_profiles`` in a version-9 ``metadata.yaml``."""
    return [normalize_qos_profile(profile) for profile in profiles]


def qos_profiles_to_yaml(profiles: Iterable[Mapping[str, Any]]) -> str:
    """The string rosbag2 stores as MCAP channel metadata ``offered_qos_profiles``.

    yaml-cpp's block style (which rosbag2 uses) without a trailing newline; ``[]``
    for no profiles, as yaml-cpp dumps an empty sequence.
    """
    normalized = qos_profiles_to_metadata(profiles)
    if not normalized:
        return "[]"
    text = yaml.safe_dump(normalized, sort_keys=False, default_flow_style=False)
    return text.rstrip("\n")


def qos_profiles_from_yaml(text: str | list | None) -> list[dict[str, Any]]:
    """Parse ``offered_qos_profiles`` from any rosbag2 version (string or list, ints or names)."""
    if text is None or text == "":
        return []
    if isinstance(text, str):
        try:
            loaded = yaml.safe_load(text)
        except yaml.YAMLError as exc:
            raise QosError(f"offered_qos_profiles is not valid YAML: {exc}") from None
    else:
        loaded = text
    if loaded is None:
        return []
    if not isinstance(loaded, list):
        raise QosError(f"offered_qos_profiles must be a YAML list, got {type(loaded).__name__}")
    return [normalize_qos_profile(profile) for profile in loaded]
