"""The paper's kernel study, measured (paper sections 5-7, METHOD.md sections 2 and 4).

For each motion, reduction (:data:`nao_gpdm.reduction.REDUCTION_NAMES`) and model
(GPDM, B-GPDM) the study fits a model with the paper's settings, scores it with
:func:`nao_gpdm.evaluation.evaluate` (latent, reconstruction, rollout, training)
and :func:`held_out_prediction` (one- and k-step errors on the held-out frames),
and turns the paper's visual judgements into numbers:

- :func:`contribution_tables`: cumulative contribution rates for 1-6 dimensions
  (the paper's Tables 1 and 2) with the negative eigenvalues of indefinite kernels;
- :func:`run_configurations`: the fits, in a process pool (one single-threaded
  BLAS per worker), one progress line per finished configuration; a configuration
  that raises is recorded as failed, the study goes on;
- :func:`rank_configurations` and :func:`evaluate_claims`: a ranking per motion
  and a verdict (holds / does not hold, with the numbers) on each of the paper's
  claims (:data:`CLAIMS`);
- :func:`write_figures` and :func:`write_report_files`: the PNG figures,
  ``results.json`` and ``report.md``.

:func:`run_study` does all of it. Everything here is ROS-free; reading bags is
the caller's (``nao-gpdm study`` uses :func:`nao_gpdm.motion_files.load_motion`).
"""

from __future__ import annotations

import json
import logging
import math
import os
import time
import traceback
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, wait
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from nao_gpdm import metrics
from nao_gpdm.evaluation import PREDICTION_METHODS, held_out_prediction
from nao_gpdm.motion import Motion
from nao_gpdm.parallel import blas_threads, one_blas_thread, single_threaded_pool
from nao_gpdm.reduction import REDUCTION_NAMES

log = logging.getLogger(__name__)

__all__ = [
    "CLAIMS",
    "KPCA_REDUCTIONS",
    "MODEL_NAMES",
    "PREDICTION_METHODS",
    "ConfigurationTask",
    "StudyMotion",
    "StudySettings",
    "contribution_tables",
    "evaluate_claims",
    "format_report",
    "held_out_prediction",
    "prepare_motion",
    "rank_configurations",
    "restoration_check",
    "run_configuration",
    "run_configurations",
    "run_study",
    "summarise",
    "write_figures",
    "write_report_files",
]

MODEL_NAMES: tuple[str, ...] = ("gpdm", "bgpdm")
MODEL_LABELS: Mapping[str, str] = {"gpdm": "GPDM", "bgpdm": "B-GPDM"}
REDUCTION_LABELS: Mapping[str, str] = {
    "pca": "PCA",
    "autoencoder": "auto-encoder",
    "linear": "kPCA linear",
    "polynomial": "kPCA polynomial",
    "tanh": "kPCA tanh",
    "rbf": "kPCA RBF",
    "rbf_ht_a": "kPCA RBF-HT A",
    "rbf_ht_b": "kPCA RBF-HT B",
}
#: The kernel PCA family: what "kernel PCA" means in claims 2 and 3.
KPCA_REDUCTIONS: tuple[str, ...] = ("linear", "polynomial", "tanh", "rbf", "rbf_ht_a", "rbf_ht_b")
#: The kernels of the paper's Table 2, which claim 1 is about.
TABLE2_KERNELS: tuple[str, ...] = ("linear", "polynomial", "rbf", "tanh")
#: The paper's final model (Figs. 14 and 16): RBF-HT set A kernel PCA with B-GPDM.
REFERENCE_CONFIGURATION: tuple[str, str] = ("rbf_ht_a", "bgpdm")
#: Restored angles "follow closely" when each judged joint's RMSE is at most this
#: fraction of its recorded range: in a Fig. 16 panel whose height is the joint's
#: range, 5 % is a few pixels, i.e. the two curves overlap as the paper describes.
FOLLOW_RMSE_FRACTION = 0.05
#: A joint "moves" when its range is at least this fraction of the motion's largest
#: joint range (as in :func:`nao_gpdm.metrics.rollout_report`).
MOVING_FRACTION = 0.05

#: How the held-out predictions are computed: ``filter`` runs one pass of the fast
#: :class:`nao_gpdm.online.LatentFilter` (horizon k) over the held-out frames, which
#: gives the one-step and the k-step prediction of every frame at once; ``reference``
#: is :func:`nao_gpdm.evaluation.evaluate`'s path (:meth:`GPDM.predict_next` and
#: :meth:`GPDM.predict_ahead`, which filter the frames once for each horizon).

#: The paper's claims, as the issue states them; :func:`evaluate_claims` tests each.
CLAIMS: tuple[str, ...] = (
    "3-D kernel PCA keeps more than 94 % of the variance on walk data, 2-D less than 88 %.",
    "Standard PCA gives less smooth latent models than kernel PCA.",
    "The auto-encoder initialisation gives less smooth models than kernel PCA.",
    "RBF and tanh kernels give smoother models than linear and polynomial.",
    "RBF-HT reduces the crowding of the hand-wave model compared with RBF.",
    "B-GPDM gives smoother models than GPDM.",
    "Restored joint angles follow the recorded ones closely and are smoother, "
    "with a reduced range for some joints.",
)


def reduction_label(name: str) -> str:
    return REDUCTION_LABELS.get(name, name)


def configuration_label(reduction: str, model: str) -> str:
    return f"{reduction_label(reduction)} / {MODEL_LABELS.get(model, model)}"


# -- settings and data ---------------------------------------------------------------------


@dataclass(frozen=True)
class StudySettings:
    """What the study fits: the paper's settings by default (500 frames, 3-D, I=50, L=10)."""

    reductions: tuple[str, ...] = REDUCTION_NAMES
    models: tuple[str, ...] = MODEL_NAMES
    train_frames: int = 500
    n_components: int = 3
    n_outer: int = 50
    n_inner: int = 10
    seed: int = 0
    k: int = 10
    rollout_steps: int = 2000
    joints: str = "default"
    max_dim: int = 6
    prediction: str = "filter"

    def check(self) -> StudySettings:
        """Raise ``ValueError`` naming the bad setting; returns self."""
        if not self.reductions:
            raise ValueError("no reductions selected")
        unknown = [r for r in self.reductions if r not in REDUCTION_NAMES]
        if unknown:
            raise ValueError(f"unknown reduction(s) {unknown}; choose from {REDUCTION_NAMES}")
        if not self.models:
            raise ValueError("no models selected")
        unknown = [m for m in self.models if m not in MODEL_NAMES]
        if unknown:
            raise ValueError(f"unknown model(s) {unknown}; choose from {MODEL_NAMES}")
        for name in ("reductions", "models"):
            values = getattr(self, name)
            if len(set(values)) != len(values):
                raise ValueError(f"{name} lists a name twice: {list(values)}")
        minimum = {
            "train_frames": 3,
            "n_components": 1,
            "n_outer": 1,
            "n_inner": 0,
            "seed": 0,
            "k": 1,
            "rollout_steps": 32,  # evaluate() judges half, rollout_report needs 16
            "max_dim": 1,
        }
        for name, low in minimum.items():
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < low:
                raise ValueError(f"{name} must be an integer >= {low}, got {value!r}")
        if self.prediction not in PREDICTION_METHODS:
            raise ValueError(
                f"prediction must be one of {PREDICTION_METHODS}, got {self.prediction!r}"
            )
        if self.train_frames <= self.n_components:
            raise ValueError(
                f"train_frames ({self.train_frames}) must exceed the latent dimension "
                f"({self.n_components})"
            )
        return self

    def to_dict(self) -> dict[str, Any]:
        return {
            "reductions": list(self.reductions),
            "models": list(self.models),
            "train_frames": self.train_frames,
            "latent_dim": self.n_components,
            "I": self.n_outer,
            "L": self.n_inner,
            "seed": self.seed,
            "k": self.k,
            "rollout_steps": self.rollout_steps,
            "joints": self.joints,
            "contribution_dims": self.max_dim,
            "prediction": self.prediction,
        }


