"""Fit a 500 x 23 B-GPDM with the paper's settings (I=50, L=10) and time it against LAPACK.

Prints one JSON object. ``lapack_floor_s`` is measured in the same run: one
Cholesky (dpotrf) and one inverse (dpotri) of each kernel matrix of the fitted
size, per objective evaluation, times the evaluations the fit made - the
dense-LAPACK work no exact implementation of METHOD.md §3 can avoid, on one core.
``overhead_ratio = wall_s / lapack_floor_s`` is the goal's measure (<= 1.5); with
``threads`` 2 the two kernel matrices are factored at once, so it can go below 1.

The fit measured is ``GPDM(threads=--threads, objective_tol=--objective-tol,
gradient_tol=--gradient-tol)``; the reference is the full-schedule fit (one
thread, no convergence stop, all I x L), run in the same process, alternating with
the measured fit ``--repeats`` times (each timing the least of its repeats, as the
machine is shared). ``objective_rel_diff`` and ``onestep_rmse_rel_diff`` compare the
two fits; ``evaluations_saved`` is the reference's evaluations less the fit's,
``evaluations_cap`` is I x L (the inner iterations the schedule allows; an
iteration's line search can take more than one evaluation), ``speedup`` the
reference's wall time over the fit's, ``threads_speedup`` the reference's seconds
per evaluation over the fit's. ``evaluation_ms`` times single evaluations at the
reference's fitted state, interleaved and the least of ten blocks each (robust to
what else runs): one thread, two threads (``evaluation_speedup``) and one thread with
two BLAS threads (``blas_threads_speedup``). ``reference_final_relative_change``
(L's change in the last outer iteration over L) and ``reference_final_max_gradient``
(the largest gradient component at the end) are what ``objective_tol`` and
``gradient_tol`` are compared with.

BLAS runs one thread (``OPENBLAS_NUM_THREADS`` overrides; with ``--threads 2`` the
fit holds BLAS at one thread itself): measured here, the fit took 20 s with one
BLAS thread and 71 s with two.

``--bags`` measures the convergence stop on the shipped bags instead
(``bags/walk_forward``, ``lateral_walk``, ``hand_wave``: the first 500 frames, the
one-step RMSE on the next 500, as ``benchmarks/predict_quality.py`` cuts them), with
the trainer's default configuration (``TrainingConfig()``: floors and anneal) and the
paper's (``TrainingConfig.paper()``): for each of ``--tolerances`` the fit's objective,
one-step RMSE, evaluations and wall time against the full-schedule fit, all with
``--threads``.

Usage: python benchmarks/train.py [--outer 50] [--inner 10] [--frames 500] [--threads 2]
           [--objective-tol T] [--gradient-tol G] [--repeats 1]
       python benchmarks/train.py --bags [--tolerances 1e-3,1e-4,1e-5]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from typing import Any

from nao_gpdm.parallel import prefer_one_blas_thread

prefer_one_blas_thread()  # as the trainer runs (before numpy loads BLAS)

import numpy as np  # noqa: E402
from scipy.linalg import lapack  # noqa: E402

from nao_gpdm.baselines import LastPoseBaseline, evaluate_onestep  # noqa: E402
from nao_gpdm.gpdm import GPDM  # noqa: E402
from nao_gpdm.joints import DEFAULT_JOINT_NAMES  # noqa: E402
from nao_gpdm.synth import synthesize  # noqa: E402


def lapack_seconds_per_evaluation(model: GPDM, repeats: int = 30) -> float:
    matrices = [
        np.asfortranarray(model.reconstruction_kernel_.gram(model.latent_).K),
        np.asfortranarray(model.dynamics_kernel_.gram(model.posterior_.dynamics_inputs).K),
    ]
    best = np.inf
    for _ in range(3):  # best of three blocks: the floor, not the noise of a shared machine
        start = time.perf_counter()
        for _ in range(repeats):
            for K in matrices:
                L, _ = lapack.dpotrf(K, lower=1, clean=0)
                lapack.dpotri(L, lower=1, overwrite_c=1)
        best = min(best, (time.perf_counter() - start) / repeats)
    return best


def evaluation_seconds(
    model: GPDM, blocks: int = 10, calls: int = 10
) -> tuple[dict[str, float], float]:
    """Seconds per objective evaluation at the fitted state, three ways, interleaved block
    by block (the least block of each): the two terms in one thread (``threads_1``), in
    two (``threads_2``, what ``GPDM(threads=2)`` does), and in one thread with two BLAS
    threads (``blas_2_threads``, the threadpoolctl alternative); and the largest
    absolute gradient component there (what ``gradient_tol`` is compared with)."""
    from concurrent.futures import ThreadPoolExecutor

    from threadpoolctl import threadpool_limits

    objective, vector = model.fitted_objective()
    max_gradient = float(np.max(np.abs(objective(vector)[1])))
    best = {"threads_1": np.inf, "threads_2": np.inf, "blas_2_threads": np.inf}
    with ThreadPoolExecutor(1) as executor:
        for _ in range(blocks):
            for name in best:
                objective.executor = executor if name == "threads_2" else None
                with threadpool_limits(2 if name == "blas_2_threads" else 1, user_api="blas"):
                    start = time.perf_counter()
                    for _ in range(calls):
                        objective(vector)
                    best[name] = min(best[name], (time.perf_counter() - start) / calls)
    return best, max_gradient


def _timed_fit(model: GPDM, train: Any) -> tuple[GPDM, float]:
    start = time.perf_counter()
    model.fit(train)
    return model, time.perf_counter() - start


def _relative(value: float, reference: float) -> float:
    return abs(value - reference) / max(abs(reference), 1e-300)


def synthetic_walk(args: argparse.Namespace) -> dict[str, Any]:
    """The paper's fit: the measured configuration against the full-schedule one."""
    poses = synthesize("walk_forward", n_frames=2 * args.frames, seed=0).select(DEFAULT_JOINT_NAMES)
    train, test = poses[: args.frames], poses[args.frames :]
    settings = dict(reduction="rbf_ht_a", n_outer=args.outer, n_inner=args.inner)
    walls: dict[str, float] = {"fit": np.inf, "reference": np.inf}
    fit_s: dict[str, float] = {"fit": np.inf, "reference": np.inf}
    models: dict[str, GPDM] = {}
    for _ in range(args.repeats):  # alternating, so both see the same machine
        for name, extra in (
            ("reference", {"threads": 1}),
            (
                "fit",
                dict(
                    threads=args.threads,
                    objective_tol=args.objective_tol,
                    gradient_tol=args.gradient_tol,
                ),
            ),
        ):
            model, wall = _timed_fit(GPDM(**settings, **extra), train)
            walls[name] = min(walls[name], wall)
            fit_s[name] = min(fit_s[name], model.fit_time_s_)
            if name in models:  # every repeat is the same fit, to the bit
                assert np.array_equal(models[name].latent_, model.latent_)
            models[name] = model
    model, reference = models["fit"], models["reference"]
    per_evaluation = lapack_seconds_per_evaluation(model)
    evaluation, max_gradient = evaluation_seconds(reference)
    history = reference.objective_history_
    floor = per_evaluation * model.n_evaluations_
    reference_floor = per_evaluation * reference.n_evaluations_
    wall = walls["fit"]
    objective = float(model.objective_history_[-1])
    reference_objective = float(reference.objective_history_[-1])
    onestep = evaluate_onestep(model.predict_next, test)
    reference_onestep = evaluate_onestep(reference.predict_next, test)
    return {
        "benchmark": "train",
        "frames": args.frames,
        "joints": train.shape[1],
        "outer": args.outer,
        "inner": args.inner,
        "wall_s": round(wall, 3),
        "fit_s": round(fit_s["fit"], 3),
        "reduction_s": round(wall - fit_s["fit"], 3),
        "evaluations": model.n_evaluations_,
        "s_per_eval": round(fit_s["fit"] / max(model.n_evaluations_, 1), 5),
        "objective": objective,
        "onestep_rmse": onestep,
        "baseline_last_pose_rmse": evaluate_onestep(
            LastPoseBaseline().fit(train).predict_next, test
        ),
        "lapack_floor_s": round(floor, 3),
        "overhead_ratio": round(wall / floor, 3),
        "fit_overhead_ratio": round(fit_s["fit"] / floor, 3),
        "threads": args.threads,
        "objective_tol": args.objective_tol,
        "gradient_tol": args.gradient_tol,
        "converged": bool(model.converged_),
        "outer_iterations": len(model.objective_history_),
        "evaluations_cap": args.outer * args.inner,
        "evaluations_saved": reference.n_evaluations_ - model.n_evaluations_,
        "objective_rel_diff": _relative(objective, reference_objective),
        "onestep_rmse_rel_diff": _relative(onestep, reference_onestep),
        "speedup": round(walls["reference"] / wall, 3),
        "threads_speedup": round(
            (fit_s["reference"] / reference.n_evaluations_) / (fit_s["fit"] / model.n_evaluations_),
            3,
        ),
        "evaluation_ms": {name: round(t * 1e3, 3) for name, t in evaluation.items()},
        "evaluation_speedup": round(evaluation["threads_1"] / evaluation["threads_2"], 3),
        "blas_threads_speedup": round(evaluation["threads_1"] / evaluation["blas_2_threads"], 3),
        "lapack_floor_ms_per_eval": round(per_evaluation * 1e3, 3),
        "reference_final_relative_change": _relative(float(history[-2]), float(history[-1]))
        if len(history) > 1
        else None,
        "reference_final_max_gradient": max_gradient,
        "reference": {
            "wall_s": round(walls["reference"], 3),
            "fit_s": round(fit_s["reference"], 3),
            "evaluations": reference.n_evaluations_,
            "objective": reference_objective,
            "onestep_rmse": reference_onestep,
            "lapack_floor_s": round(reference_floor, 3),
            "overhead_ratio": round(walls["reference"] / reference_floor, 3),
        },
        "repeats": args.repeats,
        "cpus": os.cpu_count(),
        "blas_threads": os.environ.get("OPENBLAS_NUM_THREADS"),
        "python": platform.python_version(),
        "numpy": np.__version__,
    }


