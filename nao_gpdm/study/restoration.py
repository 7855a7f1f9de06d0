"""Claim 7 (paper section 7, Fig. 16) with parts that can fail: follow, smooth, shrink.

The paper restores the training angles from the latent and says the restored
curves overlap the recorded ones, are smoother, and have a smaller range for some
joints. Judged against the raw recording, the last two cannot fail: a recording's
roughness (mean squared second difference) is mostly sensor noise, so any GP
restoration is "smoother", and its peak-to-peak range is widened by the noise, so
the GP's shrinkage (restored/recorded range 0.91-0.99 on every shipped joint) always
"reduces" it. Both are judged here against a **noise-matched reference** instead:
the recording smoothed just enough to remove its own noise.

* Noise level of a joint (:func:`noise_level`): the RMS of its third differences
  over sqrt(20) (white noise of standard deviation s has third differences of
  variance 20 s^2; a smooth motion's third differences are far smaller).
  0.00082-0.00091 rad on the shipped bags' judged joints, whose synthesiser adds
  0.00077 rad of noise and rounds to the 0.0015 rad encoder grid (0.00089 rad
  together); on a noise-free keyframed recording (the Webots motions) it measures
  the keyframes' own jerk instead (0.002-0.015 rad at 25 Hz).
* Reference (:func:`noise_matched_reference`): the Whittaker-Henderson smoother
  (minimise |y - z|^2 + lam |D2 z|^2), ``lam`` chosen so that the residual's RMS
  equals the noise level (the discrepancy principle).
* ``smoother``: every judged joint's restored roughness is below the reference's.
* ``reduced_range``: some judged joint's restored range is at most
  ``1 - RANGE_MARGIN`` of the reference's range: a loss a reader of Fig. 16 sees.
* ``follows``: every judged joint's RMSE is at most :data:`FOLLOW_RMSE_FRACTION` of
  its recorded range.

A NaN anywhere makes its part false. Judged joints: the Fig. 16 joints (shoulder,
knee, ankle pitches) that move (range >= :data:`MOVING_FRACTION` of the largest
joint range); all moving joints if none of them does.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from scipy.linalg import solveh_banded

__all__ = [
    "FOLLOW_RMSE_FRACTION",
    "MOVING_FRACTION",
    "RANGE_MARGIN",
    "judged_joints",
    "noise_level",
    "noise_matched_reference",
    "reference_table",
    "restoration_check",
    "whittaker_smooth",
]

#: Restored angles "follow closely" when each judged joint's RMSE is at most this
#: fraction of its recorded range: in a Fig. 16 panel whose height is the joint's
#: range, 5 % is a few pixels, i.e. the two curves overlap as the paper describes.
FOLLOW_RMSE_FRACTION = 0.05
#: A range is "reduced" when it is at most 1 - this of the reference's: the same 5 %
#: of a panel's height, a difference Fig. 16 shows.
RANGE_MARGIN = 0.05
#: A joint "moves" when its range is at least this fraction of the motion's largest
#: joint range (as in :func:`nao_gpdm.metrics.rollout_report`).
MOVING_FRACTION = 0.05
# Third differences: white noise's variance grows by sum_k C(3, k)^2 = 20.
_DIFFERENCE_ORDER = 3
_NOISE_GAIN = 20.0
# The smoothing weight is searched between these (log10), enough for any recording
# in radians at 10-1000 Hz; 80 bisection steps pin it far below the residual's noise.
_LOG_LAMBDA_RANGE = (-8.0, 14.0)
_BISECTION_STEPS = 80


def noise_level(signal: np.ndarray) -> float:
    """Sensor-noise standard deviation of one joint: RMS(third difference) / sqrt(20).

    Raises:
        ValueError: fewer than 4 frames, or NaN.
    """
    y = np.asarray(signal, dtype=float)
    if y.ndim != 1 or len(y) <= _DIFFERENCE_ORDER or not np.all(np.isfinite(y)):
        raise ValueError("noise_level needs a finite 1-D signal of at least 4 frames")
    third = np.diff(y, n=_DIFFERENCE_ORDER)
    return float(np.sqrt(np.mean(third**2) / _NOISE_GAIN))


def _penalty_bands(n: int, lam: float) -> np.ndarray:
    """``I + lam D2^T D2`` in the upper banded form of :func:`scipy.linalg.solveh_banded`."""
    main = np.full(n, 6.0)
    main[[0, -1]] = 1.0
    main[[1, -2]] = 5.0
    first = np.full(n - 1, -4.0)
    first[[0, -1]] = -2.0
    second = np.ones(n - 2)
    bands = np.zeros((3, n))
    bands[2] = 1.0 + lam * main
    bands[1, 1:] = lam * first
    bands[0, 2:] = lam * second
    return bands


def whittaker_smooth(signal: np.ndarray, lam: float) -> np.ndarray:
    """argmin_z |y - z|^2 + lam |D2 z|^2 (D2: second differences), by a banded solve.

    Raises:
        ValueError: fewer than 3 frames or a negative ``lam``.
    """
    y = np.asarray(signal, dtype=float)
    if y.ndim != 1 or len(y) < 3:
        raise ValueError("whittaker_smooth needs a 1-D signal of at least 3 frames")
    if not (lam >= 0 and math.isfinite(lam)):
        raise ValueError(f"lam must be finite and >= 0, got {lam}")
    if lam == 0:
        return y.copy()
    return solveh_banded(_penalty_bands(len(y), lam), y)


def _residual_rms(y: np.ndarray, log_lam: float) -> float:
    return float(np.sqrt(np.mean((y - whittaker_smooth(y, 10.0**log_lam)) ** 2)))


def noise_matched_reference(signal: np.ndarray, noise: float | None = None) -> dict[str, Any]:
    """One joint smoothed at its own noise level (the discrepancy principle).

    ``noise`` defaults to :func:`noise_level`. The weight ``lam`` is bisected (in
    log10) until the residual's RMS is the noise level; with no noise the
    reference is the signal itself, and if even the largest weight leaves less
    residual (a straight-line signal) the largest is used. Returns ``smoothed``,
    ``noise``, ``lam``, ``residual_rms``, ``roughness`` (mean squared second
    difference) and ``range`` (peak to peak).

    Raises:
        ValueError: as :func:`noise_level`.
    """
    y = np.asarray(signal, dtype=float)
    sigma = noise_level(y) if noise is None else float(noise)
    low, high = _LOG_LAMBDA_RANGE
    if sigma <= 0:
        lam = 0.0
    elif _residual_rms(y, high) <= sigma:
        lam = 10.0**high
    else:
        for _ in range(_BISECTION_STEPS):
            middle = 0.5 * (low + high)
            if _residual_rms(y, middle) < sigma:
                low = middle
            else:
                high = middle
        lam = 10.0 ** (0.5 * (low + high))
    smoothed = whittaker_smooth(y, lam)
    return {
        "smoothed": smoothed,
        "noise": sigma,
        "lam": lam,
        "residual_rms": float(np.sqrt(np.mean((y - smoothed) ** 2))),
        "roughness": float(np.mean(np.diff(smoothed, n=2) ** 2)),
        "range": float(np.ptp(smoothed)),
    }


def judged_joints(joint_names: Sequence[str], recorded: np.ndarray) -> list[str]:
    """The Fig. 16 joints that move, or every moving joint if none of them does."""
    from nao_gpdm.plotting import FIG16_JOINTS

    names = list(joint_names)
    ranges = np.ptp(np.asarray(recorded, dtype=float), axis=0)
    moving = ranges >= MOVING_FRACTION * ranges.max()
    judged = [n for n in FIG16_JOINTS if n in names and moving[names.index(n)]]
    return judged or [n for n, m in zip(names, moving) if m]


def reference_table(joint_names: Sequence[str], recorded: np.ndarray) -> dict[str, dict]:
    """:func:`noise_matched_reference` of every judged joint, without the smoothed arrays
    (what ``results.json`` keeps per motion)."""
    recorded = np.asarray(recorded, dtype=float)
    names = list(joint_names)
    table = {}
    for name in judged_joints(names, recorded):
        reference = noise_matched_reference(recorded[:, names.index(name)])
        reference.pop("smoothed")
        table[name] = reference
    return table


def _finite_below(value: float, limit: float) -> bool:
    return math.isfinite(value) and value < limit


def _finite_at_most(value: float, limit: float) -> bool:
    return math.isfinite(value) and value <= limit


def _ratio(numerator: float, denominator: float) -> float:
    """numerator / denominator; NaN if either is not finite or the denominator is not > 0."""
    numerator, denominator = float(numerator), float(denominator)
    if not (math.isfinite(numerator) and math.isfinite(denominator)) or denominator <= 0:
        return math.nan
    return numerator / denominator


def restoration_check(
    joint_names: Sequence[str],
    recorded: np.ndarray,
    restored_angles: Mapping[str, Sequence[float]],
    joint_rmse: Sequence[float],
    references: Mapping[str, Mapping[str, float]],
) -> dict[str, Any]:
    """Claim 7 for one model: does the restored motion follow, smooth and shrink?

    ``restored_angles`` holds per-joint lists ``roughness_restored`` and
    ``range_restored`` (as the study records them), ``joint_rmse`` the per-joint
    RMSE, ``references`` :func:`reference_table`. Returns ``judged_joints`` (per
    joint: RMSE, ranges, roughness and their ratios to the reference), ``follows``,
    ``smoother``, ``reduced_range``, ``joints_with_reduced_range`` and ``holds``
    (all three). A NaN ratio makes its part false.
    """
    names = list(joint_names)
    recorded_ranges = np.ptp(np.asarray(recorded, dtype=float), axis=0)
    joints = {}
    for name, reference in references.items():
        j = names.index(name)
        rmse = float(joint_rmse[j])
        restored_rough = float(restored_angles["roughness_restored"][j])
        restored_range = float(restored_angles["range_restored"][j])
        joints[name] = {
            "rmse": rmse,
            "range": float(recorded_ranges[j]),
            "rmse_to_range": _ratio(rmse, recorded_ranges[j]),
            "noise": float(reference["noise"]),
            "roughness_restored": restored_rough,
            "roughness_reference": float(reference["roughness"]),
            "roughness_ratio": _ratio(restored_rough, reference["roughness"]),
            "range_restored": restored_range,
            "range_reference": float(reference["range"]),
            "range_ratio": _ratio(restored_range, reference["range"]),
        }
    values = list(joints.values())
    follows = bool(values) and all(
        _finite_at_most(v["rmse_to_range"], FOLLOW_RMSE_FRACTION) for v in values
    )
    smoother = bool(values) and all(_finite_below(v["roughness_ratio"], 1.0) for v in values)
    shrunk = {
        n: v["range_ratio"]
        for n, v in joints.items()
        if _finite_at_most(v["range_ratio"], 1.0 - RANGE_MARGIN)
    }
    return {
        "judged_joints": joints,
        "follows": bool(follows),
        "smoother": bool(smoother),
        "reduced_range": bool(shrunk),
        "joints_with_reduced_range": shrunk,
        "holds": bool(follows and smoother and shrunk),
    }
