"""``nao-gpdm bag info``: the text ``ros2 bag info`` prints, plus each topic's offered QoS."""

from __future__ import annotations

import os
import time
from typing import Any

from nao_gpdm.bag.reader import BagInfo, bag_info

_LABEL_WIDTH = 19  # "Topic information: " - ros2 bag info aligns every value here
_NS = 1_000_000_000


def format_size(size: int) -> str:
    """Bytes in binary units with one decimal, as rosbag2 prints them."""
    units = ("B", "KiB", "MiB", "GiB", "TiB")
    value = float(size)
    for unit in units:
        if value < 1024 or unit == units[-1]:
            return f"{int(value)} {unit}" if unit == "B" else f"{value:.1f} {unit}"
        value /= 1024
    raise AssertionError("unreachable")


def format_time(time_ns: int) -> str:
    """``Mon DD YYYY HH:MM:SS.nnnnnnnnn (seconds.nanoseconds)`` in local time."""
    seconds, nanos = divmod(int(time_ns), _NS)
    local = time.strftime("%b %d %Y %H:%M:%S", time.localtime(seconds))
    return f"{local}.{nanos:09d} ({seconds}.{nanos:09d})"


def format_duration(duration_ns: int) -> str:
    seconds, nanos = divmod(int(duration_ns), _NS)
    return f"{seconds}.{nanos:09d}s"


def format_qos(profile: dict[str, Any]) -> str:
    """One offered profile on one line: reliability, history(depth), durability, ..."""
    history = profile["history"]
    if history == "keep_last":
        history = f"keep_last({profile['depth']})"
    parts = [profile["reliability"], history, profile["durability"], profile["liveliness"]]
    return ", ".join(parts)


def _block(label: str, lines: list[str]) -> list[str]:
    if not lines:
        return [label.ljust(_LABEL_WIDTH)]
    out = [label.ljust(_LABEL_WIDTH) + lines[0]]
    out.extend(" " * _LABEL_WIDTH + line for line in lines[1:])
    return out


def format_bag_info(info: BagInfo) -> str:
    meta = info.metadata
    lines = [""]
    lines += _block("Files:", [f.path for f in meta.files])
    lines += _block("Bag size:", [format_size(info.size_bytes)])
    lines += _block("Storage id:", [meta.storage_identifier])
    lines += _block("ROS Distro:", [meta.ros_distro or "unknown"])
    lines += _block("Duration:", [format_duration(meta.duration_ns)])
    lines += _block("Start:", [format_time(meta.starting_time_ns)])
    lines += _block("End:", [format_time(meta.starting_time_ns + meta.duration_ns)])
    lines += _block("Messages:", [str(meta.message_count)])
    topic_lines = []
    for topic in meta.topics:
        topic_lines.append(
            f"Topic: {topic.name} | Type: {topic.type} | Count: {topic.message_count} | "
            f"Serialization Format: {topic.serialization_format}"
        )
        for profile in topic.offered_qos_profiles:
            topic_lines.append(f"  Offered QoS: {format_qos(profile)}")
    lines += _block("Topic information:", topic_lines)
    lines += _block("Services:", ["0"])
    lines += _block("Service information:", [])
    if not info.from_metadata_file:
        lines.append("(no metadata.yaml: read from the MCAP summaries)")
    return "\n".join(lines) + "\n"


def bag_info_text(path: str | os.PathLike[str]) -> str:
    return format_bag_info(bag_info(path))
