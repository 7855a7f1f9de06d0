"""``metadata.yaml`` of a rosbag2 bag directory: version 9 written, versions 4-9 read.

Layout and key order follow rosbag2 Jazzy (``rosbag2_storage/metadata_io``), so
``ros2 bag info`` / ``ros2 bag play`` accept the file; times are nanoseconds.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from nao_gpdm.bag.errors import MetadataError, QosError
from nao_gpdm.bag.qos import qos_profiles_from_yaml, qos_profiles_to_metadata

METADATA_FILENAME = "metadata.yaml"
METADATA_VERSION = 9
ROS_DISTRO = "jazzy"


@dataclass
class TopicMetadata:
    """One topic of a bag and how many messages it holds."""

    name: str
    type: str
    serialization_format: str = "cdr"
    offered_qos_profiles: list[dict[str, Any]] = field(default_factory=list)
    type_description_hash: str = ""
    message_count: int = 0


@dataclass
class FileMetadata:
    """One storage file of a bag (path relative to the bag directory)."""

    path: str
    starting_time_ns: int
    duration_ns: int
    message_count: int


@dataclass
class BagMetadata:
    """The content of ``metadata.yaml``."""

    topics: list[TopicMetadata]
    files: list[FileMetadata]
    starting_time_ns: int = 0
    duration_ns: int = 0
    message_count: int = 0
    version: int = METADATA_VERSION
    storage_identifier: str = "mcap"
    compression_format: str = ""
    compression_mode: str = ""
    custom_data: dict[str, str] | None = None
    ros_distro: str = ROS_DISTRO

    @property
    def relative_file_paths(self) -> list[str]:
        return [f.path for f in self.files]


def summarize_files(
    topics: list[TopicMetadata], files: list[FileMetadata], **kwargs: Any
) -> BagMetadata:
    """A BagMetadata whose bag-wide start, duration and count come from its files."""
    used = [f for f in files if f.message_count > 0]
    if used:
        start = min(f.starting_time_ns for f in used)
        end = max(f.starting_time_ns + f.duration_ns for f in used)
    else:
        start = end = 0
    return BagMetadata(
        topics=topics,
        files=files,
        starting_time_ns=start,
        duration_ns=end - start,
        message_count=sum(f.message_count for f in files),
        **kwargs,
    )


class _IndentedDumper(yaml.SafeDumper):
    """Indent sequences inside mappings, as yaml-cpp (and so rosbag2) does."""

    def increase_indent(self, flow: bool = False, indentless: bool = False) -> Any:
        return super().increase_indent(flow, False)


def metadata_to_dict(metadata: BagMetadata) -> dict[str, Any]:
    info: dict[str, Any] = {
        "version": metadata.version,
        "storage_identifier": metadata.storage_identifier,
        "duration": {"nanoseconds": int(metadata.duration_ns)},
        "starting_time": {"nanoseconds_since_epoch": int(metadata.starting_time_ns)},
        "message_count": int(metadata.message_count),
        "topics_with_message_count": [
            {
                "topic_metadata": {
                    "name": t.name,
                    "type": t.type,
                    "serialization_format": t.serialization_format,
                    "offered_qos_profiles": qos_profiles_to_metadata(t.offered_qos_profiles),
                    "type_description_hash": t.type_description_hash,
                },
                "message_count": int(t.message_count),
            }
            for t in metadata.topics
        ],
        "compression_format": metadata.compression_format,
        "compression_mode": metadata.compression_mode,
        "relative_file_paths": metadata.relative_file_paths,
        "files": [
            {
                "path": f.path,
                "starting_time": {"nanoseconds_since_epoch": int(f.starting_time_ns)},
                "duration": {"nanoseconds": int(f.duration_ns)},
                "message_count": int(f.message_count),
            }
            for f in metadata.files
        ],
        "custom_data": dict(metadata.custom_data) if metadata.custom_data else None,
        "ros_distro": metadata.ros_distro,
    }
    return {"rosbag2_bagfile_information": info}


def metadata_to_yaml(metadata: BagMetadata) -> str:
    return yaml.dump(
        metadata_to_dict(metadata),
        Dumper=_IndentedDumper,
        sort_keys=False,
        default_flow_style=False,
        width=4096,
    )


def write_metadata(bag_dir: str | os.PathLike[str], metadata: BagMetadata) -> Path:
    """Write ``bag_dir/metadata.yaml`` atomically (temp file, fsync, rename)."""
    path = Path(bag_dir) / METADATA_FILENAME
    tmp = path.with_name(METADATA_FILENAME + ".tmp")
    with open(tmp, "w", encoding="utf-8") as stream:
        stream.write(metadata_to_yaml(metadata))
        stream.flush()
        os.fsync(stream.fileno())
    os.replace(tmp, path)
    return path


def _get(mapping: Any, key: str, where: str) -> Any:
    if not isinstance(mapping, dict) or key not in mapping:
        raise MetadataError(f"{where}: missing key {key!r}")
    return mapping[key]


def read_metadata(bag_dir: str | os.PathLike[str]) -> BagMetadata:
    """Parse ``bag_dir/metadata.yaml`` (rosbag2 versions 4-9)."""
    path = Path(bag_dir) / METADATA_FILENAME
    try:
        loaded = yaml.safe_load(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise MetadataError(f"{path} does not exist") from None
    except yaml.YAMLError as exc:
        raise MetadataError(f"{path} is not valid YAML: {exc}") from None
    where = str(path)
    info = _get(loaded, "rosbag2_bagfile_information", where)
    version = int(_get(info, "version", where))
    if not 4 <= version <= METADATA_VERSION:
        raise MetadataError(f"{where}: metadata version {version} is not supported (4-9)")
    topics = []
    for entry in _get(info, "topics_with_message_count", where) or []:
        meta = _get(entry, "topic_metadata", where)
        try:
            qos = qos_profiles_from_yaml(meta.get("offered_qos_profiles", ""))
        except QosError as exc:
            raise MetadataError(f"{where}: topic {meta.get('name')!r}: {exc}") from None
        topics.append(
            TopicMetadata(
                name=_get(meta, "name", where),
                type=_get(meta, "type", where),
                serialization_format=_get(meta, "serialization_format", where),
                offered_qos_profiles=qos,
                type_description_hash=meta.get("type_description_hash", "") or "",
                message_count=int(_get(entry, "message_count", where)),
            )
        )
    relative = list(_get(info, "relative_file_paths", where) or [])
    files_info = {f["path"]: f for f in info.get("files") or [] if isinstance(f, dict)}
    files = []
    for rel in relative:
        entry = files_info.get(rel)
        if entry is None:
            files.append(FileMetadata(rel, 0, 0, 0))
            continue
        files.append(
            FileMetadata(
                path=rel,
                starting_time_ns=int(entry["starting_time"]["nanoseconds_since_epoch"]),
                duration_ns=int(entry["duration"]["nanoseconds"]),
                message_count=int(entry["message_count"]),
            )
        )
    return BagMetadata(
        topics=topics,
        files=files,
        starting_time_ns=int(_get(info, "starting_time", where)["nanoseconds_since_epoch"]),
        duration_ns=int(_get(info, "duration", where)["nanoseconds"]),
        message_count=int(_get(info, "message_count", where)),
        version=version,
        storage_identifier=_get(info, "storage_identifier", where),
        compression_format=info.get("compression_format", "") or "",
        compression_mode=info.get("compression_mode", "") or "",
        custom_data=info.get("custom_data") or None,
        ros_distro=info.get("ros_distro", "") or "",
    )
