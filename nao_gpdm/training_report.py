"""Scoring a trained model and writing it with its report: the other half of training.

:func:`write_training_report` scores the fit (:func:`evaluate_training`), writes
the model file (its metadata carries the sources, topic, frames, ``rate_hz`` -
the predictor's model step -, the reduction, the configuration and the metrics;
:func:`training_metadata`) and, beside it, ``<stem>_report/``
(:func:`report_dir_for`) with ``metrics.json`` and the paper-style figures (3-D
latent coloured by time, recorded vs restored key joints, objective per outer
iteration; :func:`write_report_files`). :func:`format_report` is the few lines
the command line prints.

Every report says which joints were modelled: ``metrics.json`` has ``joint_names``
(M of them, also ``training.joints``), ``dropped_joints`` (selected but still in
the training frames, left out by :func:`nao_gpdm.datasets.moving_joints` against
METHOD.md section 2; the reason is in :mod:`nao_gpdm.datasets`) with the rule's
``static_joint_std``, and ``training.dynamics_weight`` (lambda, M/d for B-GPDM);
:func:`format_report` prints M, lambda and the dropped joints.
"""

from __future__ import annotations

import logging
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from nao_gpdm.datasets import STATIC_JOINT_STD, TrainingData
from nao_gpdm.gpdm import GPDM
from nao_gpdm.reporting import json_ready, write_json
from nao_gpdm.training import TrainingConfigError

log = logging.getLogger(__name__)

__all__ = [
    "PREDICTION_K",
    "TrainingReport",
    "evaluate_training",
    "format_report",
    "pooled_prediction",
    "report_dir_for",
    "training_metadata",
    "write_report_files",
    "write_training_report",
]

#: Steps ahead of the k-step prediction metric; held-out parts must be longer to be scored.
PREDICTION_K = 10
ROLLOUT_FIGURE_STEPS = 300


def _pooled_rmse(parts: list[tuple[float, int]]) -> float:
    """RMSE over all entries of several parts, from each part's RMSE and entry count."""
    total = sum(n for _, n in parts)
    return math.sqrt(sum(r * r * n for r, n in parts) / total)


def pooled_prediction(parts: Sequence[Mapping[str, Any]], k: int) -> dict[str, Any]:
    """Several held-out parts' predictions (:func:`nao_gpdm.evaluation.held_out_prediction`
    dicts) as one: every RMSE over all their squared errors, as if one part."""
    pooled: dict[str, Any] = {"test_frames": sum(p["test_frames"] for p in parts), "k": k}
    for key in parts[0]:
        if key.endswith("rmse"):
            steps = k if "kstep" in key else 1
            pooled[key] = _pooled_rmse([(p[key], p["test_frames"] - steps) for p in parts])
    pooled["horizons"] = _pooled_horizons(parts)
    pooled["skill_1"] = pooled["horizons"].get("1", {}).get("skill", math.nan)
    pooled["skill_k"] = pooled["horizons"].get(str(k), {}).get("skill", math.nan)
    return pooled


def evaluate_training(model: GPDM, data: TrainingData, k: int = PREDICTION_K) -> dict[str, Any]:
    """:func:`nao_gpdm.evaluation.evaluate` of the fit, held-out prediction pooled over inputs.

    Held-out parts of ``k`` frames or fewer are not scored. With several inputs,
    ``prediction`` pools the squared errors of every input's held-out part
    (exactly as one RMSE over all of them) and ``prediction_by_source`` lists each.
    """
    from nao_gpdm.evaluation import evaluate

    stacked = np.vstack(data.sequences)
    scored = [(info, rest) for info, rest in zip(data.sources, data.held_out) if len(rest) > k]
    if not scored:
        report = evaluate(model, stacked, None, k=k)
    else:
        by_source = []
        for info, rest in scored:
            part = evaluate(model, stacked, rest, k=k)
            by_source.append({"source": info.path, **part["prediction"]})
        report = part
        if len(scored) > 1:
            report["prediction"] = pooled_prediction(by_source, k)
        report["prediction_by_source"] = by_source
    report["training"].update(
        {
            "sequences": len(data.sequences),
            "sequence_frames": [len(s) for s in data.sequences],
            "n_outer": model.n_outer,
            "n_inner": model.n_inner,
            "reduction": model.reduction,
            "dynamics_weight": float(model.dynamics_weight_),
            "objective_history": [float(v) for v in model.objective_history_],
            # set by the trainer's cycle check only (TrainingConfig has no dynamics kernel):
            # the dynamics noise the kept refit started from, None for the first fit
            "cycle_refit_noise": None
            if model.dynamics_kernel is None
            else float(model.dynamics_kernel.as_dict()["alpha4"]),
        }
    )
    report["joint_names"] = list(data.joint_names)
    report["dropped_joints"] = list(data.dropped_joints)
    report["static_joint_std"] = STATIC_JOINT_STD
    report["sources"] = [s.to_dict() for s in data.sources]
    report["rate_hz"] = data.rate_hz
    report["config"] = data.config.to_dict()
    return json_ready(report)


