"""Does a fitted model's mean rollout keep its training cycle? (ROS-free)

Generate mode publishes the model's mean rollout (the paper's section 7), so a model
whose rollout dies to a held pose, or runs off, drives the robot into a held pose.
:func:`judge_cycle` rolls a fitted model out from its first training frames for
:data:`ROLLOUT_S` at its own rate and judges the rollout against the training frames
(:func:`nao_gpdm.metrics.rollout_report`, METHOD.md section 4): it *keeps the cycle*
when it settles with a period within :data:`PERIOD_TOLERANCE` of the data's and reaches
at least :data:`MIN_AMPLITUDE_RATIO` of what one recorded cycle reaches
(:func:`data_cycle_amplitude`). :func:`nao_gpdm.training.train` refits a model that
does not (``TrainingConfig.cycle_check``); ``benchmarks/generate.py`` reports the same
verdict per recording.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from nao_gpdm.metrics import STATIC_RANGE, dominant_period, rollout_report

if TYPE_CHECKING:
    from nao_gpdm.gpdm import GPDM

__all__ = [
    "MIN_AMPLITUDE_RATIO",
    "MOVING_FRACTION",
    "PERIOD_TOLERANCE",
    "ROLLOUT_S",
    "CycleVerdict",
    "data_cycle_amplitude",
    "judge_cycle",
    "mean_rollout",
    "moving_joints",
]

#: Seconds of rollout judged, at the model's own rate (one length for every rate: the
#: stability rule compares quarters of the rollout).
ROLLOUT_S = 60.0
#: A joint moves when its data range exceeds this fraction of the largest joint's
#: (:func:`nao_gpdm.metrics.rollout_report`'s rule).
MOVING_FRACTION = 0.05
#: Issue #11's goal for a rollout: the data's period within 5 %, 80 % of its amplitude.
PERIOD_TOLERANCE = 0.05
MIN_AMPLITUDE_RATIO = 0.8


def moving_joints(data_poses: np.ndarray) -> np.ndarray:
    """The joints whose data range exceeds :data:`MOVING_FRACTION` of the largest one's."""
    data_range = np.ptp(np.asarray(data_poses, dtype=float), axis=0)
    return data_range > max(STATIC_RANGE, MOVING_FRACTION * data_range.max())


def data_cycle_amplitude(data_poses: np.ndarray, period: float) -> float:
    """What one recorded cycle reaches of the recording's range: the median over the
    one-period windows of the data of their peak-to-peak over the data's, mean over the
    moving joints (1 when the data has no period or is shorter than one).

    A recording whose cycles differ (CMU 07_01), or with bouts between which other
    joints move (the hand wave), has no single cycle spanning its whole range: a mean
    rollout that repeats one cycle perfectly reaches this, not 1.
    """
    data_poses = np.asarray(data_poses, dtype=float)
    if not np.isfinite(period) or not 2 <= int(round(period)) <= len(data_poses):
        return 1.0
    window = int(round(period))
    moving = moving_joints(data_poses)
    data_range = np.ptp(data_poses, axis=0)[moving]
    amplitudes = [
        float(np.mean(np.ptp(data_poses[start : start + window], axis=0)[moving] / data_range))
        for start in range(len(data_poses) - window + 1)
    ]
    return float(np.median(amplitudes))


def mean_rollout(model: GPDM, seconds: float, rate_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """The mean rollout of a fitted :class:`~nao_gpdm.gpdm.GPDM` from its first training
    frame (the first two for a second-order model), ``seconds`` long at ``rate_hz``:
    latents and poses.

    A latent that overflowed (a diverging model) gives NaN poses from there on, which
    :func:`nao_gpdm.metrics.rollout_report` reports as unbounded. This is the rollout
    before generate mode's guard, which would stop once the latent left the training
    latents (:data:`nao_gpdm.streaming.LATENT_BOUND_FACTOR`).
    """
    order = model.posterior_.dynamics_order
    start = model.latent_[:order]
    steps = int(round(seconds * rate_hz)) - (order - 1)
    with np.errstate(over="ignore", invalid="ignore"):  # divergence is a result here
        # one pass gives the latents and their restored poses (GPDM.rollout is this call
        # without the poses)
        latent, poses = model.latent_filter(horizon=1).generate(start, steps)
        if order > 1:
            latent = np.vstack([start[:-1], latent])
            poses = np.vstack([model.latent_to_pose(start[:-1]), poses])
        poses[~np.all(np.isfinite(latent), axis=1)] = np.nan
    return latent, poses


@dataclass(frozen=True)
class CycleVerdict:
    """:func:`judge_cycle`'s result. ``report`` is :func:`~nao_gpdm.metrics.rollout_report`'s
    dict; ``data_period`` the period judged against (frames; NaN: the data has none);
    ``cycle_amplitude_ratio`` the rollout's amplitude over one recorded cycle's."""

    report: dict[str, float | bool]
    data_period: float
    data_cycle_amplitude: float
    cycle_amplitude_ratio: float
    keeps_cycle: bool
    latent: np.ndarray
    poses: np.ndarray

    @property
    def periodic(self) -> bool:
        """The data has a period to keep."""
        return math.isfinite(self.data_period)

    def summary(self) -> str:
        report = self.report
        if not self.periodic:
            return "the training frames show no period"
        if not report["bounded"]:
            return "the rollout runs off (beyond the training latents or poses)"
        return (
            f"{'keeps' if self.keeps_cycle else 'does not keep'} the cycle: period ratio "
            f"{report['period_ratio']:.3f}, amplitude {self.cycle_amplitude_ratio:.2f} of "
            "one recorded cycle's"
        )


def judge_cycle(
    model: GPDM,
    poses: np.ndarray,
    rate_hz: float,
    data_period: float | None = None,
    seconds: float = ROLLOUT_S,
) -> CycleVerdict:
    """Roll ``model`` out (:func:`mean_rollout`) and judge it against its training frames
    ``poses`` (the first sequence's, ``N x M``) at their rate ``rate_hz``.

    ``data_period``: the period (frames) to keep, when the caller knows it better (e.g.
    from the whole recording); by default :func:`~nao_gpdm.metrics.dominant_period` of
    ``poses``. Without a period the rollout cannot keep one: ``keeps_cycle`` is False and
    :attr:`CycleVerdict.periodic` says why.
    """
    poses = np.asarray(poses, dtype=float)
    period = dominant_period(poses) if data_period is None else float(data_period)
    latent, rollout = mean_rollout(model, seconds, rate_hz)
    report = rollout_report(
        rollout,
        poses,
        rollout_latent=latent,
        data_latent=model.latent_,
        data_period=period if np.isfinite(period) else None,
    )
    cycle_amplitude = data_cycle_amplitude(poses, period)
    ratio = float(report["amplitude_ratio"]) / cycle_amplitude
    keeps = bool(
        np.isfinite(period)
        and report["settles"]
        and abs(report["period_ratio"] - 1.0) <= PERIOD_TOLERANCE
        and ratio >= MIN_AMPLITUDE_RATIO
    )
    return CycleVerdict(report, float(period), cycle_amplitude, ratio, keeps, latent, rollout)
