"""Scoring a fitted GPDM with the metrics of METHOD.md §4 against the baselines.

:func:`evaluate` is what ``nao-gpdm fit``, the demo, the benchmark and the
tests report, so every number in a report is computed one way.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from nao_gpdm import metrics
from nao_gpdm.baselines import LastPoseBaseline, LinearARBaseline, evaluate_kstep, evaluate_onestep
from nao_gpdm.gpdm import GPDM


def _safe(fn, *args) -> float:
    # A metric that is undefined on this data (e.g. no median step on a held
    # pose) is reported as NaN rather than aborting the whole report.
    try:
        return float(fn(*args))
    except ValueError:
        return float("nan")


def evaluate(
    model: GPDM,
    train: np.ndarray,
    test: np.ndarray | None = None,
    k: int = 10,
    rollout_steps: int = 1000,
) -> dict[str, Any]:
    """Metrics of ``model`` fitted on ``train`` (one sequence), with ``test`` held out.

    Returns a JSON-able dict: ``latent`` (smoothness, crowding, detached),
    ``reconstruction`` (RMSE and range ratio per joint), ``rollout``, ``training``
    and, with ``test``, ``prediction`` (one- and ``k``-step RMSE of the model and
    of the last-pose and PCA-3 AR(1) baselines).
    """
    latent = model.latent_
    restored = model.reconstruct()
    recon = metrics.reconstruction_errors(train, restored)
    start = latent[-1]
    rollout = model.latent_to_pose(model.rollout(start, rollout_steps))
    report: dict[str, Any] = {
        "latent": {
            "smoothness": _safe(metrics.smoothness, latent),
            "crowding": _safe(metrics.crowding, latent, train),
            "detached": _safe(metrics.detached_fraction, latent),
        },
        "reconstruction": {
            "rmse": float(recon["rmse"]),
            "joint_rmse": [float(v) for v in recon["joint_rmse"]],
            "range_ratio": [None if np.isnan(v) else float(v) for v in recon["range_ratio"]],
        },
        "rollout": {
            key: (bool(v) if isinstance(v, bool | np.bool_) else float(v))
            for key, v in metrics.rollout_report(rollout[len(rollout) // 2 :], train).items()
        },
        "training": {
            "frames": int(train.shape[0]),
            "joints": int(train.shape[1]),
            "fit_time_s": float(model.fit_time_s_),
            "evaluations": int(model.n_evaluations_),
            "objective": float(model.objective_history_[-1])
            if len(model.objective_history_)
            else None,
            "optimizer": model.optimizer_,
            "balanced": bool(model.balanced),
        },
    }
    if test is not None:
        last = LastPoseBaseline().fit(train)
        linear = LinearARBaseline().fit(train)
        report["prediction"] = {
            "test_frames": int(test.shape[0]),
            "k": int(k),
            "onestep_rmse": evaluate_onestep(model.predict_next, test),
            "kstep_rmse": evaluate_kstep(model.predict_ahead, test, k),
            "baseline_last_pose_rmse": evaluate_onestep(last.predict_next, test),
            "baseline_last_pose_kstep_rmse": evaluate_kstep(last.predict_ahead, test, k),
            "baseline_ar1_pca3_rmse": evaluate_onestep(linear.predict_next, test),
            "baseline_ar1_pca3_kstep_rmse": evaluate_kstep(linear.predict_ahead, test, k),
        }
    return report
