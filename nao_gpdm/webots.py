"""Reader for Webots ``.motion`` keyframe files and their playback as a Motion.

Format: a header ``#WEBOTS_MOTION,V1.0,<joint>,...``, then one line per pose,
``[[MM:]SS:]mmm,<pose name>,<value>,...`` with radians or ``*`` (joint not
specified in that pose). Blank lines are ignored.

Playback follows Webots' controller library (``src/controller/c/motion.c``): a
joint is commanded by linear interpolation between two keyframes when both
specify it; on a segment touching a ``*`` it is not commanded, so it holds its
last value (so a value with ``*`` on both sides is never reached). Before the
first keyframe the first pose is held, after the last the last pose. Two choices
the file format leaves open:

- A joint whose first keyframes are ``*`` starts at its first specified value
  (Webots would leave it wherever the robot happened to be).
- A joint never specified in any keyframe has no trajectory: :meth:`to_motion`
  drops it (the names are in :attr:`WebotsMotion.unspecified_joint_names`), and
  a model asking for it then gets a MissingJointError.

The result is the commanded target trajectory, not a simulated motor response.
"""

from __future__ import annotations

from dataclasses import dataclass
from os import PathLike
from pathlib import Path

import numpy as np

from nao_gpdm.motion import Motion, rate_of_steps

HEADER = "#WEBOTS_MOTION"
VERSION = "V1.0"


class WebotsFormatError(ValueError):
    """A malformed ``.motion`` file; the message names the file and line."""

    def __init__(self, path: Path, line: int, message: str) -> None:
        self.path = path
        self.line = line
        super().__init__(f"{path}:{line}: {message}")


@dataclass(frozen=True)
class WebotsMotion:
    """The keyframes of a ``.motion`` file; ``values`` is poses x joints, NaN for ``*``."""

    times: np.ndarray
    pose_names: tuple[str, ...]
    joint_names: tuple[str, ...]
    values: np.ndarray
    source: str = ""

    @property
    def duration(self) -> float:
        """Time of the last keyframe (playback starts at 0 s)."""
        return float(self.times[-1])

    def keyframe_rate_hz(self) -> float:
        """The keyframes' own rate (:func:`nao_gpdm.motion.rate_of_steps`; Webots' NAO
        motions keep one keyframe per 40 ms: 25 Hz)."""
        rate = rate_of_steps(np.diff(self.times))
        if rate is None:
            raise ValueError(f"{self.source or 'motion'}: one keyframe has no rate")
        return rate

    @property
    def unspecified_joint_names(self) -> tuple[str, ...]:
        """Joints that are ``*`` in every keyframe."""
        never = np.all(np.isnan(self.values), axis=0)
        return tuple(name for name, drop in zip(self.joint_names, never) if drop)

    def joint_positions(self, times: np.ndarray) -> np.ndarray:
        """Commanded positions (len(times) x joints) at ``times`` in seconds.

        Never-specified joints come out as NaN; :meth:`to_motion` drops them.
        """
        times = np.asarray(times, dtype=np.float64)
        if times.ndim != 1 or not np.all(np.isfinite(times)):
            raise ValueError("times must be a 1-D array of finite seconds")
        out = np.full((times.size, len(self.joint_names)), np.nan)
        last = len(self.times) - 1
        # Webots: at or before the first keyframe the first pose, at or after the last
        # keyframe the last pose; otherwise the segment a -> a + 1 with
        # times[a] < t <= times[a + 1] (a keyframe time belongs to the segment ending there).
        at_start = times <= self.times[0]
        at_end = (times >= self.times[last]) & ~at_start
        a = np.clip(np.searchsorted(self.times, times, side="left") - 1, 0, max(last - 1, 0))
        b = np.minimum(a + 1, last)
        span = np.where(b > a, self.times[b] - self.times[a], 1.0)
        u = (times - self.times[a]) / span
        for j in range(len(self.joint_names)):
            column = self.values[:, j]
            specified = ~np.isnan(column)
            if not specified.any():
                continue
            # held[k]: where the joint is at keyframe k after playing segments 0..k-1; a
            # segment touching a '*' leaves it where it was.
            held = np.empty(len(column))
            held[0] = column[0] if specified[0] else column[np.argmax(specified)]
            for k in range(1, len(column)):
                held[k] = column[k] if specified[k - 1] and specified[k] else held[k - 1]
            both = specified[a] & specified[b]
            with np.errstate(invalid="ignore"):
                interpolated = column[a] + u * (column[b] - column[a])
            out[:, j] = np.where(both, interpolated, held[a])
            out[at_start, j] = held[0]
            out[at_end, j] = column[last] if specified[last] else held[last]
        return out

    def to_motion(self, rate_hz: float = 100.0) -> Motion:
        """Play back from 0 s to the last keyframe on a ``rate_hz`` grid (see module doc)."""
        rate_hz = float(rate_hz)
        if not np.isfinite(rate_hz) or rate_hz <= 0:
            raise ValueError(f"rate_hz must be positive, got {rate_hz}")
        keep = [
            j for j, name in enumerate(self.joint_names) if name not in self.unspecified_joint_names
        ]
        if not keep:
            raise ValueError(f"{self.source or 'motion'}: no joint is specified in any keyframe")
        n_frames = int(np.floor(self.duration * rate_hz + 1e-9)) + 1
        times = np.arange(n_frames) / rate_hz
        positions = self.joint_positions(times)[:, keep]
        names = tuple(self.joint_names[j] for j in keep)
        return Motion(names, positions, times, source=self.source)


