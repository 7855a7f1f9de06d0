"""Full ``ros2msg`` message definitions (with dependencies) and CDR (de)serialisation.

A rosbag2 MCAP stores, as the schema of each topic, the type's ``.msg`` text
followed by every type it depends on, each introduced by a line of 80 ``=`` and
``MSG: pkg/Type`` (rosbag2_cpp ``LocalMessageDefinitionSource``: dependencies in
sorted order, each type once, a blank-line join). Two sources, tried in order:

1. the installed ``share/<pkg>/msg/<Type>.msg`` files under ``AMENT_PREFIX_PATH``
   and the running Python prefix: the verbatim text rosbag2 itself would write;
2. the ROS 2 Jazzy typestore of ``rosbags``: the same fields without comments
   or defaults, available without any ROS installed.

``source="typestore"`` forces the second (deterministic on every machine, which
the shipped bags rely on). A type neither knows is "unknown": its
:class:`MessageDefinition` has an empty encoding and text, and the bag stores
a schema record with the type name only (MCAP's "no schema available").
"""

from __future__ import annotations

import logging
import os
import re
import sys
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

from nao_gpdm.bag.errors import MessageTypeError

if TYPE_CHECKING:
    from rosbags.typesys.store import Typestore

logger = logging.getLogger(__name__)

SEPARATOR = "=" * 80
# rosbag2_cpp's MSG_FIELD_TYPE_REGEX: the type token at the start of a field line.
_FIELD_TYPE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")
_PRIMITIVES = frozenset(
    "bool byte char float32 float64 int8 uint8 int16 uint16 int32 uint32 int64 uint64 string"
    " wstring".split()
)
_NAME = r"[a-zA-Z][a-zA-Z0-9_]*"
_TYPE_NAME = re.compile(rf"^({_NAME})/(?:({_NAME})/)?({_NAME})$")
_MAX_DEPTH = 50


@dataclass(frozen=True)
class MessageDefinition:
    """A type's schema as a bag stores it; ``encoding == ""`` means unknown (no schema)."""

    msgtype: str
    encoding: str
    text: str
    type_hash: str = ""

    @property
    def known(self) -> bool:
        return bool(self.encoding)


def normalize_msgtype(msgtype: str) -> str:
    """``pkg/Type`` or ``pkg/msg/Type`` -> ``pkg/msg/Type``; ValueError when malformed."""
    match = _TYPE_NAME.match(msgtype.strip()) if isinstance(msgtype, str) else None
    if not match:
        raise MessageTypeError(
            f"malformed message type {msgtype!r}; expected 'pkg/msg/Type' or 'pkg/Type'"
        )
    package, namespace, name = match.groups()
    return f"{package}/{namespace or 'msg'}/{name}"


@lru_cache(maxsize=1)
def jazzy_typestore() -> Typestore:
    """The ``rosbags`` typestore for ROS 2 Jazzy (built once; it takes a moment)."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


def _share_dirs() -> list[Path]:
    prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    prefixes.append(sys.prefix)
    seen: list[Path] = []
    for prefix in prefixes:
        share = Path(prefix) / "share"
        if share.is_dir() and share not in seen:
            seen.append(share)
    return seen


def _msg_file(msgtype: str, share_dirs: list[Path]) -> Path | None:
    package, namespace, name = normalize_msgtype(msgtype).split("/")
    for share in share_dirs:
        candidate = share / package / namespace / f"{name}.msg"
        if candidate.is_file():
            return candidate
    return None


def _dependencies(text: str, package: str) -> list[str]:
    found: set[str] = set()
    for match in _FIELD_TYPE.finditer(text):
        token = match.group(1)
        if token in _PRIMITIVES:
            continue
        found.add(token if "/" in token else f"{package}/{token}")
    return sorted(found)


def _definition_from_files(msgtype: str, share_dirs: list[Path]) -> str | None:
    seen: set[str] = set()

    def full_text(type_name: str, depth: int) -> str:
        if depth <= 0:
            raise MessageTypeError(f"dependency recursion too deep resolving {msgtype}")
        path = _msg_file(type_name, share_dirs)
        if path is None:
            raise FileNotFoundError(type_name)
        text = path.read_text(encoding="utf-8")
        result = text
        for dep in _dependencies(text, type_name.split("/", 1)[0]):
            if dep not in seen:
                seen.add(dep)
                result += f"\n{SEPARATOR}\nMSG: {dep}\n" + full_text(dep, depth - 1)
        return result

    try:
        return full_text(msgtype, _MAX_DEPTH)
    except FileNotFoundError as missing:
        if str(missing) != msgtype:
            logger.debug("%s: dependency %s has no .msg file", msgtype, missing)
        return None


def _type_hash(msgtype: str) -> str:
    store = jazzy_typestore()
    if msgtype in store.fielddefs:
        return store.hash_rihs01(msgtype)
    return ""


def message_definition(
    msgtype: str, *, source: Literal["auto", "files", "typestore"] = "auto"
) -> MessageDefinition:
    """The full ``ros2msg`` definition of ``msgtype``, or an unknown one (empty encoding)."""
    if source not in ("auto", "files", "typestore"):
        raise ValueError(f"source must be 'auto', 'files' or 'typestore', got {source!r}")
    canonical = normalize_msgtype(msgtype)
    text: str | None = None
    if source in ("auto", "files"):
        text = _definition_from_files(canonical, _share_dirs())
    if text is None and source in ("auto", "typestore"):
        store = jazzy_typestore()
        if canonical in store.fielddefs:
            text, _ = store.generate_msgdef(canonical, ros_version=2)
    if text is None:
        return MessageDefinition(canonical, "", "", "")
    return MessageDefinition(canonical, "ros2msg", text, _type_hash(canonical))


def deserialize_cdr(data: bytes | memoryview, msgtype: str) -> Any:
    """Decode CDR bytes of a Jazzy message type into rosbags' dataclass objects."""
    return jazzy_typestore().deserialize_cdr(data, normalize_msgtype(msgtype))


def serialize_cdr(message: Any, msgtype: str) -> bytes:
    """Encode a rosbags message object as little-endian CDR bytes."""
    return bytes(jazzy_typestore().serialize_cdr(message, normalize_msgtype(msgtype)))


def message_class(msgtype: str) -> Any:
    """The rosbags dataclass for a Jazzy message type (to build messages to serialise)."""
    store = jazzy_typestore()
    canonical = normalize_msgtype(msgtype)
    if canonical not in store.fielddefs:
        raise MessageTypeError(f"message type {canonical} is not in the ROS 2 Jazzy typestore")
    return store.types[canonical]