def _pooled_horizons(parts: Sequence[Mapping[str, Any]]) -> dict[str, dict[str, float]]:
    """Every predictor's RMSE at each horizon pooled over the inputs' held-out parts
    (weighted by the rows each scored: its frames less the horizon and the warm-up
    of :func:`nao_gpdm.baselines.baseline_table`), and the skill recomputed."""
    from nao_gpdm.baselines import skill

    pooled: dict[str, dict[str, float]] = {}
    for key in parts[0]["horizons"]:
        steps = int(key)
        rows = [
            (p["horizons"][key], p["test_frames"] - steps - (max(2, p["ar_order"]) - 1))
            for p in parts
        ]
        rows = [(row, n) for row, n in rows if n > 0]
        if not rows:
            continue
        names = [name for name in rows[0][0] if name != "skill"]
        entry = {
            name: _pooled_rmse([(row[name], n) for row, n in rows if math.isfinite(row[name])])
            for name in names
        }
        entry["skill"] = skill(entry["model"], [v for n, v in entry.items() if n != "model"])
        pooled[key] = entry
    return pooled


def training_metadata(
    data: TrainingData, metrics: dict[str, Any] | None = None, report_dir: str | None = None
) -> dict[str, Any]:
    """What the model file records about its training (``model.metadata_`` after loading)."""
    config = data.config
    meta: dict[str, Any] = {
        "sources": [s.path for s in data.sources],
        "topic": config.topic,
        "frames": [s.to_dict() for s in data.sources],
        "train_frames": data.n_frames,
        "rate_hz": float(data.rate_hz),
        "reduction": config.reduction,
        "reduction_params": dict(config.reduction_params),
        "dropped_joints": list(data.dropped_joints),
        "dropped_joint_values": dict(data.dropped_joint_values),
        "config": config.to_dict(),
    }
    if report_dir is not None:
        meta["report"] = report_dir
    if metrics is not None:
        meta["metrics"] = metrics
    return json_ready(meta)


def _split(array: np.ndarray, lengths: Sequence[int]) -> list[np.ndarray]:
    return np.split(array, np.cumsum(lengths)[:-1])


def write_report_files(
    directory: str | os.PathLike,
    model: GPDM,
    sequences: Sequence[np.ndarray],
    metrics: dict[str, Any],
    rate_hz: float,
    *,
    prefix: str = "",
    title: str = "",
    sources: Sequence[str] | None = None,
    start_frames: Sequence[int] | None = None,
) -> list[Path]:
    """``<prefix>metrics.json`` and, with matplotlib, the figures; the paths written.

    Figures: ``<prefix>latent.png`` (3-D latent coloured by time, the mean rollout
    from the last point in red; only for a 3-D latent), ``<prefix>joints.png``
    (recorded vs restored key joints; ``<prefix>joints_<k>.png`` per sequence when
    there are several), ``<prefix>objective.png`` and, with a held-out part,
    ``<prefix>prediction.png`` (RMSE against the horizon, the model and every simple
    predictor).
    """
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    written = [write_json(directory / f"{prefix}metrics.json", metrics)]
    try:
        from nao_gpdm import plotting

        kind = "B-GPDM" if model.balanced else "GPDM"
        label = f"{title}: " if title else ""
        latent = _split(model.latent_, model.sequence_lengths_)
        if model.n_components == 3:
            written.append(
                plotting.plot_latent_3d(
                    latent if len(latent) > 1 else latent[0],
                    directory / f"{prefix}latent.png",
                    title=f"{label}{kind} latent trajectory",
                    overlay=model.rollout(model.latent_[-1], ROLLOUT_FIGURE_STEPS),
                )
            )
        else:
            log.info("no latent figure: the latent space is %d-D, not 3-D", model.n_components)
        restored = _split(model.reconstruct(), model.sequence_lengths_)
        starts = list(start_frames) if start_frames is not None else [0] * len(sequences)
        for k, (recorded, back) in enumerate(zip(sequences, restored)):
            name = f"{prefix}joints.png" if len(sequences) == 1 else f"{prefix}joints_{k + 1}.png"
            where = f" ({sources[k]})" if sources and len(sequences) > 1 else ""
            written.append(
                plotting.plot_joint_traces(
                    (starts[k] + np.arange(len(recorded))) / rate_hz,
                    recorded,
                    back,
                    list(model.joint_names_ or ()),
                    path=directory / name,
                    title=f"{label}recorded vs restored{where}",
                )
            )
        written.append(
            plotting.plot_objective(
                model.objective_history_,
                directory / f"{prefix}objective.png",
                title=f"{label}{kind} training objective",
            )
        )
        horizons = metrics.get("prediction", {}).get("horizons")
        if horizons:
            written.append(
                plotting.plot_prediction_errors(
                    horizons,
                    directory / f"{prefix}prediction.png",
                    title=f"{label}held-out error against the simple predictors",
                )
            )
    except ImportError as exc:
        log.warning("figures skipped (%s); install the 'plot' extra for them", exc)
    return written


