"""Scoring a fitted GPDM with the metrics of METHOD.md §4 against the baselines.

:func:`evaluate` is what ``nao-gpdm fit``, the demo, the benchmark and the
tests report, so every number in a report is computed one way.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from nao_gpdm import metrics
from nao_gpdm.baselines import LastPoseBaseline, LinearARBaseline, evaluate_kstep, evaluate_onestep
from nao_gpdm.gpdm import GPDM

#: How held-out predictions are computed: the online filter's Newton solver, or the
#: scipy reference solver of the same objective.
PREDICTION_METHODS: tuple[str, ...] = ("filter", "reference")
_SOLVERS = {"filter": "newton", "reference": "scipy"}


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
    and, with ``test``, ``prediction`` (:func:`held_out_prediction`).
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
        report["prediction"] = held_out_prediction(model, train, test, k)
    return report


def causal_predictions(
    model: GPDM, poses: np.ndarray, k: int, solver: str = "newton"
) -> tuple[np.ndarray, np.ndarray]:
    """One causal pass of the online filter over ``poses``
    (:meth:`GPDM.predict_horizons`): row t of the first array predicts frame t+1, row
    t of the second frame t+k, both from frames <= t (rows with a target only)."""
    ahead = model.predict_horizons(poses[:-1], sorted({1, int(k)}), solver=solver)
    return ahead[1], ahead[int(k)][: max(len(poses) - int(k), 0)]


def _precomputed(predictions: np.ndarray) -> Callable[..., np.ndarray]:
    """A predictor for :func:`nao_gpdm.baselines.evaluate_kstep` that returns rows
    computed by one causal pass (valid because row t used frames <= t only)."""

    def predict(inputs: np.ndarray, *_: Any) -> np.ndarray:
        if len(inputs) > len(predictions):
            raise ValueError(f"{len(inputs)} inputs, {len(predictions)} predictions")
        return predictions[: len(inputs)]

    return predict


def held_out_prediction(
    model: Any, train: np.ndarray, test: np.ndarray, k: int, method: str = "filter"
) -> dict[str, Any]:
    """One- and ``k``-step joint-space RMSE on ``test`` with the baselines: the keys of
    :func:`evaluate`'s ``prediction`` plus ``method``.

    ``method`` is one of :data:`PREDICTION_METHODS`: the online filter with its
    Newton solver (``"filter"``) or with the scipy reference solver
    (``"reference"``); both through :func:`causal_predictions`, the predictor's own
    computation. The RMSEs go through :func:`nao_gpdm.baselines.evaluate_onestep` /
    ``evaluate_kstep``, so the protocol (row t predicts t+k from frames <= t) is
    the baselines'.
    """

    if method not in PREDICTION_METHODS:
        raise ValueError(f"method must be one of {PREDICTION_METHODS}, got {method!r}")
    one, ahead = causal_predictions(model, test, k, _SOLVERS[method])
    onestep = evaluate_onestep(_precomputed(one), test)
    kstep = evaluate_kstep(_precomputed(ahead), test, k)
    last = LastPoseBaseline().fit(train)
    linear = LinearARBaseline().fit(train)
    return {
        "method": method,
        "test_frames": int(test.shape[0]),
        "k": int(k),
        "onestep_rmse": onestep,
        "kstep_rmse": kstep,
        "baseline_last_pose_rmse": evaluate_onestep(last.predict_next, test),
        "baseline_last_pose_kstep_rmse": evaluate_kstep(last.predict_ahead, test, k),
        "baseline_ar1_pca3_rmse": evaluate_onestep(linear.predict_next, test),
        "baseline_ar1_pca3_kstep_rmse": evaluate_kstep(linear.predict_ahead, test, k),
    }
