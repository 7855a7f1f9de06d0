"""Motions -> bags: sensor_msgs/JointState CDR without rclpy, reproducible to the byte.

Each frame of a :class:`nao_gpdm.motion.Motion` becomes one JointState (names =
the motion's joint names, positions in radians, no velocity or effort) whose
``header.stamp``, log time and publish time are ``epoch_ns + round(t * 1e9)``.
The default epoch is fixed (:data:`EPOCH_NS`, 2023-11-14 22:13:20 UTC) rather
than the current time, so converting the same motion twice gives identical
files. The schema comes from the rosbags typestore (``source="typestore"``), the
same on every machine; the topic offers naoqi_driver's QoS (RELIABLE,
KEEP_LAST 10, VOLATILE), which a player then reuses.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from nao_gpdm.bag.msgdefs import message_class, message_definition, serialize_cdr
from nao_gpdm.bag.writer import BagWriter
from nao_gpdm.motion import Motion

JOINT_STATE_TYPE = "sensor_msgs/msg/JointState"
EPOCH_NS = 1_700_000_000 * 1_000_000_000
_NS = 1_000_000_000
# What a default-QoS rclpy/rclcpp publisher with depth 10 reports to the graph in Jazzy.
NAOQI_JOINT_STATES_QOS: dict[str, Any] = {
    "history": "keep_last",
    "depth": 10,
    "reliability": "reliable",
    "durability": "volatile",
    "deadline": 2**63 - 1,
    "lifespan": 2**63 - 1,
    "liveliness": "automatic",
    "liveliness_lease_duration": 2**63 - 1,
    "avoid_ros_namespace_conventions": False,
}


def joint_state_cdr(
    names: Sequence[str],
    positions: np.ndarray | Sequence[float],
    stamp_ns: int,
    *,
    velocities: np.ndarray | Sequence[float] = (),
    efforts: np.ndarray | Sequence[float] = (),
    frame_id: str = "",
) -> bytes:
    """One sensor_msgs/JointState as CDR bytes (lengths are not checked: bad input is allowed)."""
    joint_state = message_class(JOINT_STATE_TYPE)
    header_type = message_class("std_msgs/msg/Header")
    time_type = message_class("builtin_interfaces/msg/Time")
    sec, nanosec = divmod(int(stamp_ns), _NS)
    message = joint_state(
        header=header_type(stamp=time_type(sec=sec, nanosec=nanosec), frame_id=frame_id),
        name=[str(n) for n in names],
        position=np.ascontiguousarray(positions, dtype=np.float64),
        velocity=np.ascontiguousarray(velocities, dtype=np.float64),
        effort=np.ascontiguousarray(efforts, dtype=np.float64),
    )
    return serialize_cdr(message, JOINT_STATE_TYPE)


def write_motion_bag(
    motion: Motion,
    path: str | os.PathLike[str],
    *,
    topic: str = "/joint_states",
    epoch_ns: int = EPOCH_NS,
    offered_qos: Mapping[str, Any] = NAOQI_JOINT_STATES_QOS,
    custom_data: Mapping[str, str] | None = None,
) -> Path:
    """Write ``motion`` as a one-topic JointState bag at ``path`` (a new directory)."""
    stamps = epoch_ns + np.round(np.asarray(motion.times) * _NS).astype(np.int64)
    if np.any(np.diff(stamps) <= 0):
        raise ValueError("motion times collapse to equal nanosecond stamps")
    if stamps[0] < 0:
        raise ValueError(f"epoch_ns {epoch_ns} puts the first stamp before 1970")
    data = {"source": motion.source} if motion.source else {}
    data.update(custom_data or {})
    # Serialise first, so that bad input fails before a half-written bag exists.
    payloads = [
        joint_state_cdr(motion.joint_names, positions, stamp)
        for stamp, positions in zip(stamps.tolist(), motion.positions)
    ]
    with BagWriter(path, flush_interval_s=None, custom_data=data or None) as writer:
        writer.add_topic(
            topic,
            JOINT_STATE_TYPE,
            offered_qos_profiles=[dict(offered_qos)],
            definition=message_definition(JOINT_STATE_TYPE, source="typestore"),
        )
        for stamp, payload in zip(stamps.tolist(), payloads):
            writer.write(topic, payload, stamp)
    return Path(path)
