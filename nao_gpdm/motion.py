"""The Motion container: named joint trajectories sampled at increasing times."""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from nao_gpdm.joints import JointMapper


def rate_of_steps(steps_s: np.ndarray) -> float | None:
    """A recording's own rate from its steps between samples (s): 1 / the median of the
    positive ones, to three significant digits (so receive-time jitter does not move it:
    the sim's 100 Hz bags read 99.99 Hz to four). None when no step is positive."""
    steps_s = np.asarray(steps_s, dtype=float)
    positive = steps_s[steps_s > 0]
    if positive.size == 0:
        return None
    return float(f"{1.0 / float(np.median(positive)):.3g}")


@dataclass
class Motion:
    """N frames of J named channels (radians for NAO joints) at times in seconds.

    ``positions`` is N x J float64, ``times`` strictly increasing. Channels need
    not be NAO joints (mocap channels are fine); only :meth:`select` maps by name.
    Positions must be finite: a gap in a recording is the reader's to resolve.
    """

    joint_names: tuple[str, ...]
    positions: np.ndarray
    times: np.ndarray
    source: str = ""

    def __post_init__(self) -> None:
        self.joint_names = tuple(str(name) for name in self.joint_names)
        duplicates = sorted(n for n, count in Counter(self.joint_names).items() if count > 1)
        if duplicates:
            raise ValueError(f"Motion: duplicate joint name(s): {', '.join(duplicates)}")
        self.positions = np.asarray(self.positions, dtype=np.float64)
        self.times = np.asarray(self.times, dtype=np.float64)
        if self.positions.ndim != 2:
            raise ValueError(
                f"Motion: positions must be 2-D (frames x joints), got shape {self.positions.shape}"
            )
        n_frames, n_joints = self.positions.shape
        if n_joints != len(self.joint_names):
            raise ValueError(
                f"Motion: positions have {n_joints} columns but there are "
                f"{len(self.joint_names)} joint names"
            )
        if n_frames == 0:
            raise ValueError("Motion: no frames")
        if self.times.shape != (n_frames,):
            raise ValueError(
                f"Motion: times must have shape ({n_frames},) to match positions, "
                f"got {self.times.shape}"
            )
        if not np.all(np.isfinite(self.times)):
            raise ValueError("Motion: times contain NaN or infinity")
        steps = np.diff(self.times)
        if np.any(steps <= 0):
            first = int(np.flatnonzero(steps <= 0)[0])
            raise ValueError(
                f"Motion: times must be strictly increasing; frame {first + 1} at "
                f"{self.times[first + 1]!r} s follows {self.times[first]!r} s"
            )
        bad = ~np.isfinite(self.positions)
        if bad.any():
            frame, joint = np.argwhere(bad)[0]
            raise ValueError(
                f"Motion: {int(bad.sum())} non-finite position(s), first at frame {frame} "
                f"joint {self.joint_names[joint]}"
            )

    @property
    def n_frames(self) -> int:
        return int(self.positions.shape[0])

    @property
    def duration(self) -> float:
        """Seconds from the first to the last frame."""
        return float(self.times[-1] - self.times[0])

    @property
    def rate_hz(self) -> float:
        """Sampling rate from the median frame interval."""
        if self.n_frames < 2:
            raise ValueError("Motion: the rate of a single frame is undefined")
        return float(1.0 / np.median(np.diff(self.times)))

    def select(self, joint_names: Sequence[str]) -> np.ndarray:
        """N x len(joint_names) positions by name (Hip-YawPitch folded; MissingJointError)."""
        return JointMapper(self.joint_names, joint_names)(self.positions)

    def slice(self, start: int | None = None, stop: int | None = None) -> Motion:
        """Frames ``start:stop`` (Python slice semantics) as a new Motion."""
        frames = slice(start, stop)
        times = self.times[frames]
        if times.size == 0:
            raise ValueError(f"Motion.slice({start}, {stop}) selects no frames of {self.n_frames}")
        return Motion(self.joint_names, self.positions[frames].copy(), times.copy(), self.source)

    def resample(self, rate_hz: float) -> Motion:
        """Linear interpolation onto a uniform grid from the first time, at ``rate_hz``."""
        rate_hz = float(rate_hz)
        if not np.isfinite(rate_hz) or rate_hz <= 0:
            raise ValueError(f"Motion.resample: rate_hz must be positive, got {rate_hz}")
        # The tolerance keeps the last frame when the duration is a whole number of steps.
        n_out = int(np.floor(self.duration * rate_hz + 1e-9)) + 1
        times = self.times[0] + np.arange(n_out) / rate_hz
        positions = np.empty((n_out, len(self.joint_names)))
        for j in range(len(self.joint_names)):
            positions[:, j] = np.interp(times, self.times, self.positions[:, j])
        return Motion(self.joint_names, positions, times, self.source)