def shipped_bags(args: argparse.Namespace) -> dict[str, Any]:
    """The convergence stop's tolerances on the shipped bags, two configurations."""
    from _cases import BAG_NAMES, bag_case  # benchmarks/ is on the path when run as a script

    from nao_gpdm.training import TrainingConfig

    tolerances = [float(t) for t in args.tolerances.split(",")]
    runs = []
    # one start each: the stop measured is that of one fit
    paper = TrainingConfig.paper(n_restarts=0)
    for config_name, config in (("default", TrainingConfig()), ("paper", paper)):
        for bag in BAG_NAMES:
            case = bag_case(bag, config)
            sequences, names = case.data.sequences, case.data.joint_names
            reference = None
            for tol in [None, *tolerances]:
                model = config.make_model().set_params(threads=args.threads, objective_tol=tol)
                start = time.perf_counter()
                model.fit(sequences, names)
                wall = time.perf_counter() - start
                # the held-out frames in the model's joints, as the trainer keeps them
                onestep = evaluate_onestep(model.predict_next, case.test)
                run = {
                    "config": config_name,
                    "bag": bag,
                    "objective_tol": tol,
                    "wall_s": round(wall, 3),
                    "evaluations": model.n_evaluations_,
                    "outer_iterations": len(model.objective_history_),
                    "converged": bool(model.converged_),
                    "objective": float(model.objective_history_[-1]),
                    "onestep_rmse": onestep,
                }
                if reference is None:
                    reference = run
                else:
                    run["objective_rel_diff"] = _relative(run["objective"], reference["objective"])
                    run["onestep_rmse_rel_diff"] = _relative(onestep, reference["onestep_rmse"])
                    run["evaluations_saved"] = reference["evaluations"] - run["evaluations"]
                    run["time_saved"] = round(1.0 - wall / reference["wall_s"], 3)
                runs.append(run)
                print(json.dumps(run), flush=True, file=__import__("sys").stderr)
    summary = {}
    for tol in tolerances:
        chosen = [r for r in runs if r["objective_tol"] == tol]
        summary[str(tol)] = {
            "max_objective_rel_diff": max(r["objective_rel_diff"] for r in chosen),
            "max_onestep_rmse_rel_diff": max(r["onestep_rmse_rel_diff"] for r in chosen),
            "evaluations_saved": sum(r["evaluations_saved"] for r in chosen),
            "mean_time_saved": round(float(np.mean([r["time_saved"] for r in chosen])), 3),
            "converged": sum(r["converged"] for r in chosen),
            "fits": len(chosen),
        }
    return {"benchmark": "train_bags", "threads": args.threads, "runs": runs, "summary": summary}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--outer", type=int, default=50)
    parser.add_argument("--inner", type=int, default=10)
    parser.add_argument("--frames", type=int, default=500)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--objective-tol", type=float, default=None)
    parser.add_argument("--gradient-tol", type=float, default=None)
    parser.add_argument("--repeats", type=int, default=1)
    parser.add_argument("--bags", action="store_true")
    parser.add_argument("--tolerances", default="1e-3,1e-4,1e-5")
    args = parser.parse_args()
    print(json.dumps(shipped_bags(args) if args.bags else synthetic_walk(args)))


if __name__ == "__main__":
    main()