def _parse_time(token: str) -> int:
    """``[[MM:]SS:]mmm`` to milliseconds, as Webots' ``str_to_time``."""
    parts = token.split(":")
    if len(parts) > 3 or not all(part.isdigit() for part in parts):
        raise ValueError(f"expected a time [[MM:]SS:]mmm, found {token!r}")
    minutes, seconds, millis = ([0] * (3 - len(parts))) + [int(part) for part in parts]
    return minutes * 60_000 + seconds * 1000 + millis


def read_webots_motion(path: str | PathLike[str]) -> WebotsMotion:
    """Parse a ``.motion`` file; WebotsFormatError (a ValueError) names file and line."""
    path = Path(path)
    text = path.read_text(encoding="utf-8")
    lines = text.splitlines()
    if not lines or not lines[0].strip():
        raise WebotsFormatError(path, 1, f"empty file; expected a '{HEADER},{VERSION},...' header")
    header = [field.strip() for field in lines[0].split(",")]
    if header[0] != HEADER:
        raise WebotsFormatError(path, 1, f"expected header {HEADER!r}, found {header[0]!r}")
    if len(header) < 2 or header[1] != VERSION:
        found = header[1] if len(header) > 1 else "nothing"
        raise WebotsFormatError(path, 1, f"unsupported version {found!r}; expected {VERSION!r}")
    joint_names = tuple(header[2:])
    if not joint_names or any(not name for name in joint_names):
        raise WebotsFormatError(path, 1, "header must list joint names, none empty")
    if len(set(joint_names)) != len(joint_names):
        raise WebotsFormatError(path, 1, "duplicate joint names in header")

    times_ms: list[int] = []
    pose_names: list[str] = []
    rows: list[list[float]] = []
    for number, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        fields = [field.strip() for field in line.split(",")]
        if len(fields) != 2 + len(joint_names):
            raise WebotsFormatError(
                path,
                number,
                f"expected time, pose name and {len(joint_names)} values, "
                f"found {len(fields)} fields",
            )
        try:
            time_ms = _parse_time(fields[0])
        except ValueError as exc:
            raise WebotsFormatError(path, number, str(exc)) from None
        if times_ms and time_ms <= times_ms[-1]:
            raise WebotsFormatError(
                path,
                number,
                f"times must increase: {fields[0]} is not after the previous keyframe",
            )
        if not fields[1]:
            raise WebotsFormatError(path, number, "empty pose name")
        row: list[float] = []
        for name, field in zip(joint_names, fields[2:]):
            if field == "*":
                row.append(np.nan)
                continue
            try:
                value = float(field)
            except ValueError:
                raise WebotsFormatError(
                    path, number, f"value {field!r} for {name} is not a number or '*'"
                ) from None
            if not np.isfinite(value):
                raise WebotsFormatError(path, number, f"value {field!r} for {name} is not finite")
            row.append(value)
        times_ms.append(time_ms)
        pose_names.append(fields[1])
        rows.append(row)
    if not rows:
        raise WebotsFormatError(path, len(lines) + 1, "no keyframes after the header")
    return WebotsMotion(
        times=np.asarray(times_ms, dtype=np.float64) / 1000.0,
        pose_names=tuple(pose_names),
        joint_names=joint_names,
        values=np.asarray(rows, dtype=np.float64),
        source=str(path),
    )
