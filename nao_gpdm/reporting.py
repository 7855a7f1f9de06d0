"""Turning results into files people read: JSON without NaN, durations, atomic writes.

Every report of the project (training, study, demo, benchmarks) goes through
these, so a number is written one way everywhere.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["format_duration", "json_ready", "write_json", "write_text"]


def json_ready(value: Any) -> Any:
    """Plain JSON values: numpy scalars and arrays as Python, tuples as lists, paths
    as strings, and NaN/inf as ``None`` (JSON has no NaN; ``null`` reads as "not
    measured")."""
    if isinstance(value, Mapping):
        return {str(k): json_ready(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_ready(v) for v in value]
    if isinstance(value, np.ndarray):
        return json_ready(value.tolist())
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def format_duration(seconds: float) -> str:
    """``4.2 s``, ``3 min 05 s``, ``2 h 07 min`` (``?`` when not finite)."""
    if not math.isfinite(seconds):
        return "?"
    if seconds < 60:
        return f"{seconds:.1f} s"
    minutes, secs = divmod(int(round(seconds)), 60)
    if minutes < 60:
        return f"{minutes} min {secs:02d} s"
    hours, minutes = divmod(minutes, 60)
    return f"{hours} h {minutes:02d} min"


def write_text(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` to ``path`` through a temporary file and a rename, so a reader
    never sees half a report."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)
    return path


def write_json(path: str | os.PathLike, value: Any) -> Path:
    """``value`` (through :func:`json_ready`) as indented JSON, atomically."""
    return write_text(path, json.dumps(json_ready(value), indent=2, allow_nan=False) + "\n")