@dataclass(frozen=True)
class TrainingReport:
    """What :func:`write_training_report` wrote."""

    model_path: Path
    report_dir: Path
    files: list[Path]
    metrics: dict[str, Any]


def report_dir_for(model_path: str | os.PathLike) -> Path:
    """``walk.npz`` -> ``walk_report/`` beside it."""
    path = Path(model_path)
    return path.with_name(f"{path.stem}_report")


def write_training_report(
    model: GPDM, data: TrainingData, out_path: str | os.PathLike
) -> TrainingReport:
    """Score the fit, write the model file ``out_path`` and ``<stem>_report/`` beside it.

    Raises:
        TrainingConfigError: ``out_path`` does not end in ``.npz`` (``field`` is ``output``).
    """
    from nao_gpdm.model_io import save_model

    out_path = Path(out_path)
    if out_path.suffix != ".npz":
        raise TrainingConfigError("output", f"the model file must end in .npz, got {out_path}")
    metrics = evaluate_training(model, data)
    report_dir = report_dir_for(out_path)
    metadata = training_metadata(data, metrics, report_dir.name)
    save_model(model, out_path, metadata=metadata)
    files = write_report_files(
        report_dir,
        model,
        data.sequences,
        metrics,
        data.rate_hz,
        title=out_path.stem,
        sources=[s.path for s in data.sources],
        start_frames=[s.start for s in data.sources],
    )
    return TrainingReport(out_path, report_dir, files, metrics)


def format_report(name: str, report: dict) -> str:
    """A few lines summarising :func:`evaluate_training` / ``evaluate`` output.

    The first says M (the joints modelled) and, for B-GPDM, lambda = M/d; with
    :func:`evaluate_training`'s report the second names the joints left out as
    still in the training frames (or says there were none).
    """

    def num(value: Any, spec: str) -> str:
        return "n/a" if value is None else format(value, spec)

    lat, rec = report["latent"], report["reconstruction"]
    tr = report["training"]
    kind = "B-GPDM" if tr["balanced"] else "GPDM"
    if tr["balanced"] and "dynamics_weight" in tr:
        kind += f" (lambda = M/d = {tr['dynamics_weight']:.4g})"
    lines = [
        f"{name}: {tr['frames']} frames x M = {tr['joints']} joints, {kind}, "
        f"{tr['evaluations']} evaluations in {tr['fit_time_s']:.1f} s, "
        f"objective {num(tr['objective'], '.6g')}",
    ]
    if "dropped_joints" in report:
        dropped = report["dropped_joints"]
        lines.append(
            f"  still in the training frames, left out: {', '.join(dropped)} "
            f"({len(dropped)} of {tr['joints'] + len(dropped)} selected)"
            if dropped
            else "  every selected joint moves in the training frames (none left out)"
        )
    lines += [
        f"  latent: smoothness {num(lat['smoothness'], '.4f')}, crowding "
        f"{num(lat['crowding'], '.3f')}, detached {num(lat['detached'], '.3f')}",
        f"  reconstruction RMSE {num(rec['rmse'], '.4f')} rad",
    ]
    if "prediction" in report:
        p = report["prediction"]
        lines.append(
            f"  held-out {p['test_frames']} frames: one-step RMSE {num(p['onestep_rmse'], '.4f')} "
            f"rad (last pose {num(p['baseline_last_pose_rmse'], '.4f')}, AR(1) PCA-3 "
            f"{num(p['baseline_ar1_pca3_rmse'], '.4f')}); {p['k']}-step "
            f"{num(p['kstep_rmse'], '.4f')} (last pose "
            f"{num(p['baseline_last_pose_kstep_rmse'], '.4f')})"
        )
        horizons = p.get("horizons", {})
        if horizons:
            cells = ", ".join(f"{k}: {num(row.get('skill'), '.2f')}" for k, row in horizons.items())
            lines.append(
                "  skill (model RMSE / best of last pose, constant velocity, AR(p), PCA-3 "
                f"AR(1); below 1 beats them all) by steps ahead: {cells}"
            )
    ro = report["rollout"]
    refit = tr.get("cycle_refit_noise")  # evaluate_training's only
    lines.append(
        f"  rollout: settles {ro['settles']}, period ratio {num(ro['period_ratio'], '.3f')}, "
        f"amplitude ratio {num(ro['amplitude_ratio'], '.3f')}"
        + ("" if refit is None else f" (the cycle check's refit, dynamics noise {refit:g})")
    )
    return "\n".join(lines)
