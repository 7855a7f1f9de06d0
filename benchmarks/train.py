"""Fit a 500 x 23 B-GPDM with the paper's settings (I=50, L=10) and time it against LAPACK.

Prints one JSON object. ``lapack_floor_s`` is measured in the same run: one
Cholesky (dpotrf) and one inverse (dpotri) of each kernel matrix of the fitted
size, per objective evaluation, times the evaluations the fit made - the
dense-LAPACK work no exact implementation of METHOD.md §3 can avoid.
``overhead_ratio = wall_s / lapack_floor_s`` is the goal's measure (<= 1.5).

BLAS runs one thread (``OPENBLAS_NUM_THREADS`` overrides): measured here, the fit
took 20 s with one and 71 s with two.

Usage: python benchmarks/train.py [--outer 50] [--inner 10] [--frames 500]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--outer", type=int, default=50)
    parser.add_argument("--inner", type=int, default=10)
    parser.add_argument("--frames", type=int, default=500)
    args = parser.parse_args()

    poses = synthesize("walk_forward", n_frames=2 * args.frames, seed=0).select(DEFAULT_JOINT_NAMES)
    train, test = poses[: args.frames], poses[args.frames :]
    start = time.perf_counter()
    model = GPDM(reduction="rbf_ht_a", n_outer=args.outer, n_inner=args.inner).fit(train)
    wall = time.perf_counter() - start
    floor = lapack_seconds_per_evaluation(model) * model.n_evaluations_
    print(
        json.dumps(
            {
                "benchmark": "train",
                "frames": args.frames,
                "joints": train.shape[1],
                "outer": args.outer,
                "inner": args.inner,
                "wall_s": round(wall, 3),
                "fit_s": round(model.fit_time_s_, 3),
                "reduction_s": round(wall - model.fit_time_s_, 3),
                "evaluations": model.n_evaluations_,
                "s_per_eval": round(model.fit_time_s_ / max(model.n_evaluations_, 1), 5),
                "objective": float(model.objective_history_[-1]),
                "onestep_rmse": evaluate_onestep(model.predict_next, test),
                "baseline_last_pose_rmse": evaluate_onestep(
                    LastPoseBaseline().fit(train).predict_next, test
                ),
                "lapack_floor_s": round(floor, 3),
                "overhead_ratio": round(wall / floor, 3),
                "fit_overhead_ratio": round(model.fit_time_s_ / floor, 3),
                "cpus": os.cpu_count(),
                "blas_threads": os.environ.get("OPENBLAS_NUM_THREADS"),
                "python": platform.python_version(),
                "numpy": np.__version__,
            }
        )
    )


if __name__ == "__main__":
    main()
