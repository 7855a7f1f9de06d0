"""How the fit scales with the frames: exact against sparse GPDM (issue #14 item 4).

Prints one JSON object. ``runs``: one ``{frames, approximation, wall_s, peak_mb,
onestep_rmse, tenstep_rmse, ...}`` per fit, for N = 500, 1,000, 2,000, 4,000, 8,000
and 16,000 training frames of the synthetic walk (``nao_gpdm.synth``, ``walk_forward``,
the 23 default joints), split into ``--sequences`` sequences of N / S frames, each
with its own seed (``--train-seed``, default 0, then 1, ...: another gait variation
each, as several recordings would be; another ``--train-seed`` is another draw).
Each sequence is the first N / S frames of one recording of :data:`RECORDING_FRAMES`
/ S frames, so the training sets are nested (N = 1,000 holds N = 500's frames):
``synthesize`` with another length draws another motion (the strides, pauses and
jerks are drawn for the length), so without the prefixes every N was trained on a
new draw and the RMSE from one N to the next mixed the frames with the draw.

The held-out frames are ``--test-sequences`` more sequences (seeds 1000, 1001, ...,
``--test-frames`` frames each), the same for every N; ``onestep_rmse`` and
``tenstep_rmse`` are :func:`nao_gpdm.baselines.evaluate_kstep` (pooled over them) of
:meth:`GPDM.predict_ahead <nao_gpdm.gpdm.GPDM.predict_ahead>` with the filter's scipy
reference solver for *both* approximations, so that the sparse-to-exact comparison is
one of the fits, not of the solvers; the Newton solver (the predictor's path, for
both) is ``onestep_rmse_newton`` / ``tenstep_rmse_newton``. Why both: the first run scored
one held-out sequence, exact by Newton and sparse by the reference, and at N = 500
its whole "+47.5 %" gap was the solvers' (the exact fit scored by the reference came
within 5 % of the sparse one), all of it in 30 frames around one balance jerk where
the two solvers settle in different optima; with one sequence, a few frames decide
the RMSE.

Every fit is ``GPDM(reduction="pca", n_outer=50, n_inner=10, threads=--threads)``
(the paper's I and L; PCA because the kernel PCA of the default reduction is itself
N x N), with ``approximation="sparse", inducing_points=--inducing-points`` for the
sparse runs (``inducing_used``: the frames each GP ended with, fewer than M only
where the kernel's rank is lower). Each fit runs in a fresh process (spawned), so
that ``peak_mb`` is its own: the process's peak resident set
(``resource.getrusage(RUSAGE_SELF).ru_maxrss``, LAPACK workspaces included) after the
fit, of which ``baseline_mb`` (the same in a process that only imports and
synthesises the data) is not the fit's. ``wall_s`` is the whole ``fit`` (reduction
included), untraced (``tracemalloc`` would add ~25 % to a sparse evaluation).

Exact fits run while one stays under ``--exact-limit-s`` (600 s): the next N's time is
predicted as the last exact wall time times (N / N_last)^3, the cost of its dense
Cholesky factorisations, and the fit is skipped (``{"skipped": reason}``) when the
prediction is over the limit. Sparse fits run at every N. ``cost_exponent_exact`` and
``cost_exponent_sparse`` are the least-squares slopes of log wall_s against log N
over the runs made. ``tenstep_rmse_rel_diff`` compares the sparse with the exact
10-step RMSE at each N where both ran (the goal: within 5 % at 1,000 and 2,000).

``--quick``: N = 500 and 1,000 with 2 outer iterations (for the tests: the keys, not
the numbers).

Usage: python benchmarks/scale.py [--quick] [--frames 500,1000,...] [--threads 2]
           [--inducing-points 100] [--exact-limit-s 600] [--test-sequences 4]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from typing import Any

from nao_gpdm.parallel import prefer_one_blas_thread

prefer_one_blas_thread()  # as the trainer runs (before numpy loads BLAS)

import numpy as np  # noqa: E402

from nao_gpdm.baselines import LastPoseBaseline, evaluate_kstep  # noqa: E402
from nao_gpdm.gpdm import GPDM  # noqa: E402
from nao_gpdm.joints import DEFAULT_JOINT_NAMES  # noqa: E402
from nao_gpdm.synth import synthesize  # noqa: E402

FRAMES = (500, 1000, 2000, 4000, 8000, 16000)
QUICK_FRAMES = (500, 1000)
#: The training sequences are prefixes of recordings of this many frames in all.
RECORDING_FRAMES = FRAMES[-1]
TEST_SEED = 1000
#: The exact fit's cost grows as the cube of the frames (its Cholesky factorisations).
EXACT_EXPONENT = 3.0


def walk(n_frames: int, n_sequences: int, first_seed: int = 0) -> list[np.ndarray]:
    """``n_sequences`` sequences of the synthetic walk, ``n_frames`` frames in all: the
    first frames of each seed's recording (seeds ``first_seed``, ``first_seed + 1``,
    ...; nested in ``n_frames``)."""
    sizes = [n_frames // n_sequences] * n_sequences
    sizes[-1] += n_frames - sum(sizes)
    recorded = max(max(sizes), -(-RECORDING_FRAMES // n_sequences))
    return [
        synthesize("walk_forward", n_frames=recorded, seed=seed).select(DEFAULT_JOINT_NAMES)[:size]
        for seed, size in enumerate(sizes, start=first_seed)
    ]


def held_out(n_frames: int, n_sequences: int) -> list[np.ndarray]:
    return [
        synthesize("walk_forward", n_frames=n_frames, seed=TEST_SEED + i).select(
            DEFAULT_JOINT_NAMES
        )
        for i in range(n_sequences)
    ]


def _peak_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # KiB on Linux


def _child(n_frames: int, approximation: str | None, options: dict[str, Any]) -> dict[str, Any]:
    """In a fresh process: the data, and (unless ``approximation`` is None) one fit."""
    train = walk(n_frames, options["sequences"], options["train_seed"])
    test = held_out(options["test_frames"], options["test_sequences"])
    if approximation is None:
        return {"baseline_mb": round(_peak_mb(), 1)}
    return fit_once(train, test, approximation, argparse.Namespace(**options))


def in_child(n_frames: int, approximation: str | None, args: argparse.Namespace) -> dict[str, Any]:
    with ProcessPoolExecutor(1, mp_context=get_context("spawn")) as pool:
        return pool.submit(_child, n_frames, approximation, vars(args)).result()


def fit_once(
    train: list[np.ndarray], test: list[np.ndarray], approximation: str, args: argparse.Namespace
) -> dict[str, Any]:
    """One fit, timed, and its held-out 1- and 10-step RMSE (the scipy reference solver;
    the exact model's Newton solver too)."""
    model = GPDM(
        reduction="pca",
        n_outer=args.outer,
        n_inner=args.inner,
        threads=args.threads,
        approximation=approximation,
        inducing_points=args.inducing_points,
    )
    start = time.perf_counter()
    model.fit(train)
    wall = time.perf_counter() - start
    peak = _peak_mb()
    start = time.perf_counter()
    run: dict[str, Any] = {
        "frames": int(sum(len(s) for s in train)),
        "approximation": approximation,
        "wall_s": round(wall, 3),
        "peak_mb": round(peak, 1),
    }
    solvers = {"": "scipy", "_newton": "newton"}
    for suffix, solver in solvers.items():
        for name, k in (("onestep_rmse", 1), ("tenstep_rmse", 10)):
            run[name + suffix] = evaluate_kstep(
                lambda p, k, solver=solver: model.predict_ahead(p, k, solver=solver), test, k
            )
    posterior = model.posterior_
    if posterior.reconstruction_inducing is not None and posterior.dynamics_inducing is not None:
        run["inducing_used"] = [
            len(posterior.reconstruction_inducing),
            len(posterior.dynamics_inducing),
        ]
    run.update(
        {
            "fit_s": round(model.fit_time_s_, 3),
            "evaluations": model.n_evaluations_,
            "s_per_eval": round(model.fit_time_s_ / max(model.n_evaluations_, 1), 5),
            "objective": float(model.objective_history_[-1]),
            "predict_s": round(time.perf_counter() - start, 3),
        }
    )
    return run


def exponent(runs: list[dict[str, Any]]) -> float | None:
    """Least-squares slope of log wall_s on log frames (None with fewer than two runs)."""
    done = [r for r in runs if "wall_s" in r]
    if len(done) < 2:
        return None
    slope = np.polyfit(np.log([r["frames"] for r in done]), np.log([r["wall_s"] for r in done]), 1)
    return round(float(slope[0]), 3)


def main(argv: list[str] | None = None) -> dict[str, Any]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="N = 500, 1000, 2 outer iterations")
    parser.add_argument("--frames", default=None, help="comma-separated N (default: 500..16000)")
    parser.add_argument("--sequences", type=int, default=4)
    parser.add_argument(
        "--train-seed", type=int, default=0, help="the first training sequence's seed"
    )
    parser.add_argument("--test-frames", type=int, default=300)
    parser.add_argument("--test-sequences", type=int, default=4)
    parser.add_argument("--outer", type=int, default=None, help="I (default 50; --quick 2)")
    parser.add_argument("--inner", type=int, default=10)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--inducing-points", type=int, default=100)
    parser.add_argument("--exact-limit-s", type=float, default=600.0)
    args = parser.parse_args(argv)
    if args.outer is None:
        args.outer = 2 if args.quick else 50
    if args.frames:
        frames = [int(n) for n in args.frames.split(",")]
    else:
        frames = list(QUICK_FRAMES if args.quick else FRAMES)
    test = held_out(args.test_frames, args.test_sequences)
    baseline = in_child(frames[-1], None, args)["baseline_mb"]
    runs: list[dict[str, Any]] = []
    last_exact: tuple[int, float] | None = None
    for n in frames:
        predicted = None
        if last_exact is not None:
            predicted = last_exact[1] * (n / last_exact[0]) ** EXACT_EXPONENT
        if predicted is not None and predicted > args.exact_limit_s:
            run: dict[str, Any] = {
                "frames": n,
                "approximation": "exact",
                "skipped": f"predicted {predicted:.0f} s > {args.exact_limit_s:g} s "
                f"({last_exact[1]:.1f} s at {last_exact[0]} frames times "
                f"({n}/{last_exact[0]})^{EXACT_EXPONENT:g})"
                if last_exact
                else "",
            }
        else:
            run = in_child(n, "exact", args)
            last_exact = (n, run["wall_s"])
        runs.append(run)
        print(json.dumps(run), file=sys.stderr, flush=True)
        runs.append(in_child(n, "sparse", args))
        print(json.dumps(runs[-1]), file=sys.stderr, flush=True)
    by_key = {(r["frames"], r["approximation"]): r for r in runs if "wall_s" in r}
    for (n, approximation), run in by_key.items():
        exact = by_key.get((n, "exact"))
        if approximation == "sparse" and exact is not None:
            run["tenstep_rmse_rel_diff"] = round(
                run["tenstep_rmse"] / exact["tenstep_rmse"] - 1.0, 4
            )
            run["onestep_rmse_rel_diff"] = round(
                run["onestep_rmse"] / exact["onestep_rmse"] - 1.0, 4
            )
    train_last = walk(frames[-1], args.sequences, args.train_seed)
    return {
        "benchmark": "scale",
        "runs": runs,
        "cost_exponent_exact": exponent([r for r in runs if r["approximation"] == "exact"]),
        "cost_exponent_sparse": exponent([r for r in runs if r["approximation"] == "sparse"]),
        "baseline_last_pose": {
            "onestep_rmse": evaluate_kstep(
                lambda p, k: LastPoseBaseline().fit(train_last).predict_ahead(p, k), test, 1
            ),
            "tenstep_rmse": evaluate_kstep(
                lambda p, k: LastPoseBaseline().fit(train_last).predict_ahead(p, k), test, 10
            ),
        },
        "inducing_points": args.inducing_points,
        "sequences": args.sequences,
        "train_seed": args.train_seed,
        "test_frames": args.test_frames,
        "test_sequences": args.test_sequences,
        "solver": "scipy for onestep_rmse/tenstep_rmse; the exact runs' *_newton: newton",
        "outer": args.outer,
        "inner": args.inner,
        "threads": args.threads,
        "exact_limit_s": args.exact_limit_s,
        "peak_mb_by": "ru_maxrss of the fit's own process",
        "baseline_mb": baseline,
        "reduction": "pca",
        "cpus": os.cpu_count(),
        "blas_threads": os.environ.get("OPENBLAS_NUM_THREADS"),
        "python": platform.python_version(),
        "numpy": np.__version__,
    }


if __name__ == "__main__":
    print(json.dumps(main()))
