"""Prediction quality: the model's skill against the simple predictors, on every recording.

The **skill** at horizon ``k`` is the model's joint-space RMSE on held-out frames
over the best simple predictor's (METHOD.md §4: last pose, constant velocity,
ridge AR(p) with ``p`` and the ridge chosen on the training frames, PCA-3 AR(1);
:mod:`nao_gpdm.baselines`). Below 1, the model beats every one of them.

Cases:

- the three shipped bags (``bags/``, 100 Hz), read by :func:`nao_gpdm.datasets.load_motion`;
- the shared Webots walk and side step (``../shared/data/webots_nao``), keyframes
  played at their native 25 Hz (at 100 Hz the in-between frames are straight lines);
- CMU subject 07: trained on trial 01, predicting trial 02, joint angles only (the
  root translation is in inches and drifts with the walk), at the capture's 120 Hz.

Within one recording the model is fitted on the first 500 frames or the first
half, whichever is smaller, and scored on the frames after (at most 500); across
recordings, on the first 500 frames of one (or all of it), scored on the first 500
of the other. Joints that do not move in the training frames are dropped, as the
trainer drops them (:func:`nao_gpdm.datasets.prepare_training_data`). The model is
the trainer's default configuration (:class:`nao_gpdm.training.TrainingConfig`)
but for ``--n-outer`` / ``--n-inner``, fitted by :func:`nao_gpdm.training.train`;
its predictions are ``model.predict_ahead``. Every predictor is scored on the
same rows (:func:`nao_gpdm.baselines.baseline_table`).

Prints one JSON object on stdout: ``cases`` (each ``{name, rate_hz, train_frames,
test_frames, joints, ar_order, ar_ridge, fit_s, horizons: {k: {model, last_pose,
constant_velocity, ar, pca3_ar1, skill}}}``; ``null`` where the held-out part is
too short for ``k``), ``worst_skill_1`` / ``worst_skill_10`` (the highest skill
over the cases) and ``cases_beating_all_baselines_1`` / ``_10`` (how many cases
have skill < 1). Progress goes to stderr. One BLAS thread; no ROS process is started.

Usage: ``python benchmarks/predict_quality.py [--quick] [--n-outer 50] [--n-inner 10]``
(``--quick``: I=5, L=5, two cases, a smoke run).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from nao_gpdm.parallel import prefer_one_blas_thread

prefer_one_blas_thread()  # as the trainer runs (before numpy loads BLAS)

import numpy as np  # noqa: E402

from nao_gpdm.baselines import HORIZONS, baseline_table, fit_baselines  # noqa: E402
from nao_gpdm.datasets import TrainingData, load_motion, prepare_training_data  # noqa: E402
from nao_gpdm.mocap import read_amc, read_asf  # noqa: E402
from nao_gpdm.motion import Motion  # noqa: E402
from nao_gpdm.parallel import one_blas_thread  # noqa: E402
from nao_gpdm.reporting import format_duration, json_ready  # noqa: E402
from nao_gpdm.training import TrainingConfig, train  # noqa: E402

REPO_ROOT = Path(__file__).resolve().parents[1]
#: ``../shared/data`` beside the clone, as the tests find it (``test/conftest.py``).
SHARED_DATA = REPO_ROOT.parent / "shared" / "data"
#: The paper's protocol: 500 frames to train, the next 500 held out.
MAX_TRAIN_FRAMES = 500
MAX_TEST_FRAMES = 500
#: Horizons summarised at the top level of the report.
SUMMARY_HORIZONS = (1, 10)
#: I and L of ``--quick``.
QUICK_ITERATIONS = (5, 5)
#: The CMU database's capture rate.
CMU_RATE_HZ = 120.0

Progress = Callable[[str], None]


def _stderr(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


@dataclass(frozen=True)
class Case:
    """One benchmark case: the training data (one sequence) and the held-out frames."""

    name: str
    data: TrainingData
    test: np.ndarray


def split_recording(name: str, motion: Motion, config: TrainingConfig) -> Case:
    """Train on the first ``min(500, N // 2)`` frames of ``motion``, test on up to 500 after.

    ``config`` gives the joints (empty: every channel of ``motion``), the rate and
    the fit's settings; its ``n_frames`` is replaced.
    """
    n_train = min(MAX_TRAIN_FRAMES, motion.n_frames // 2)
    data = prepare_training_data([motion], replace(config, n_frames=n_train), sources=[name])
    return Case(name, data, data.held_out[0][:MAX_TEST_FRAMES])


def cross_recording(
    name: str, train_motion: Motion, test_motion: Motion, config: TrainingConfig
) -> Case:
    """Train on the first ``min(500, N)`` frames of one motion, test on the first 500 of another.

    The test motion is read with the joints the training kept.
    """
    n_train = min(MAX_TRAIN_FRAMES, train_motion.n_frames)
    data = prepare_training_data([train_motion], replace(config, n_frames=n_train), sources=[name])
    return Case(name, data, test_motion.select(data.joint_names)[:MAX_TEST_FRAMES])


def bag_case(name: str, config: TrainingConfig) -> Case:
    """A shipped bag (``bags/<name>``, 100 Hz), the trainer's default joints."""
    motion = load_motion(REPO_ROOT / "bags" / name, topic=config.topic, rate_hz=config.rate_hz)
    return split_recording(f"bag:{name}", motion, config)


def webots_case(stem: str, config: TrainingConfig) -> Case:
    """A shared Webots ``.motion`` file at 25 Hz, every joint it names."""
    config = replace(config, rate_hz=25.0, joint_names=())
    motion = load_motion(SHARED_DATA / "webots_nao" / f"{stem}.motion", rate_hz=config.rate_hz)
    return split_recording(f"webots:{stem}", motion, config)


def cmu_case(config: TrainingConfig) -> Case:
    """CMU subject 07, trial 01 -> trial 02: joint angles (no root translation), 120 Hz."""
    folder = SHARED_DATA / "cmu_mocap"
    skeleton = read_asf(folder / "07-walk.asf")
    first, second = (
        read_amc(folder / f"07_{t}.amc", skeleton, rate_hz=CMU_RATE_HZ) for t in ("01", "02")
    )
    angles = tuple(n for n in first.joint_names if not n.startswith("root_t"))
    config = replace(config, rate_hz=CMU_RATE_HZ, joint_names=angles)
    return cross_recording("cmu:07_01->07_02", first, second, config)


def load_cases(config: TrainingConfig, quick: bool = False) -> list[Case]:
    """Every case (``quick``: the walk bag and the Webots walk)."""
    if quick:
        return [bag_case("walk_forward", config), webots_case("Forwards50", config)]
    return [
        *(bag_case(name, config) for name in ("walk_forward", "lateral_walk", "hand_wave")),
        *(webots_case(stem, config) for stem in ("Forwards50", "SideStepLeft")),
        cmu_case(config),
    ]


def run_case(
    case: Case, horizons: Sequence[int] = HORIZONS, progress: Progress | None = None
) -> dict[str, Any]:
    """Fit the model of ``case.data.config``, score it and every baseline at ``horizons``.

    Returns a JSON-ready dict (NaN as ``None``); ``horizons`` is keyed by ``str(k)``.
    """
    say = progress or (lambda _message: None)
    config = case.data.config
    say(
        f"{case.name}: fitting {case.data.n_frames} x {len(case.data.joint_names)} "
        f"(I={config.n_outer}, L={config.n_inner})"
    )
    start = time.perf_counter()
    model = train(case.data, progress=lambda step: say(f"  {step}"))
    fit_s = time.perf_counter() - start
    baselines = fit_baselines(case.data.sequences)
    say(f"{case.name}: fitted in {format_duration(fit_s)}; scoring {len(case.test)} frames")
    table = baseline_table(baselines, case.test, horizons, predict_ahead=model.predict_ahead)
    return json_ready(
        {
            "name": case.name,
            "rate_hz": case.data.rate_hz,
            "train_frames": case.data.n_frames,
            "test_frames": len(case.test),
            "joints": len(case.data.joint_names),
            "ar_order": baselines["ar"].order_,
            "ar_ridge": baselines["ar"].ridge_,
            "fit_s": round(fit_s, 3),
            "horizons": {str(k): row for k, row in table.items()},
        }
    )


def summarise(cases: Iterable[dict[str, Any]], horizons: Sequence[int] = SUMMARY_HORIZONS) -> dict:
    """``worst_skill_<k>`` (highest over the cases, None if none scored) and
    ``cases_beating_all_baselines_<k>`` (skill < 1) for each of ``horizons``."""
    cases = list(cases)
    summary: dict[str, Any] = {}
    for k in horizons:
        skills = [c["horizons"][str(k)]["skill"] for c in cases if str(k) in c["horizons"]]
        scored = [s for s in skills if s is not None and not math.isnan(s)]
        summary[f"worst_skill_{k}"] = max(scored) if scored else None
        summary[f"cases_beating_all_baselines_{k}"] = sum(s < 1.0 for s in scored)
    return summary


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="I=5, L=5, two cases (a smoke run)")
    parser.add_argument("--n-outer", type=int, default=None, help="outer iterations I (50)")
    parser.add_argument("--n-inner", type=int, default=None, help="inner iterations L (10)")
    args = parser.parse_args(argv)
    defaults = TrainingConfig()
    outer, inner = QUICK_ITERATIONS if args.quick else (defaults.n_outer, defaults.n_inner)
    config = replace(
        defaults,
        n_outer=outer if args.n_outer is None else args.n_outer,
        n_inner=inner if args.n_inner is None else args.n_inner,
    )
    start = time.perf_counter()
    with one_blas_thread():
        cases = [run_case(case, HORIZONS, _stderr) for case in load_cases(config, args.quick)]
    report = {
        "benchmark": "predict_quality",
        "quick": args.quick,
        "n_outer": config.n_outer,
        "n_inner": config.n_inner,
        "horizons": list(HORIZONS),
        "cases": cases,
        **summarise(cases),
        "wall_s": round(time.perf_counter() - start, 1),
    }
    print(json.dumps(json_ready(report), allow_nan=False))


if __name__ == "__main__":
    main()
