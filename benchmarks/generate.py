"""Generate mode's motion: does the model's mean rollout keep the recording's cycle?

For every case (``_cases.py``: the three shipped bags at 100 Hz, the shared Webots
walk and side step at 25 Hz, CMU 07_01 at 120 Hz; the training frames that
``predict_quality.py`` trains on) the model is fitted and its mean rollout run for
60 s from the first training frame (the first two for a second-order model), as the
predictor's generate mode does with its defaults. The rollout is judged against the
training frames by :func:`nao_gpdm.metrics.rollout_report` (METHOD.md §4), the
rollout's latent against the training latent:

- ``objective``: the fit's L, the negative log posterior (lower is better);
- ``settles``: bounded (poses and latent), periodic, not decaying or growing;
  ``bounded``;
- ``period_ratio``: the last half's dominant period over the data's
  (``data_period_frames``); ``data_period_from``: ``training`` when the training
  frames show it, ``recording`` when they hold fewer than two cycles (the Webots side
  step: 62 frames, a 50-frame step) and it is measured on the recording they were cut
  from (training and held-out frames together);
- ``amplitude_ratio``: the last half's peak-to-peak over the data's, mean over the
  joints that move; ``amplitude_ratio_min``: the lowest joint's;
- ``latent_range_ratio``: the rollout latent's extent over the training latent's
  (largest over dimensions; far above 1: the latent ran off);
- ``seconds_until_decay``: when the motion died (:func:`seconds_until_decay`); null
  when it still moves after the 60 s;
- ``data_cycle_amplitude``: what one recorded cycle reaches of the training range
  (:func:`nao_gpdm.cycle.data_cycle_amplitude`); ``cycle_amplitude_ratio``:
  ``amplitude_ratio`` over it;
- ``keeps_cycle``: settles with a period ratio within 0.95-1.05 and a cycle amplitude
  ratio of at least 0.8 (issue #11's goal, against one recorded cycle;
  :func:`nao_gpdm.cycle.judge_cycle`, the test the trainer's cycle check refits by, so a
  configuration with ``cycle_check`` on is judged after its refits);
  ``keeps_cycle_full_range``: the same with ``amplitude_ratio`` (against the whole
  training range, the measure before one recorded cycle was), kept to compare.

Totals: ``cases`` (a count), ``cases_settling``, ``cases_keeping_cycle`` and
``cases_keeping_cycle_full_range``;
``case_results`` holds the cases.
For the shipped walk_forward, ``walk_forward`` holds ``objective_gpdm`` and
``objective_bgpdm``, the paper configuration (:meth:`TrainingConfig.paper`, Wang's
model: first-order dynamics, no floors, whatever ``--config`` is) fitted unbalanced and
balanced at the paper's budget (I=50, L=10), beside Wang's fits (his GPDM code run under Octave on the
same 500 frames of today's bag, first-order dynamics, the same priors, I=50 x 10 SCG
cycles, scored by this project's L: -81,552 GPDM, -143,148 B-GPDM; the paper
configuration's fits with plain L-BFGS-B, before its noise variances were bounded at
the floor: -81,246 and -140,603), and whether each reaches Wang's.

``--config`` picks the model (``_cases.model_config`` describes each): ``default``
(the trainer's, :class:`nao_gpdm.training.TrainingConfig`), ``paper`` (the paper's
B-GPDM, RBF-HT A initialisation, first-order dynamics), ``settling`` (GPDM,
unbalanced, from the PCA of the raw angles: measured to settle on the older shipped
walk with period ratio 0.998, amplitude 0.877), the floors, ``paper_gpdm`` (the
paper's, unbalanced) and the dynamics schedules ``fixed_dynamics``, ``anneal`` and
``floors_anneal`` (:class:`nao_gpdm.gpdm.GPDM`'s ``dynamics_schedule``).
``--quick``: I=5, L=5, two cases, a smoke run. ``--sim``: also the four sim
recordings of ``predict_quality.py --sim`` (``_sim_cases.py``).
Progress goes to stderr. One BLAS thread; no ROS process is started.

Usage: ``python benchmarks/generate.py [--quick] [--config NAME] [--sim]``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

from nao_gpdm.parallel import prefer_one_blas_thread

prefer_one_blas_thread()  # as the trainer runs (before numpy loads BLAS)

sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np  # noqa: E402
from _cases import CONFIGS, Case, bag_case, load_cases, model_config  # noqa: E402

from nao_gpdm.cycle import MIN_AMPLITUDE_RATIO, ROLLOUT_S, judge_cycle, moving_joints  # noqa: E402
from nao_gpdm.metrics import dominant_period  # noqa: E402
from nao_gpdm.parallel import one_blas_thread  # noqa: E402
from nao_gpdm.reporting import format_duration, json_ready  # noqa: E402
from nao_gpdm.training import TrainingConfig, train  # noqa: E402

#: The motion has died once every later period-long window moves less than this
#: fraction of the data's peak-to-peak (mean over the moving joints).
DECAY_FRACTION = 0.1
#: I and L of ``--quick``, and of the paper (the walk_forward objectives).
QUICK_ITERATIONS = (5, 5)
PAPER_ITERATIONS = (50, 10)
#: Issue #11: Wang's fits of the shipped walk_forward (500 x 23, 100 Hz, I=50, L=10)
#: scored by this project's L, and the paper configuration's own fits, both measured on
#: the bag as remade by bags/remake.py (2026-12-22; the issue's numbers are the old bag's).
WANG_OBJECTIVE = {"gpdm": -81_552.0, "bgpdm": -143_148.0}
PROJECT_OBJECTIVE_THEN = {"gpdm": -81_246.0, "bgpdm": -140_603.0}

Progress = Callable[[str], None]


def _stderr(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


def seconds_until_decay(
    rollout_poses: np.ndarray,
    data_poses: np.ndarray,
    rate_hz: float,
    fraction: float = DECAY_FRACTION,
) -> float | None:
    """When the rollout stopped moving, in s from its start; None if it still moves.

    The rollout is cut into windows one data period long (frames; 1 s when the data
    has no period); a window's amplitude is its peak-to-peak over the data's, mean
    over the moving joints. The motion has died at the start of the first window
    from which on every window's amplitude is below ``fraction``; a rollout whose
    last window still moves has not decayed (None). A latent that ran off restores
    to the mean pose and so decays here too, at the time it left.
    """
    data_poses = np.asarray(data_poses, dtype=float)
    rollout_poses = np.asarray(rollout_poses, dtype=float)
    moving = moving_joints(data_poses)
    data_range = np.ptp(data_poses, axis=0)[moving]
    period = dominant_period(data_poses)
    window = int(round(period)) if np.isfinite(period) else int(round(rate_hz))
    window = max(window, 2)
    starts = range(0, len(rollout_poses) - window + 1, window)
    amplitudes = []
    for start in starts:
        part = rollout_poses[start : start + window, moving]
        finite = np.all(np.isfinite(part))
        amplitudes.append(float(np.mean(np.ptp(part, axis=0) / data_range)) if finite else 0.0)
    moves = np.array(amplitudes) >= fraction
    if moves.size == 0 or moves[-1]:
        return None
    still_from = 0 if not moves.any() else int(np.flatnonzero(moves)[-1]) + 1
    return still_from * window / rate_hz


def data_period_of(case: Case) -> tuple[float, str]:
    """The data period (frames) a rollout is compared with, and where it was measured:
    ``"training"`` (the training frames), or ``"recording"`` (training and held-out
    frames together, when the training frames show no period and the held-out frames
    continue them). NaN when neither shows one."""
    poses = case.data.sequences[0]
    period = dominant_period(poses)
    if np.isfinite(period) or not case.test_follows or len(case.test) == 0:
        return period, "training"
    return dominant_period(np.vstack([poses, case.test])), "recording"


def run_case(case: Case, progress: Progress | None = None) -> dict[str, Any]:
    """Fit ``case.data.config``'s model, roll it out for ``ROLLOUT_S``, judge the rollout.

    Returns a JSON-ready dict (NaN as None).
    """
    say = progress or (lambda _message: None)
    data, config = case.data, case.data.config
    say(
        f"{case.name}: fitting {data.n_frames} x {len(data.joint_names)} "
        f"(I={config.n_outer}, L={config.n_inner})"
    )
    start = time.perf_counter()
    # rollouts do not use the stacked correction: no need to fit it
    model = train(data, replace(data.config, correction="none"))
    fit_s = time.perf_counter() - start
    poses = data.sequences[0]
    data_period, period_from = data_period_of(case)
    verdict = judge_cycle(model, poses, data.rate_hz, data_period)
    report, rollout = verdict.report, verdict.poses
    tail = rollout[len(rollout) // 2 :]
    moving = moving_joints(poses)
    per_joint = np.ptp(tail, axis=0)[moving] / np.ptp(poses, axis=0)[moving]
    decay_s = seconds_until_decay(rollout, poses, data.rate_hz)
    objective = model.objective()
    cycle_amplitude = verdict.data_cycle_amplitude
    cycle_amplitude_ratio = verdict.cycle_amplitude_ratio
    keeps_cycle = verdict.keeps_cycle
    keeps_cycle_full_range = keeps_cycle and report["amplitude_ratio"] >= MIN_AMPLITUDE_RATIO
    say(
        f"{case.name}: fitted in {format_duration(fit_s)}; L {objective:.6g}, "
        f"settles {report['settles']}, period ratio {report['period_ratio']:.4g}, "
        f"amplitude ratio {report['amplitude_ratio']:.4g}"
    )
    return json_ready(
        {
            "name": case.name,
            "rate_hz": data.rate_hz,
            "train_frames": data.n_frames,
            "joints": len(data.joint_names),
            "moving_joints": int(moving.sum()),
            "fit_s": round(fit_s, 3),
            "objective": objective,
            "settles": bool(report["settles"]),
            "bounded": bool(report["bounded"]),
            "period_ratio": report["period_ratio"],
            "data_period_frames": data_period,
            "data_period_from": period_from,
            "amplitude_ratio": report["amplitude_ratio"],
            "data_cycle_amplitude": cycle_amplitude,
            "cycle_amplitude_ratio": cycle_amplitude_ratio,
            "amplitude_ratio_min": float(per_joint.min())
            if np.all(np.isfinite(per_joint))
            else None,
            "latent_range_ratio": report["latent_range_ratio"],
            "seconds_until_decay": decay_s,
            "keeps_cycle": keeps_cycle,
            "keeps_cycle_full_range": keeps_cycle_full_range,
        }
    )


def walk_forward_objectives(
    config: TrainingConfig, known: dict[str, float], progress: Progress | None = None
) -> dict:
    """``objective_gpdm`` / ``objective_bgpdm``: ``config`` fitted unbalanced and balanced on
    the shipped walk_forward's first 500 frames, against Wang's (issue #11).

    ``known``: objectives already fitted, by :func:`_config_key` (not fitted again).
    """
    say = progress or (lambda _message: None)
    out: dict[str, Any] = {
        "n_outer": config.n_outer,
        "n_inner": config.n_inner,
        "reference_note": "Wang's code (Octave) and the paper configuration with plain "
        "L-BFGS-B, on today's walk_forward (remade since issue #11's numbers)",
    }
    for key, balanced in (("gpdm", False), ("bgpdm", True)):
        case = bag_case("walk_forward", replace(config, balanced=balanced))
        objective = known.get(_config_key(case))
        if objective is None:
            say(f"walk_forward {key}: fitting {case.data.n_frames} x {len(case.data.joint_names)}")
            objective = train(case.data, replace(case.data.config, correction="none")).objective()
        out[f"objective_{key}"] = objective
        out[f"reference_wang_{key}"] = WANG_OBJECTIVE[key]
        out[f"reference_project_then_{key}"] = PROJECT_OBJECTIVE_THEN[key]
        out[f"reaches_wang_{key}"] = bool(objective <= WANG_OBJECTIVE[key])
    return out


def _config_key(case: Case) -> str:
    """What decides a fit: the case and its configuration."""
    return json.dumps([case.name, case.data.config.to_dict()], sort_keys=True)


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="I=5, L=5, two cases (a smoke run)")
    parser.add_argument(
        "--config", choices=CONFIGS, default="default", help="the model configuration (default)"
    )
    parser.add_argument(
        "--sim",
        action="store_true",
        help="also the sim recordings (predict_quality.py's: the shipped ones, and the Webots "
        "motions recorded through the sim over loopback DDS, cached after the first run)",
    )
    args = parser.parse_args(argv)
    config = model_config(args.config)
    outer, inner = QUICK_ITERATIONS if args.quick else (config.n_outer, config.n_inner)
    config = replace(config, n_outer=outer, n_inner=inner)
    paper_outer, paper_inner = QUICK_ITERATIONS if args.quick else PAPER_ITERATIONS
    start = time.perf_counter()
    with one_blas_thread():
        # Trained on 07_01; predict_quality's test trial 07_02 is not used here.
        cases = [
            replace(case, name="cmu:07_01") if case.name.startswith("cmu:") else case
            for case in load_cases(config, args.quick)
        ]
        if args.sim:
            from _sim_cases import sim_cases

            cases += sim_cases(config, quick=args.quick)
        results = [run_case(case, _stderr) for case in cases]
        known = {_config_key(c): r["objective"] for c, r in zip(cases, results)}
        walk = walk_forward_objectives(
            TrainingConfig.paper(n_outer=paper_outer, n_inner=paper_inner), known, _stderr
        )
    report = {
        "benchmark": "generate",
        "config": args.config,
        "training_config": config.to_dict(),
        "quick": args.quick,
        "rollout_s": ROLLOUT_S,
        "decay_fraction": DECAY_FRACTION,
        "case_results": results,
        "cases": len(results),
        "cases_settling": sum(bool(r["settles"]) for r in results),
        "cases_keeping_cycle": sum(bool(r["keeps_cycle"]) for r in results),
        "cases_keeping_cycle_full_range": sum(bool(r["keeps_cycle_full_range"]) for r in results),
        "walk_forward": walk,
        "wall_s": round(time.perf_counter() - start, 1),
    }
    # The joint list is long and the same as the trainer's default: leave it out.
    report["training_config"].pop("joint_names", None)
    print(json.dumps(json_ready(report), allow_nan=False))


if __name__ == "__main__":
    main()