@dataclass
class StudyMotion:
    """One motion as the study uses it: the first ``train_frames`` to fit, the rest held out."""

    name: str
    source: str
    joint_names: tuple[str, ...]
    train: np.ndarray
    test: np.ndarray | None
    rate_hz: float
    n_frames: int
    dropped_joints: tuple[str, ...] = field(default=())

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "source": self.source,
            "frames": self.n_frames,
            "train_frames": int(len(self.train)),
            "test_frames": 0 if self.test is None else int(len(self.test)),
            "rate_hz": self.rate_hz,
            "joints": list(self.joint_names),
            "dropped_joints": list(self.dropped_joints),
        }


def prepare_motion(motion: Motion, name: str, settings: StudySettings) -> StudyMotion:
    """Select the joints (dropping those that do not move in the training frames) and split.

    The held-out part is kept only if it is longer than ``settings.k`` frames
    (k-step prediction needs that); otherwise ``test`` is None and the study
    reports no prediction errors for this motion.
    """
    from nao_gpdm.commands.fit import select_joints

    joint_names = select_joints(motion, settings.joints)
    poses = motion.select(joint_names)
    if poses.shape[0] < settings.train_frames:
        raise ValueError(
            f"{name} ({motion.source}): {poses.shape[0]} frames, fewer than the "
            f"{settings.train_frames} training frames; pass a smaller --train-frames"
        )
    moving = poses[: settings.train_frames].std(axis=0) > 1e-8
    dropped = tuple(n for n, m in zip(joint_names, moving) if not m)
    if dropped:
        log.info("%s: dropping joints that do not move: %s", name, ", ".join(dropped))
    if moving.sum() < 2:
        raise ValueError(f"{name}: fewer than 2 joints move in the training frames")
    joint_names = tuple(n for n, m in zip(joint_names, moving) if m)
    poses = poses[:, moving]
    train, test = poses[: settings.train_frames], poses[settings.train_frames :]
    return StudyMotion(
        name=name,
        source=motion.source,
        joint_names=joint_names,
        train=np.ascontiguousarray(train),
        test=np.ascontiguousarray(test) if len(test) > settings.k else None,
        rate_hz=motion.rate_hz,
        n_frames=motion.n_frames,
        dropped_joints=dropped,
    )


# -- contribution rates ----------------------------------------------------------------------


def contribution_tables(
    motion: StudyMotion, reductions: Sequence[str], max_dim: int = 6
) -> dict[str, dict[str, Any]]:
    """Cumulative contribution rates on the training frames, per reduction (Tables 1-2).

    PCA and kernel PCA get :meth:`contribution_report` (``rates`` for 1..max_dim,
    negative-eigenvalue count and size); the auto-encoder has no eigenvalues and
    gets ``{"applicable": False}``; a reduction that raises gets ``{"error": ...}``.
    Eigenvalues do not depend on the number of components kept, so the reduction
    is fitted with one component: the table exists even where 3-D fails.
    """
    from nao_gpdm.reduction import make_reduction

    tables: dict[str, dict[str, Any]] = {}
    for name in reductions:
        if name == "autoencoder":
            tables[name] = {"applicable": False}
            continue
        try:
            reduction = make_reduction(name, n_components=1).fit(motion.train)
            tables[name] = {"applicable": True, **reduction.contribution_report(max_dim)}
        except Exception as exc:  # recorded, the study goes on
            tables[name] = {"applicable": True, "error": f"{type(exc).__name__}: {exc}"}
    return tables


# -- one configuration (runs in a worker) ---------------------------------------------------------


@dataclass(frozen=True)
class ConfigurationTask:
    """Everything a worker needs for one fit (pickled to it)."""

    index: int
    motion: str
    reduction: str
    model: str
    joint_names: tuple[str, ...]
    train: np.ndarray
    test: np.ndarray | None
    settings: StudySettings


