"""Reading and writing motions as files: ``.npz``, ``.csv``, Webots ``.motion`` and bags.

:func:`load_motion` is the one entry point the command line uses for "a motion
from a file"; bag directories go through :mod:`nao_gpdm.bag.dataset` (the ``ros``
extra), so reading them needs ``mcap`` and ``rosbags`` but not rclpy.
"""

from __future__ import annotations

import csv
import logging
import os
from pathlib import Path

import numpy as np

from nao_gpdm.motion import Motion

log = logging.getLogger(__name__)

MOTION_SUFFIXES = (".npz", ".csv", ".motion")


def save_motion(motion: Motion, path: str | os.PathLike) -> Path:
    """Write ``motion`` as ``.npz`` (arrays + names) or ``.csv`` (``time`` then one column a joint)."""
    path = Path(path)
    if path.suffix == ".npz":
        np.savez(
            path,
            joint_names=np.array(motion.joint_names),
            positions=motion.positions,
            times=motion.times,
            source=np.array(motion.source),
        )
    elif path.suffix == ".csv":
        with path.open("w", newline="") as handle:
            writer = csv.writer(handle)
            writer.writerow(["time", *motion.joint_names])
            for t, row in zip(motion.times, motion.positions):
                writer.writerow([repr(float(t)), *(repr(float(v)) for v in row)])
    else:
        raise ValueError(f"{path}: unknown motion file type {path.suffix!r}; use .npz or .csv")
    return path


def load_motion(
    path: str | os.PathLike, topic: str = "/joint_states", rate_hz: float = 100.0
) -> Motion:
    """A motion from ``.npz``/``.csv`` (as :func:`save_motion` writes), Webots ``.motion``,
    or a rosbag2 directory (the longest clean segment of ``topic``, resampled to ``rate_hz``)."""
    path = Path(path)
    if not path.exists():
        raise ValueError(f"{path}: no such file or bag directory")
    if path.is_dir():
        return _load_bag(path, topic, rate_hz)
    if path.suffix == ".npz":
        try:
            with np.load(path, allow_pickle=False) as data:
                return Motion(
                    joint_names=tuple(str(n) for n in data["joint_names"]),
                    positions=data["positions"],
                    times=data["times"],
                    source=str(data["source"]) if "source" in data else str(path),
                )
        except KeyError as exc:
            raise ValueError(f"{path}: not a motion file (missing {exc})") from exc
    if path.suffix == ".csv":
        with path.open(newline="") as handle:
            rows = list(csv.reader(handle))
        if not rows or rows[0][:1] != ["time"]:
            raise ValueError(f"{path}: a motion CSV starts with a header 'time,<joint>,...'")
        try:
            values = np.array([[float(v) for v in row] for row in rows[1:]])
        except ValueError as exc:
            raise ValueError(f"{path}: {exc}") from exc
        if values.ndim != 2 or values.shape[1] != len(rows[0]):
            raise ValueError(f"{path}: every row needs {len(rows[0])} values")
        return Motion(tuple(rows[0][1:]), values[:, 1:], values[:, 0], source=str(path))
    if path.suffix == ".motion":
        from nao_gpdm.webots import read_webots_motion

        return read_webots_motion(path).to_motion(rate_hz=rate_hz)
    raise ValueError(
        f"{path}: unknown motion file type; expected {MOTION_SUFFIXES} or a bag directory"
    )


def _load_bag(path: Path, topic: str, rate_hz: float) -> Motion:
    from nao_gpdm.bag.dataset import load_joint_states

    dataset = load_joint_states(path, topic=topic, rate_hz=rate_hz)
    if dataset.problems:
        log.warning("%s", dataset.summary())
    if not dataset.segments:
        raise ValueError(f"{path}: no usable {topic} segment\n{dataset.summary()}")
    return max(dataset.segments, key=lambda s: s.n_frames)
