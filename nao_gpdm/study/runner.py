"""Running the study: contribution tables, one fit per configuration, the whole study.

:func:`run_configuration` fits and scores one motion x reduction x model (it runs
in a worker, so it never raises); :func:`run_configurations` runs many of them
with :func:`nao_gpdm.parallel.run_tasks`, one progress line each; :func:`run_study`
does everything and, given a folder, writes the figures, ``results.json`` and
``report.md``.
"""

from __future__ import annotations

import logging
import os
import time
import traceback
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from nao_gpdm import metrics
from nao_gpdm.evaluation import held_out_prediction
from nao_gpdm.parallel import Progress, blas_threads, default_workers, one_blas_thread, run_tasks
from nao_gpdm.study.claims import (
    evaluate_claims,
    rank_configurations,
    reference_configuration,
    restoration_check,
    summarise,
)
from nao_gpdm.study.figures import write_figures
from nao_gpdm.study.report import write_report_files
from nao_gpdm.study.settings import StudyMotion, StudySettings, configuration_label

log = logging.getLogger(__name__)

__all__ = [
    "ConfigurationTask",
    "contribution_tables",
    "run_configuration",
    "run_configurations",
    "run_study",
]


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
            tables[name] = {"applicable": True, "error": _error_text(exc)}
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
    frames, ``prediction`` from :func:`~nao_gpdm.evaluation.held_out_prediction`
    and ``restored_roughness``), ``eval_time_s`` and the arrays the figures need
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


def _worker_failed(task: ConfigurationTask, exc: Exception) -> dict[str, Any]:
    """The outcome of a configuration whose worker died (run_configuration itself never raises)."""
    return {
        "index": task.index,
        "motion": task.motion,
        "reduction": task.reduction,
        "model": task.model,
        "status": "failed",
        "error": f"worker failed: {_error_text(exc)}",
        "wall_time_s": float("nan"),
    }


def _describe(outcome: Mapping[str, Any]) -> str:
    """One progress line's news: the configuration, its objective and times, or its error."""
    name = f"{outcome['motion']} {configuration_label(outcome['reduction'], outcome['model'])}"
    if outcome["status"] != "ok":
        return f"{name}: FAILED: {outcome['error']}"
    training = outcome["metrics"]["training"]
    return (
        f"{name}: objective {training['objective']:.6g}, fit {training['fit_time_s']:.3g} s "
        f"({training['evaluations']} evaluations), evaluation {outcome['eval_time_s']:.1f} s"
    )


def run_configurations(
    tasks: Sequence[ConfigurationTask],
    jobs: int | None = None,
    on_result: Callable[[dict[str, Any]], None] | None = None,
) -> list[dict[str, Any]]:
    """:func:`run_configuration` on every task, ``jobs`` at a time; results in task order.

    ``jobs`` defaults to the number of cores. With one job (or one task) the work
    runs in this process; otherwise in a pool of single-threaded-BLAS workers
    (:func:`nao_gpdm.parallel.run_tasks`). A worker that dies is recorded as a
    failed configuration. ``on_result`` (default: a progress log line) is called
    as each configuration finishes.

    Raises:
        ValueError: ``jobs`` is not a positive integer.
    """
    return run_tasks(
        run_configuration,
        tasks,
        jobs,
        on_result=on_result if on_result is not None else Progress(len(tasks), _describe, log),
        on_worker_error=_worker_failed,
    )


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

    Raises:
        ParameterError: a bad setting (:meth:`StudySettings.check`).
        ValueError: no motions, two motions with one name, or ``jobs`` < 1.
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
    jobs = jobs if jobs is not None else default_workers()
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
        reference = reference_configuration(results, motion.name)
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
