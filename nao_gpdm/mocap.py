"""Acclaim ASF/AMC motion capture (the CMU database's format) as a Motion.

ASF is the skeleton: units, the root's channel order and, per bone, its degrees
of freedom in file order. AMC holds frames: a frame-number line, then one line per
bone with its values (root: the ``:root order`` channels, translations then
rotations). A Motion's channels are named ``<bone>_<dof>`` (``root_tx``,
``lfemur_rx``), root first, then the bones in ASF order. Angles become radians
(unless the file says ``:RADIANS``); root translations stay in the file's length
units. Every frame must give every bone that has degrees of freedom.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from os import PathLike
from pathlib import Path
from types import MappingProxyType

import numpy as np

from nao_gpdm.motion import Motion

_ROOT_CHANNELS = frozenset({"tx", "ty", "tz", "rx", "ry", "rz"})
_BONE_DOFS = frozenset({"rx", "ry", "rz", "tx", "ty", "tz", "l"})


class MocapFormatError(ValueError):
    """A malformed ASF or AMC file; the message names the file and line."""

    def __init__(self, path: Path, line: int, message: str) -> None:
        self.path = path
        self.line = line
        super().__init__(f"{path}:{line}: {message}")


@dataclass(frozen=True)
class Bone:
    """One ASF bone: its degrees of freedom in the order AMC lists their values."""

    id: int
    name: str
    direction: tuple[float, float, float]
    length: float
    axis: tuple[float, float, float]
    axis_order: str
    dof: tuple[str, ...] = ()
    limits: tuple[tuple[float, float], ...] = ()


@dataclass(frozen=True)
class Skeleton:
    """An ASF skeleton. ``units`` as written (``angle`` is ``deg`` or ``rad``)."""

    name: str
    units: Mapping[str, str]
    root_order: tuple[str, ...]
    root_axis: str
    bones: Mapping[str, Bone]
    hierarchy: Mapping[str, tuple[str, ...]] = field(default_factory=dict)
    source: str = ""

    @property
    def angle_unit(self) -> str:
        return self.units.get("angle", "deg").lower()

    @property
    def channel_names(self) -> tuple[str, ...]:
        """``root_<channel>`` then ``<bone>_<dof>`` for every bone with dofs, ASF order."""
        names = [f"root_{channel}" for channel in self.root_order]
        for bone in self.bones.values():
            names.extend(f"{bone.name}_{dof}" for dof in bone.dof)
        return tuple(names)


def _lines(path: Path) -> Iterator[tuple[int, str]]:
    """Non-blank, non-comment lines with their 1-based numbers, stripped."""
    with path.open(encoding="utf-8", errors="strict") as stream:
        for number, raw in enumerate(stream, start=1):
            line = raw.strip()
            if line and not line.startswith("#"):
                yield number, line


def _floats(path: Path, number: int, tokens: list[str], count: int, what: str) -> list[float]:
    if len(tokens) != count:
        raise MocapFormatError(path, number, f"{what}: expected {count} numbers, got {len(tokens)}")
    try:
        values = [float(token) for token in tokens]
    except ValueError:
        raise MocapFormatError(
            path, number, f"{what}: not a number in {' '.join(tokens)}"
        ) from None
    if not all(np.isfinite(values)):
        raise MocapFormatError(path, number, f"{what}: non-finite value")
    return values


@dataclass
class _BoneBuilder:
    line: int
    id: int | None = None
    name: str | None = None
    direction: tuple[float, float, float] | None = None
    length: float | None = None
    axis: tuple[float, float, float] | None = None
    axis_order: str = "XYZ"
    dof: tuple[str, ...] = ()
    limits: list[tuple[float, float]] = field(default_factory=list)

    def finish(self, path: Path) -> Bone:
        if self.id is None or self.name is None:
            raise MocapFormatError(path, self.line, "bone without 'id' or 'name'")
        if self.direction is None or self.length is None or self.axis is None:
            raise MocapFormatError(
                path, self.line, f"bone {self.name}: 'direction', 'length' and 'axis' are required"
            )
        if self.limits and len(self.limits) != len(self.dof):
            raise MocapFormatError(
                path,
                self.line,
                f"bone {self.name}: {len(self.limits)} limits for {len(self.dof)} dofs",
            )
        return Bone(
            id=self.id,
            name=self.name,
            direction=self.direction,
            length=self.length,
            axis=self.axis,
            axis_order=self.axis_order,
            dof=self.dof,
            limits=tuple(self.limits),
        )


def _parse_limit(path: Path, number: int, text: str) -> tuple[float, float]:
    inner = text.strip()
    if not (inner.startswith("(") and inner.endswith(")")):
        raise MocapFormatError(path, number, f"limits: expected '(lo hi)', got {text!r}")
    low, high = _floats(path, number, inner[1:-1].split(), 2, "limits")
    return low, high


def read_asf(path: str | PathLike[str]) -> Skeleton:
    """Parse an ASF skeleton; MocapFormatError (a ValueError) names file and line."""
    path = Path(path)
    name = ""
    units: dict[str, str] = {}
    root_order: tuple[str, ...] = ()
    root_axis = "XYZ"
    bones: dict[str, Bone] = {}
    hierarchy: dict[str, tuple[str, ...]] = {}
    section = ""
    bone: _BoneBuilder | None = None
    in_limits = False
    last_number = 0
    for number, line in _lines(path):
        last_number = number
        tokens = line.split()
        keyword = tokens[0]
        if keyword.startswith(":"):
            if bone is not None:
                raise MocapFormatError(path, number, f"section {keyword} inside an unfinished bone")
            section = keyword[1:].lower()
            if section == "name":
                name = " ".join(tokens[1:])
            continue
        if section == "units":
            if len(tokens) != 2:
                raise MocapFormatError(path, number, f"units: expected 'key value', got {line!r}")
            units[tokens[0].lower()] = tokens[1]
        elif section == "root":
            if keyword == "order":
                order = tuple(token.lower() for token in tokens[1:])
                if not order or not set(order) <= _ROOT_CHANNELS or len(set(order)) != len(order):
                    raise MocapFormatError(path, number, f"root order: bad channels {line!r}")
                root_order = order
            elif keyword == "axis" and len(tokens) == 2:
                root_axis = tokens[1]
        elif section == "bonedata":
            if keyword == "begin":
                if bone is not None:
                    raise MocapFormatError(path, number, "'begin' before the previous bone's 'end'")
                bone, in_limits = _BoneBuilder(number), False
                continue
            if bone is None:
                raise MocapFormatError(path, number, f"{keyword!r} outside a begin/end block")
            if keyword == "end":
                finished = bone.finish(path)
                if finished.name in bones or finished.name == "root":
                    raise MocapFormatError(path, number, f"duplicate bone {finished.name!r}")
                bones[finished.name] = finished
                bone = None
                continue
            if keyword == "limits":
                in_limits = True
                bone.limits.append(_parse_limit(path, number, line[len("limits") :]))
                continue
            if in_limits and keyword.startswith("("):
                bone.limits.append(_parse_limit(path, number, line))
                continue
            in_limits = False
            if keyword == "id":
                try:
                    bone.id = int(tokens[1])
                except (IndexError, ValueError):
                    raise MocapFormatError(path, number, f"bad bone id {line!r}") from None
            elif keyword == "name":
                if len(tokens) != 2:
                    raise MocapFormatError(path, number, f"bad bone name {line!r}")
                bone.name = tokens[1]
            elif keyword == "direction":
                x, y, z = _floats(path, number, tokens[1:], 3, "direction")
                bone.direction = (x, y, z)
            elif keyword == "length":
                bone.length = _floats(path, number, tokens[1:], 1, "length")[0]
            elif keyword == "axis":
                if len(tokens) != 5:
                    raise MocapFormatError(path, number, "axis: expected 3 angles and an order")
                x, y, z = _floats(path, number, tokens[1:4], 3, "axis")
                bone.axis, bone.axis_order = (x, y, z), tokens[4]
            elif keyword == "dof":
                dof = tuple(token.lower() for token in tokens[1:])
                if not dof or not set(dof) <= _BONE_DOFS or len(set(dof)) != len(dof):
                    raise MocapFormatError(path, number, f"bad dof list {line!r}")
                bone.dof = dof
            # Other bone keywords (bodymass, cofmass) do not affect the channels.
        elif section == "hierarchy":
            if keyword in ("begin", "end"):
                continue
            hierarchy[keyword] = tuple(tokens[1:])
    if bone is not None:
        raise MocapFormatError(path, last_number, "file ends inside a bone block")
    if not root_order:
        raise MocapFormatError(path, last_number, "no ':root' section with an 'order' line")
    if not bones:
        raise MocapFormatError(path, last_number, "no bones in ':bonedata'")
    unit = units.get("angle", "deg").lower()
    if unit not in ("deg", "rad"):
        raise MocapFormatError(path, last_number, f"unknown angle unit {unit!r}")
    return Skeleton(
        name=name,
        units=MappingProxyType(units),
        root_order=root_order,
        root_axis=root_axis,
        bones=MappingProxyType(bones),
        hierarchy=MappingProxyType(hierarchy),
        source=str(path),
    )


def read_amc(path: str | PathLike[str], skeleton: Skeleton, rate_hz: float = 120.0) -> Motion:
    """Parse AMC frames against ``skeleton``; times are (frame - first frame) / rate_hz.

    Channels are :attr:`Skeleton.channel_names`; rotations in radians, root
    translations in the skeleton's length units.
    """
    path = Path(path)
    rate_hz = float(rate_hz)
    if not np.isfinite(rate_hz) or rate_hz <= 0:
        raise ValueError(f"rate_hz must be positive, got {rate_hz}")
    channel_names = skeleton.channel_names
    # Column ranges per bone and which columns hold angles.
    columns: dict[str, slice] = {"root": slice(0, len(skeleton.root_order))}
    is_angle = [channel.startswith("r") for channel in skeleton.root_order]
    start = len(skeleton.root_order)
    for bone in skeleton.bones.values():
        if bone.dof:
            columns[bone.name] = slice(start, start + len(bone.dof))
            start += len(bone.dof)
            is_angle.extend(dof.startswith("r") for dof in bone.dof)
    in_degrees = skeleton.angle_unit == "deg"

    frame_numbers: list[int] = []
    rows: list[np.ndarray] = []
    row: np.ndarray | None = None
    seen: set[str] = set()
    frame_line = 0

    def finish() -> None:
        missing = [name for name in columns if name not in seen]
        if missing:
            raise MocapFormatError(
                path,
                frame_line,
                f"frame {frame_numbers[-1]} is truncated: no values for {', '.join(missing)}",
            )
        rows.append(row)  # type: ignore[arg-type]

    last_number = 0
    for number, line in _lines(path):
        last_number = number
        if line.startswith(":"):
            keyword = line.upper()
            if keyword == ":RADIANS":
                in_degrees = False
            elif keyword == ":DEGREES":
                in_degrees = True
            continue
        tokens = line.split()
        if len(tokens) == 1 and tokens[0].isdigit():
            if row is not None:
                finish()
            frame = int(tokens[0])
            if frame_numbers and frame <= frame_numbers[-1]:
                raise MocapFormatError(
                    path, number, f"frame {frame} does not follow frame {frame_numbers[-1]}"
                )
            frame_numbers.append(frame)
            row = np.full(len(channel_names), np.nan)
            seen = set()
            frame_line = number
            continue
        bone_name = tokens[0]
        if row is None:
            raise MocapFormatError(path, number, f"{bone_name!r} before the first frame number")
        if bone_name not in columns:
            problem = "has no degrees of freedom" if bone_name in skeleton.bones else "is not"
            raise MocapFormatError(
                path, number, f"bone {bone_name!r} {problem} in the skeleton {skeleton.source}"
            )
        if bone_name in seen:
            raise MocapFormatError(path, number, f"bone {bone_name!r} twice in one frame")
        target = columns[bone_name]
        row[target] = _floats(path, number, tokens[1:], target.stop - target.start, bone_name)
        seen.add(bone_name)
    if row is None:
        raise MocapFormatError(path, max(last_number, 1), "no frames")
    finish()

    positions = np.vstack(rows)
    if in_degrees:
        angle_columns = np.flatnonzero(is_angle)
        positions[:, angle_columns] = np.deg2rad(positions[:, angle_columns])
    times = (np.asarray(frame_numbers, dtype=np.float64) - frame_numbers[0]) / rate_hz
    return Motion(channel_names, positions, times, source=str(path))