def _error_text(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {exc}"


def run_configuration(task: ConfigurationTask) -> dict[str, Any]:
    """Fit and score one configuration; never raises.

    Returns ``status`` ("ok" or "failed"), ``error`` and ``traceback`` when it
    failed, else ``metrics`` (:func:`nao_gpdm.evaluation.evaluate` on the training
    frames, ``prediction`` from :func:`held_out_prediction` and
    ``restored_roughness``), ``eval_time_s`` and the arrays the figures need
    (``latent``, ``restored``). A failed prediction on the held-out frames is
    recorded as ``metrics["prediction"]["error"]``; the rest is kept.
    """
    from nao_gpdm.evaluation import evaluate
    from nao_gpdm.gpdm import GPDM

    settings = task.settings
    result: dict[str, Any] = {
        "index": task.index,
        "motion": task.motion,
        "reduction": task.reduction,
        "model": task.model,
    }
    # Where it ran and with how many BLAS threads: the parallel run is checkable.
    result["worker"] = {"pid": os.getpid(), "blas_threads": blas_threads()}
    start = time.perf_counter()
    try:
        model = GPDM(
            n_components=settings.n_components,
            reduction=task.reduction,
            balanced=task.model == "bgpdm",
            n_outer=settings.n_outer,
            n_inner=settings.n_inner,
            seed=settings.seed,
        ).fit(task.train, task.joint_names)
        evaluation_start = time.perf_counter()
        report = evaluate(model, task.train, None, rollout_steps=settings.rollout_steps)
        if task.test is not None:
            try:
                report["prediction"] = held_out_prediction(
                    model, task.train, task.test, settings.k, settings.prediction
                )
            except Exception as exc:  # keep the fit's metrics without prediction
                report["prediction"] = {"error": _error_text(exc)}
        restored = model.reconstruct()
        report["restored_roughness"] = {
            "recorded": [float(v) for v in metrics.joint_roughness(task.train)],
            "restored": [float(v) for v in metrics.joint_roughness(restored)],
        }
        result.update(
            status="ok",
            metrics=report,
            eval_time_s=time.perf_counter() - evaluation_start,
            latent=np.array(model.latent_),
            restored=np.asarray(restored),
        )
    except Exception as exc:  # one failing configuration must not end the study
        result.update(status="failed", error=_error_text(exc), traceback=traceback.format_exc())
    result["wall_time_s"] = time.perf_counter() - start
    return result


def _duration(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "?"
    seconds = int(round(seconds))
    return f"{seconds // 60}m{seconds % 60:02d}s" if seconds >= 60 else f"{seconds}s"


class _Progress:
    """One log line per finished configuration: k/n, name, objective, time, ETA."""

    def __init__(self, total: int) -> None:
        self.total = total
        self.done = 0
        self.start = time.perf_counter()

    def __call__(self, outcome: dict[str, Any]) -> None:
        self.done += 1
        elapsed = time.perf_counter() - self.start
        remaining = elapsed / self.done * (self.total - self.done)
        name = f"{outcome['motion']} {configuration_label(outcome['reduction'], outcome['model'])}"
        if outcome["status"] == "ok":
            training = outcome["metrics"]["training"]
            what = (
                f"objective {training['objective']:.6g}, fit {training['fit_time_s']:.3g} s "
                f"({training['evaluations']} evaluations), evaluation {outcome['eval_time_s']:.1f} s"
            )
        else:
            what = f"FAILED: {outcome['error']}"
        log.info(
            "[%d/%d] %s: %s; elapsed %s, ETA %s",
            self.done,
            self.total,
            name,
            what,
            _duration(elapsed),
            _duration(remaining),
        )


def run_configurations(
    tasks: Sequence[ConfigurationTask],
    jobs: int | None = None,
    on_result: Callable[[dict[str, Any]], None] | None = None,
) -> list[dict[str, Any]]:
    """Run :func:`run_configuration` on every task, ``jobs`` at a time; results in task order.

    ``jobs`` defaults to ``os.cpu_count()``. With one job (or one task) the work
    runs in this process. Otherwise a spawn-context process pool is used, its
    workers started with single-threaded BLAS (the environment variables are set
    only while the pool lives). A worker that dies is recorded as a failed
    configuration. ``on_result`` (default: a progress log line) is called as
    each configuration finishes.
    """
    if jobs is None:
        jobs = os.cpu_count() or 1
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise ValueError(f"jobs must be a positive integer, got {jobs!r}")
    report = on_result if on_result is not None else _Progress(len(tasks))
    results: dict[int, dict[str, Any]] = {}
    workers = min(jobs, len(tasks))
    if workers <= 1:
        with one_blas_thread():
            for task in tasks:
                results[task.index] = run_configuration(task)
                report(results[task.index])
    else:
        with single_threaded_pool(workers) as pool:
            pending: dict[Future, ConfigurationTask] = {
                pool.submit(run_configuration, task): task for task in tasks
            }
            try:
                _collect(pending, results, report)
            except KeyboardInterrupt:
                # Ctrl-C: drop the queued configurations and stop the running ones
                # now rather than after they finish.
                log.warning("interrupted: stopping %d worker(s)", workers)
                pool.shutdown(wait=False, cancel_futures=True)
                for process in list(getattr(pool, "_processes", {}).values()):
                    process.terminate()
                raise
    return [results[task.index] for task in tasks]


def _collect(
    pending: dict[Future, ConfigurationTask],
    results: dict[int, dict[str, Any]],
    report: Callable[[dict[str, Any]], None],
) -> None:
    """Wait for every future; a worker that died gives a failed configuration."""
    while pending:
        finished, _ = wait(pending, return_when=FIRST_COMPLETED)
        for future in finished:
            task = pending.pop(future)
            try:
                outcome = future.result()
            except Exception as exc:  # e.g. a worker killed
                outcome = {
                    "index": task.index,
                    "motion": task.motion,
                    "reduction": task.reduction,
                    "model": task.model,
                    "status": "failed",
                    "error": f"worker failed: {_error_text(exc)}",
                    "wall_time_s": float("nan"),
                }
            results[task.index] = outcome
            report(outcome)


# -- summaries, ranking and claims -----------------------------------------------------------------


def _number(value: Any) -> float:
    """A metric as a float; None (JSON's NaN) becomes NaN."""
    return float("nan") if value is None else float(value)


def summarise(configuration: Mapping[str, Any]) -> dict[str, Any]:
    """The headline numbers of one successful configuration (the report's table row)."""
    report = configuration["metrics"]
    latent, recon, rollout = report["latent"], report["reconstruction"], report["rollout"]
    ratios = np.array([_number(v) for v in recon["range_ratio"]])
    prediction = report.get("prediction") or {}
    return {
        "smoothness": _number(latent["smoothness"]),
        "crowding": _number(latent["crowding"]),
        "detached": _number(latent["detached"]),
        "reconstruction_rmse": _number(recon["rmse"]),
        "range_ratio_min": float(np.nanmin(ratios)) if np.any(np.isfinite(ratios)) else math.nan,
        "range_ratio_mean": float(np.nanmean(ratios)) if np.any(np.isfinite(ratios)) else math.nan,
        "onestep_rmse": _number(prediction.get("onestep_rmse")),
        "kstep_rmse": _number(prediction.get("kstep_rmse")),
        "rollout_settles": bool(rollout["settles"]),
        "rollout_period_ratio": _number(rollout["period_ratio"]),
        "rollout_amplitude_ratio": _number(rollout["amplitude_ratio"]),
        "fit_time_s": _number(report["training"]["fit_time_s"]),
        "evaluations": int(report["training"]["evaluations"]),
    }


#: Metrics the ranking averages ranks over (all: lower is better).
RANKING_METRICS: tuple[str, ...] = (
    "smoothness",
    "crowding",
    "detached",
    "reconstruction_rmse",
    "onestep_rmse",
    "kstep_rmse",
)


def _ranks(values: Sequence[float]) -> np.ndarray:
    """Average ranks (1 = lowest); NaN ranks last."""
    from scipy.stats import rankdata

    array = np.array(values, dtype=float)
    filled = np.where(np.isfinite(array), array, np.inf)
    return rankdata(filled, method="average")


def rank_configurations(rows: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Order one motion's successful configurations by their mean rank over :data:`RANKING_METRICS`.

    ``rows`` carry ``reduction``, ``model`` and ``summary`` (:func:`summarise`).
    Ties share the average rank; a metric that is NaN for every row (e.g. no
    held-out frames) is left out; a NaN value ranks last.
    """
    if not rows:
        return []
    used = [
        name for name in RANKING_METRICS if any(math.isfinite(row["summary"][name]) for row in rows)
    ]
    per_metric = {name: _ranks([row["summary"][name] for row in rows]) for name in used}
    ranked = []
    for i, row in enumerate(rows):
        ranks = {name: float(per_metric[name][i]) for name in used}
        ranked.append(
            {
                "reduction": row["reduction"],
                "model": row["model"],
                "mean_rank": float(np.mean(list(ranks.values()))) if ranks else math.nan,
                "ranks": ranks,
            }
        )
    ranked.sort(key=lambda r: (r["mean_rank"], r["reduction"], r["model"]))
    for place, row in enumerate(ranked, start=1):
        row["place"] = place
    return ranked


def _is_walk(name: str) -> bool:
    return "walk" in name.lower()


def _is_wave(name: str) -> bool:
    return "wave" in name.lower()


def _claim(number: int, holds: bool | None, rule: str, numbers: Any, **extra: Any) -> dict:
    return {
        "id": number,
        "claim": CLAIMS[number - 1],
        "holds": holds,
        "rule": rule,
        "numbers": numbers,
        **extra,
    }


def _untested(number: int, rule: str, reason: str) -> dict[str, Any]:
    return _claim(number, None, rule, [], reason=reason)


def _all_hold(items: Sequence[Mapping[str, Any]]) -> bool:
    return all(item["holds"] for item in items)


def _smoothness_table(results: Mapping[str, Any]) -> dict[tuple[str, str, str], float]:
    table = {}
    for row in results["configurations"]:
        if row["status"] == "ok":
            value = row["summary"]["smoothness"]
            if math.isfinite(value):
                table[(row["motion"], row["reduction"], row["model"])] = value
    return table


def _claim_rates(results: Mapping[str, Any]) -> dict[str, Any]:
    rule = (
        "For every walk motion (name contains 'walk') and every Table 2 kernel "
        f"({', '.join(TABLE2_KERNELS)}) studied: 3-D cumulative contribution rate > 94 % "
        "and 2-D < 88 %. Rates are on the training frames; RBF-HT is reported but not judged "
        "(the paper's Table 2 has no RBF-HT column)."
    )
    items = []
    for motion in results["motions"]:
        if not _is_walk(motion["name"]):
            continue
        for kernel in TABLE2_KERNELS:
            table = results["contribution"].get(motion["name"], {}).get(kernel)
            if table is None or "rates" not in table or len(table["rates"]) < 3:
                continue
            two, three = table["rates"][1], table["rates"][2]
            items.append(
                {
                    "motion": motion["name"],
                    "kernel": kernel,
                    "rate_2d": two,
                    "rate_3d": three,
                    "holds": bool(three > 0.94 and two < 0.88),
                }
            )
        for kernel in ("rbf_ht_a", "rbf_ht_b"):
            table = results["contribution"].get(motion["name"], {}).get(kernel)
            if table is not None and "rates" in table and len(table["rates"]) >= 3:
                items.append(
                    {
                        "motion": motion["name"],
                        "kernel": kernel,
                        "rate_2d": table["rates"][1],
                        "rate_3d": table["rates"][2],
                        "holds": None,
                        "judged": False,
                    }
                )
    judged = [item for item in items if item.get("judged", True)]
    if not judged:
        return _untested(1, rule, "no walk motion with a Table 2 kernel in this study")
    return _claim(1, all(item["holds"] for item in judged), rule, items)


def _claim_family(results: Mapping[str, Any], number: int, baseline: str) -> dict[str, Any]:
    rule = (
        f"On every motion, for each model: the {reduction_label(baseline)} latent's smoothness "
        "(METHOD.md section 4; lower is smoother) is higher than the median smoothness over "
        f"the kernel PCA kernels studied ({', '.join(KPCA_REDUCTIONS)})."
    )
    smooth = _smoothness_table(results)
    items = []
    for motion in results["motions"]:
        for model in results["settings"]["models"]:
            base = smooth.get((motion["name"], baseline, model))
            family = {
                kernel: smooth[(motion["name"], kernel, model)]
                for kernel in KPCA_REDUCTIONS
                if (motion["name"], kernel, model) in smooth
            }
            if base is None or not family:
                continue
            median = float(np.median(list(family.values())))
            items.append(
                {
                    "motion": motion["name"],
                    "model": model,
                    baseline: base,
                    "kpca_median": median,
                    "kpca": family,
                    "holds": bool(base > median),
                }
            )
    if not items:
        return _untested(
            number, rule, f"needs {baseline} and at least one kernel PCA reduction, both fitted"
        )
    return _claim(number, _all_hold(items), rule, items)


def _claim_kernels(results: Mapping[str, Any]) -> dict[str, Any]:
    rule = (
        "On every motion, for each model: both the RBF and the tanh latent are smoother "
        "(lower smoothness) than both the linear and the polynomial latent."
    )
    smooth = _smoothness_table(results)
    items = []
    for motion in results["motions"]:
        for model in results["settings"]["models"]:
            values = {
                k: smooth.get((motion["name"], k, model))
                for k in ("rbf", "tanh", "linear", "polynomial")
            }
            if any(v is None for v in values.values()):
                continue
            smooth_side = max(values["rbf"], values["tanh"])
            rough_side = min(values["linear"], values["polynomial"])
            items.append(
                {
                    "motion": motion["name"],
                    "model": model,
                    **values,
                    "holds": bool(smooth_side < rough_side),
                }
            )
    if not items:
        return _untested(4, rule, "needs rbf, tanh, linear and polynomial, all fitted")
    return _claim(4, _all_hold(items), rule, items)


def _claim_crowding(results: Mapping[str, Any]) -> dict[str, Any]:
    rule = (
        "On every hand-wave motion (name contains 'wave'), for each model: the RBF-HT set A "
        "latent (the paper's Fig. 13 configuration) has less crowding than the RBF latent "
        "(strictly; equal crowding is no reduction). Set B is reported, not judged."
    )
    crowd = {
        (row["motion"], row["reduction"], row["model"]): row["summary"]["crowding"]
        for row in results["configurations"]
        if row["status"] == "ok" and math.isfinite(row["summary"]["crowding"])
    }
    items = []
    for motion in results["motions"]:
        if not _is_wave(motion["name"]):
            continue
        for model in results["settings"]["models"]:
            rbf = crowd.get((motion["name"], "rbf", model))
            set_a = crowd.get((motion["name"], "rbf_ht_a", model))
            if rbf is None or set_a is None:
                continue
            items.append(
                {
                    "motion": motion["name"],
                    "model": model,
                    "rbf": rbf,
                    "rbf_ht_a": set_a,
                    "rbf_ht_b": crowd.get((motion["name"], "rbf_ht_b", model)),
                    "holds": bool(set_a < rbf),
                }
            )
    if not items:
        return _untested(5, rule, "needs a hand-wave motion with rbf and rbf_ht_a fitted")
    return _claim(5, _all_hold(items), rule, items)


def _claim_balanced(results: Mapping[str, Any]) -> dict[str, Any]:
    rule = (
        "On every motion, for every reduction: the B-GPDM latent is smoother (lower "
        "smoothness) than the GPDM latent with the same reduction."
    )
    smooth = _smoothness_table(results)
    items = []
    for motion in results["motions"]:
        for reduction in results["settings"]["reductions"]:
            plain = smooth.get((motion["name"], reduction, "gpdm"))
            balanced = smooth.get((motion["name"], reduction, "bgpdm"))
            if plain is None or balanced is None:
                continue
            items.append(
                {
                    "motion": motion["name"],
                    "reduction": reduction,
                    "gpdm": plain,
                    "bgpdm": balanced,
                    "holds": bool(balanced < plain),
                }
            )
    if not items:
        return _untested(6, rule, "needs GPDM and B-GPDM fitted with the same reduction")
    held = sum(item["holds"] for item in items)
    return _claim(6, _all_hold(items), rule, items, fraction_holding=held / len(items))


def _reference_row(results: Mapping[str, Any], motion: str) -> Mapping[str, Any] | None:
    """The configuration Fig. 16 and claim 7 use for ``motion`` (see :func:`reference_for`)."""
    rows = [r for r in results["configurations"] if r["motion"] == motion and r["status"] == "ok"]
    choice = reference_for([(r["reduction"], r["model"]) for r in rows])
    if choice is None:
        return None
    return next(r for r in rows if (r["reduction"], r["model"]) == choice)


def reference_for(available: Sequence[tuple[str, str]]) -> tuple[str, str] | None:
    """The paper's final model (RBF-HT A, B-GPDM) if fitted, else the first fitted B-GPDM,
    else the first fitted configuration (in the study's order)."""
    if not available:
        return None
    if REFERENCE_CONFIGURATION in available:
        return REFERENCE_CONFIGURATION
    balanced = [pair for pair in available if pair[1] == "bgpdm"]
    return balanced[0] if balanced else available[0]


def restoration_check(
    joint_names: Sequence[str],
    recorded: np.ndarray,
    metrics_report: Mapping[str, Any],
) -> dict[str, Any]:
    """Claim 7 for one model: does the restored motion follow, smooth and shrink?

    Judged joints: the Fig. 16 joints (shoulder, knee, ankle pitches) that move
    (range >= :data:`MOVING_FRACTION` of the largest joint range); all moving
    joints if none of them does. ``follows``: every judged joint's RMSE is at most
    :data:`FOLLOW_RMSE_FRACTION` of its recorded range. ``smoother``: every judged
    joint's restored mean squared second difference is below the recorded one.
    ``reduced_range``: some moving joint has restored/recorded range < 1.
    """
    from nao_gpdm.plotting import FIG16_JOINTS

    names = list(joint_names)
    ranges = np.ptp(np.asarray(recorded, dtype=float), axis=0)
    moving = ranges >= MOVING_FRACTION * ranges.max()
    judged = [n for n in FIG16_JOINTS if n in names and moving[names.index(n)]]
    if not judged:
        judged = [n for n, m in zip(names, moving) if m]
    recon = metrics_report["reconstruction"]
    rough = metrics_report["restored_roughness"]
    joints = {}
    for name in judged:
        j = names.index(name)
        rmse = float(recon["joint_rmse"][j])
        joints[name] = {
            "rmse": rmse,
            "range": float(ranges[j]),
            "rmse_to_range": rmse / float(ranges[j]),
            "roughness_recorded": float(rough["recorded"][j]),
            "roughness_restored": float(rough["restored"][j]),
            "roughness_ratio": float(rough["restored"][j]) / float(rough["recorded"][j]),
            "range_ratio": _number(recon["range_ratio"][j]),
        }
    shrunk = {
        n: _number(recon["range_ratio"][j])
        for j, n in enumerate(names)
        if moving[j] and _number(recon["range_ratio"][j]) < 1.0
    }
    follows = all(v["rmse_to_range"] <= FOLLOW_RMSE_FRACTION for v in joints.values())
    smoother = all(v["roughness_ratio"] < 1.0 for v in joints.values())
    return {
        "judged_joints": joints,
        "follows": bool(follows),
        "smoother": bool(smoother),
        "reduced_range": bool(shrunk),
        "joints_with_reduced_range": shrunk,
        "holds": bool(follows and smoother and shrunk),
    }


def _claim_restoration(results: Mapping[str, Any], restoration: Mapping[str, Any]) -> dict:
    rule = (
        "On every motion, for the reference model (RBF-HT A + B-GPDM, the paper's Fig. 16 "
        "model; else the first fitted B-GPDM): each judged joint (the Fig. 16 joints that "
        f"move, range >= {MOVING_FRACTION:.0%} of the largest) has restored-vs-recorded RMSE "
        f"<= {FOLLOW_RMSE_FRACTION:.0%} of its recorded range (the curves overlap at Fig. 16's "
        "scale), a lower mean squared second difference restored than recorded (smoother), "
        "and at least one moving joint has restored/recorded range ratio < 1."
    )
    items = [{"motion": motion, **check} for motion, check in restoration.items()]
    if not items:
        return _untested(7, rule, "no configuration fitted")
    return _claim(7, _all_hold(items), rule, items)


def evaluate_claims(
    results: Mapping[str, Any], restoration: Mapping[str, Any] | None = None
) -> list[dict[str, Any]]:
    """Each of :data:`CLAIMS` as ``{id, claim, holds, rule, numbers}``.

    ``holds`` is True/False by the stated ``rule`` (a claim holds when it holds on
    every motion and model it concerns), or None with a ``reason`` when this
    study's inputs cannot test it. ``numbers`` lists the compared values, each
    item with its own ``holds``. ``restoration`` maps motion -> :func:`restoration_check`.
    """
    if restoration is None:
        restoration = results.get("restoration", {})
    return [
        _claim_rates(results),
        _claim_family(results, 2, "pca"),
        _claim_family(results, 3, "autoencoder"),
        _claim_kernels(results),
        _claim_crowding(results),
        _claim_balanced(results),
        _claim_restoration(results, restoration),
    ]


# -- the whole study ----------------------------------------------------------------------------


def _tasks(motions: Sequence[StudyMotion], settings: StudySettings) -> list[ConfigurationTask]:
    tasks = []
    for motion in motions:
        for reduction in settings.reductions:
            for model in settings.models:
                tasks.append(
                    ConfigurationTask(
                        index=len(tasks),
                        motion=motion.name,
                        reduction=reduction,
                        model=model,
                        joint_names=motion.joint_names,
                        train=motion.train,
                        test=motion.test,
                        settings=settings,
                    )
                )
    return tasks


def _configuration_record(outcome: Mapping[str, Any], motion: StudyMotion) -> dict[str, Any]:
    """The JSON part of one outcome (no arrays), with per-joint values named."""
    record: dict[str, Any] = {
        key: outcome[key] for key in ("motion", "reduction", "model", "status", "wall_time_s")
    }
    record["worker"] = outcome.get("worker")
    record["label"] = configuration_label(outcome["reduction"], outcome["model"])
    if outcome["status"] != "ok":
        record["error"] = outcome["error"]
        if "traceback" in outcome:
            record["traceback"] = outcome["traceback"]
        return record
    report = outcome["metrics"]
    record["metrics"] = report
    record["eval_time_s"] = outcome["eval_time_s"]
    record["summary"] = summarise(outcome)
    recon = report["reconstruction"]
    record["per_joint"] = {
        name: {
            "rmse": recon["joint_rmse"][j],
            "range_ratio": recon["range_ratio"][j],
            "roughness_recorded": report["restored_roughness"]["recorded"][j],
            "roughness_restored": report["restored_roughness"]["restored"][j],
        }
        for j, name in enumerate(motion.joint_names)
    }
    return record


def run_study(
    motions: Sequence[StudyMotion],
    settings: StudySettings | None = None,
    out_dir: str | os.PathLike[str] | None = None,
    jobs: int | None = None,
) -> dict[str, Any]:
    """Tables, fits, rankings, claims; with ``out_dir``, also the figures, JSON and report.

    Returns the JSON-able results (what ``results.json`` holds).
    """
    settings = (settings or StudySettings()).check()
    if not motions:
        raise ValueError("no motions to study")
    names = [m.name for m in motions]
    if len(set(names)) != len(names):
        raise ValueError(f"motion names must be unique, got {names}")
    start = time.perf_counter()
    # Single-threaded BLAS here too: on a busy machine threads made these 500 x 500
    # eigen-decompositions 40x slower (45 s against 1.2 s for one motion's table).
    with one_blas_thread():
        contribution = {
            m.name: contribution_tables(m, settings.reductions, settings.max_dim) for m in motions
        }
    tasks = _tasks(motions, settings)
    jobs = jobs if jobs is not None else (os.cpu_count() or 1)
    log.info(
        "study: %d motions x %d reductions x %d models = %d configurations on %d worker(s)",
        len(motions),
        len(settings.reductions),
        len(settings.models),
        len(tasks),
        min(jobs, len(tasks)),
    )
    outcomes = run_configurations(tasks, jobs=jobs)
    by_name = {m.name: m for m in motions}
    configurations = [_configuration_record(o, by_name[o["motion"]]) for o in outcomes]
    results: dict[str, Any] = {
        "settings": {**settings.to_dict(), "jobs": int(jobs)},
        "motions": [m.to_dict() for m in motions],
        "contribution": contribution,
        "configurations": configurations,
    }
    rankings, restoration, references = {}, {}, {}
    for motion in motions:
        rows = [c for c in configurations if c["motion"] == motion.name and c["status"] == "ok"]
        rankings[motion.name] = rank_configurations(rows)
        reference = _reference_row(results, motion.name)
        if reference is not None:
            references[motion.name] = {
                "reduction": reference["reduction"],
                "model": reference["model"],
            }
            restoration[motion.name] = {
                "reduction": reference["reduction"],
                "model": reference["model"],
                **restoration_check(motion.joint_names, motion.train, reference["metrics"]),
            }
    results["rankings"] = rankings
    results["reference"] = references
    results["restoration"] = restoration
    results["claims"] = evaluate_claims(results, restoration)
    results["failed"] = [
        {k: c[k] for k in ("motion", "reduction", "model", "error")}
        for c in configurations
        if c["status"] != "ok"
    ]
    results["figures"] = []
    if out_dir is not None:
        Path(out_dir).mkdir(parents=True, exist_ok=True)
        results["figures"] = write_figures(Path(out_dir), results, motions, outcomes)
    results["wall_time_s"] = time.perf_counter() - start
    if out_dir is not None:
        write_report_files(Path(out_dir), results)
    return results


# -- output -------------------------------------------------------------------------------------


def _json_ready(value: Any) -> Any:
    """Plain JSON values: NaN/inf become null (strict JSON has no NaN), numpy becomes Python."""
    if isinstance(value, Mapping):
        return {str(k): _json_ready(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_json_ready(v) for v in value]
    if isinstance(value, np.ndarray):
        return [_json_ready(v) for v in value.tolist()]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _write_json(path: Path, results: Mapping[str, Any]) -> None:
    path.write_text(json.dumps(_json_ready(results), indent=2, allow_nan=False) + "\n")


def _safe_name(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in name)


def latent_grid_columns(n_models: int) -> int:
    """Panels per row of a latent grid: two reductions side by side when there are few models."""
    return 2 * n_models if 2 * n_models <= 4 else n_models


def write_figures(
    out_dir: Path,
    results: Mapping[str, Any],
    motions: Sequence[StudyMotion],
    outcomes: Sequence[Mapping[str, Any]],
) -> list[str]:
    """Per motion: ``<motion>_latent_grid.png`` (Figs. 6-15) and ``<motion>_joints.png`` (Fig. 16).

    Returns the written file names (relative to ``out_dir``). A latent grid needs
    a latent dimension of at least 3 (the first three coordinates are drawn).
    Without matplotlib no figures are written (logged).
    """
    try:
        from nao_gpdm import plotting
    except ImportError as exc:  # pragma: no cover - depends on the environment
        log.warning("figures skipped (%s); install the 'plot' extra", exc)
        return []
    written: list[str] = []
    n_models = len(results["settings"]["models"])
    for motion in motions:
        mine = [o for o in outcomes if o["motion"] == motion.name and o["status"] == "ok"]
        if not mine:
            log.warning("%s: every configuration failed; no figures", motion.name)
            continue
        stem = _safe_name(motion.name)
        if results["settings"]["latent_dim"] >= 3:
            panels = {}
            for outcome in mine:
                smooth = outcome["metrics"]["latent"]["smoothness"]
                label = configuration_label(outcome["reduction"], outcome["model"])
                panels[f"{label} (s={_number(smooth):.3g})"] = outcome["latent"][:, :3]
            name = f"{stem}_latent_grid.png"
            try:
                plotting.plot_latent_grid(
                    panels,
                    out_dir / name,
                    ncols=latent_grid_columns(n_models),
                    title=f"{motion.name}: latent trajectories coloured by frame "
                    "(s = smoothness, lower is smoother)",
                )
                written.append(name)
            except ValueError as exc:
                log.warning("%s: latent grid not drawn: %s", motion.name, exc)
        reference = results["reference"].get(motion.name)
        if reference is not None:
            outcome = next(
                o
                for o in mine
                if (o["reduction"], o["model"]) == (reference["reduction"], reference["model"])
            )
            name = f"{stem}_joints.png"
            times = np.arange(len(motion.train)) / motion.rate_hz
            try:
                plotting.plot_joint_traces(
                    times,
                    motion.train,
                    outcome["restored"],
                    list(motion.joint_names),
                    path=out_dir / name,
                    title=f"{motion.name}: recorded (purple) vs restored (green), "
                    f"{configuration_label(reference['reduction'], reference['model'])}",
                )
                written.append(name)
            except ValueError as exc:
                log.warning("%s: joint traces not drawn: %s", motion.name, exc)
    return written


def write_report_files(out_dir: Path, results: Mapping[str, Any]) -> list[Path]:
    """``results.json`` and ``report.md`` in ``out_dir`` (created)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    _write_json(out_dir / "results.json", results)
    (out_dir / "report.md").write_text(format_report(results))
    return [out_dir / "results.json", out_dir / "report.md"]


def _fmt(value: Any, digits: int = 4) -> str:
    if value is None:
        return "n/a"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, int):
        return str(value)
    value = float(value)
    if not math.isfinite(value):
        return "n/a"
    return f"{value:.{digits}g}"


def _percent(value: Any) -> str:
    return "n/a" if value is None or not math.isfinite(value) else f"{100 * value:.2f}"


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join(" --- " for _ in header) + "|"]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return lines


def _contribution_section(results: Mapping[str, Any], motion: str) -> list[str]:
    tables = results["contribution"][motion]
    names = [n for n, t in tables.items() if t.get("applicable")]
    if not names:
        return ["No eigenvalue-based reduction in this study."]
    dims = results["settings"]["contribution_dims"]
    rows = []
    for d in range(dims):
        row = [f"{d + 1}-D"]
        for name in names:
            rates = tables[name].get("rates", [])
            row.append(_percent(rates[d]) if d < len(rates) else "n/a")
        rows.append(row)
    lines = [
        "Cumulative contribution rate (%) on the training frames, "
        "sum(lambda[:m]) / sum(lambda[lambda > 0]) (PCA: the paper's Table 1; kernels: Table 2).",
        "",
        *_table(["dims", *(reduction_label(n) for n in names)], rows),
        "",
    ]
    negatives = []
    for name in names:
        table = tables[name]
        if "error" in table:
            negatives.append(f"- {reduction_label(name)}: failed: {table['error']}")
        elif table["n_negative"]:
            negatives.append(
                f"- {reduction_label(name)}: {table['n_negative']} negative eigenvalues "
                f"(most negative {_fmt(table['most_negative'])}; their magnitudes sum to "
                f"{_percent(table['negative_to_positive'])} % of the positive sum), excluded "
                "from the rates"
            )
    if negatives:
        lines += ["Negative eigenvalues (indefinite kernels):", "", *negatives, ""]
    else:
        lines += ["No negative eigenvalues.", ""]
    return lines


def _metrics_section(results: Mapping[str, Any], motion: str) -> list[str]:
    k = results["settings"]["k"]
    header = [
        "configuration",
        "smoothness",
        "crowding",
        "detached",
        "recon RMSE (rad)",
        "range ratio min/mean",
        "1-step RMSE",
        f"{k}-step RMSE",
        "rollout settles",
        "period ratio",
        "amplitude ratio",
        "fit (s)",
        "evaluations",
    ]
    rows = []
    baseline = None
    for c in results["configurations"]:
        if c["motion"] != motion:
            continue
        if c["status"] != "ok":
            rows.append([c["label"], "FAILED", *([""] * (len(header) - 2))])
            continue
        s = c["summary"]
        prediction = c["metrics"].get("prediction") or {}
        if baseline is None and "baseline_last_pose_rmse" in prediction:
            baseline = prediction
        rows.append(
            [
                c["label"],
                _fmt(s["smoothness"]),
                _fmt(s["crowding"], 3),
                _fmt(s["detached"], 3),
                _fmt(s["reconstruction_rmse"]),
                f"{_fmt(s['range_ratio_min'], 3)} / {_fmt(s['range_ratio_mean'], 3)}",
                _fmt(s["onestep_rmse"]),
                _fmt(s["kstep_rmse"]),
                _fmt(s["rollout_settles"]),
                _fmt(s["rollout_period_ratio"], 3),
                _fmt(s["rollout_amplitude_ratio"], 3),
                _fmt(s["fit_time_s"], 3),
                str(s["evaluations"]),
            ]
        )
    lines = _table(header, rows)
    if baseline is not None:
        lines += [
            "",
            f"Baselines on the same held-out frames: last pose 1-step "
            f"{_fmt(baseline['baseline_last_pose_rmse'])}, {k}-step "
            f"{_fmt(baseline['baseline_last_pose_kstep_rmse'])} rad; PCA-3 AR(1) 1-step "
            f"{_fmt(baseline['baseline_ar1_pca3_rmse'])}, {k}-step "
            f"{_fmt(baseline['baseline_ar1_pca3_kstep_rmse'])} rad.",
        ]
    return lines


def _ranking_section(results: Mapping[str, Any], motion: str) -> list[str]:
    ranking = results["rankings"].get(motion, [])
    if not ranking:
        return ["No configuration fitted."]
    used = list(ranking[0]["ranks"])
    rows = [
        [
            str(r["place"]),
            configuration_label(r["reduction"], r["model"]),
            f"{r['mean_rank']:.2f}",
            *(f"{r['ranks'][m]:g}" for m in used),
        ]
        for r in ranking
    ]
    return [
        f"Mean rank over {', '.join(used)} (1 = best on each; ties share the average rank).",
        "",
        *_table(["place", "configuration", "mean rank", *used], rows),
    ]


def _restoration_section(results: Mapping[str, Any], motion: str) -> list[str]:
    check = results["restoration"].get(motion)
    if check is None:
        return []
    rows = [
        [
            name,
            _fmt(v["rmse"], 3),
            _fmt(v["range"], 3),
            _percent(v["rmse_to_range"]),
            _fmt(v["roughness_ratio"], 3),
            _fmt(v["range_ratio"], 3),
        ]
        for name, v in check["judged_joints"].items()
    ]
    label = configuration_label(check["reduction"], check["model"])
    return [
        f"Restored vs recorded training angles ({label}; the paper's Fig. 16):",
        "",
        *_table(
            [
                "joint",
                "RMSE (rad)",
                "recorded range (rad)",
                "RMSE / range (%)",
                "roughness restored/recorded",
                "range ratio",
            ],
            rows,
        ),
    ]


def _claims_section(results: Mapping[str, Any]) -> list[str]:
    lines = []
    for claim in results["claims"]:
        verdict = {True: "holds", False: "does not hold", None: "not tested"}[claim["holds"]]
        lines += [f"### Claim {claim['id']}: {verdict}", "", f"> {claim['claim']}", ""]
        lines += [f"Rule: {claim['rule']}", ""]
        if claim["holds"] is None:
            lines += [f"Not tested: {claim['reason']}.", ""]
            continue
        lines += _claim_numbers(claim)
        lines.append("")
    return lines


def _claim_numbers(claim: Mapping[str, Any]) -> list[str]:
    items = claim["numbers"]
    number = claim["id"]

    def mark(item: Mapping[str, Any]) -> str:
        return {True: "holds", False: "does not hold", None: "reported"}[item["holds"]]

    lines = []
    if number == 1:
        for item in items:
            lines.append(
                f"- {item['motion']}, {reduction_label(item['kernel'])}: 2-D "
                f"{_percent(item['rate_2d'])} %, 3-D {_percent(item['rate_3d'])} % ({mark(item)})"
            )
    elif number in (2, 3):
        base = "pca" if number == 2 else "autoencoder"
        for item in items:
            kernels = ", ".join(f"{k} {_fmt(v)}" for k, v in item["kpca"].items())
            lines.append(
                f"- {item['motion']}, {MODEL_LABELS[item['model']]}: {reduction_label(base)} "
                f"{_fmt(item[base])} vs kPCA median {_fmt(item['kpca_median'])} ({kernels}) "
                f"({mark(item)})"
            )
    elif number == 4:
        for item in items:
            lines.append(
                f"- {item['motion']}, {MODEL_LABELS[item['model']]}: RBF {_fmt(item['rbf'])}, "
                f"tanh {_fmt(item['tanh'])} vs linear {_fmt(item['linear'])}, polynomial "
                f"{_fmt(item['polynomial'])} ({mark(item)})"
            )
    elif number == 5:
        for item in items:
            lines.append(
                f"- {item['motion']}, {MODEL_LABELS[item['model']]}: crowding RBF "
                f"{_fmt(item['rbf'], 3)} vs RBF-HT A {_fmt(item['rbf_ht_a'], 3)} "
                f"(RBF-HT B {_fmt(item['rbf_ht_b'], 3)}) ({mark(item)})"
            )
    elif number == 6:
        for item in items:
            lines.append(
                f"- {item['motion']}, {reduction_label(item['reduction'])}: GPDM "
                f"{_fmt(item['gpdm'])} vs B-GPDM {_fmt(item['bgpdm'])} ({mark(item)})"
            )
        lines.append(
            f"- B-GPDM is smoother in {claim['fraction_holding']:.0%} of the {len(items)} pairs."
        )
    elif number == 7:
        for item in items:
            joints = item["judged_joints"]
            worst_rmse = max(v["rmse_to_range"] for v in joints.values())
            worst_rough = max(v["roughness_ratio"] for v in joints.values())
            shrunk = item["joints_with_reduced_range"]
            lines.append(
                f"- {item['motion']} ({configuration_label(item['reduction'], item['model'])}): "
                f"largest RMSE/range {_percent(worst_rmse)} % over {', '.join(joints)} "
                f"(follows: {_fmt(item['follows'])}); largest roughness ratio "
                f"{_fmt(worst_rough, 3)} (smoother: {_fmt(item['smoother'])}); "
                f"{len(shrunk)} moving joints with range ratio < 1"
                + (
                    f", smallest {min(shrunk, key=shrunk.get)} {_fmt(min(shrunk.values()), 3)}"
                    if shrunk
                    else ""
                )
                + f" ({mark(item)})"
            )
    return lines


def format_report(results: Mapping[str, Any]) -> str:
    """``report.md``: settings, per-motion tables and ranking, the claims, failures."""
    s = results["settings"]
    lines = [
        "# Kernel study: PCA, auto-encoder and kernel PCA initialisations of GPDM / B-GPDM",
        "",
        "Measured with METHOD.md section 4 (smoothness: mean |second difference|^2 over mean "
        "|step|^2 of the latent trajectory, lower is smoother; crowding: fraction of latent "
        "points with a point > 5 frames away closer than the median step while the poses "
        "differ by > 3 median pose steps; detached: fraction of steps > 3 median steps).",
        "",
        f"Settings: {s['train_frames']} training frames, {s['latent_dim']}-D latent, "
        f"I = {s['I']}, L = {s['L']}, seed {s['seed']}, {s['k']}-step prediction on the "
        f"held-out frames ({s['prediction']} predictions), {s['rollout_steps']}-step rollout "
        "from the last training latent (its last quarter judged); "
        f"reductions {', '.join(s['reductions'])}; models {', '.join(s['models'])}; "
        f"{s['jobs']} worker(s).",
    ]
    if "wall_time_s" in results:
        lines.append(f"Wall time: {_duration(results['wall_time_s'])}.")
    lines += ["", "## Verdict on the paper's claims", ""]
    for claim in results["claims"]:
        verdict = {True: "holds", False: "does NOT hold", None: "not tested"}[claim["holds"]]
        lines.append(f"{claim['id']}. {claim['claim']} **{verdict}**")
    lines.append("")
    figures = set(results.get("figures", []))
    for motion in results["motions"]:
        name = motion["name"]
        lines += [
            f"## {name}",
            "",
            f"Source {motion['source']}: {motion['frames']} frames at {motion['rate_hz']:.4g} Hz, "
            f"{len(motion['joints'])} joints ({motion['train_frames']} training, "
            f"{motion['test_frames']} held out)"
            + (
                f"; dropped (not moving): {', '.join(motion['dropped_joints'])}"
                if motion["dropped_joints"]
                else ""
            )
            + ".",
            "",
            "### Contribution rates",
            "",
            *_contribution_section(results, name),
            "### Metrics",
            "",
            *_metrics_section(results, name),
            "",
            "### Ranking",
            "",
            *_ranking_section(results, name),
            "",
        ]
        restoration = _restoration_section(results, name)
        if restoration:
            lines += ["### Restored angles", "", *restoration, ""]
        stem = _safe_name(name)
        for figure, caption in (
            (f"{stem}_latent_grid.png", "latent trajectories (Figs. 6-15)"),
            (f"{stem}_joints.png", "recorded vs restored angles (Fig. 16)"),
        ):
            if figure in figures:
                lines += [f"![{name}: {caption}]({figure})", ""]
    lines += ["## The claims in detail", "", *_claims_section(results)]
    failed = results.get("failed", [])
    lines += ["## Failed configurations", ""]
    if failed:
        lines += [
            f"- {f['motion']} {configuration_label(f['reduction'], f['model'])}: {f['error']}"
            for f in failed
        ]
    else:
        lines.append("None.")
    lines.append("")
    return "\n".join(lines)
