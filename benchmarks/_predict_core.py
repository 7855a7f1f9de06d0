"""Per-message compute time of the predictor core: the fast filter against the scipy reference.

The core is what the predictor node does per JointState once the message is mapped
to a pose: :meth:`LatentFilter.step` (latent inference with the previous latent as
prior, next latent and its variance, the restored next pose and its variance, and
the ``horizon`` poses ahead, through the model's stacked correction). The model is
the trainer's default (:func:`walk_model`: a 500-frame, 23-joint, 3-D, second-order
B-GPDM of the synthetic walk with its stacked correction); the messages are the 500 held-out frames that follow, cycled (the
filter is reset at each wrap, so the first-frame search without a prior is in the
sample, as after a pause on the robot). ``measure_core`` returns one dict:

- ``core_p50_ms``, ``core_p99_ms``, ``core_max_ms``, ``core_mean_ms``: wall-clock
  ``perf_counter`` per ``step``; ``core_cpu_*``: the thread's CPU time, which leaves
  out the time other processes on a shared machine took from it;
- ``max_core_rate_hz``: 1 / mean wall time;
- ``core_at_rate_p50_ms`` ... ``core_at_rate_mean_ms``: the same steps with the
  messages due every ``1 / at_rate_hz`` s (100 Hz, ``n_at_rate`` of them) and the
  thread idle in between, as the node sees a stream; ``core_at_rate_over_core_p50``
  their p50 over the back-to-back p50. Measured here, a step that takes 0.7 ms back
  to back takes 1.5-1.8 ms 10 ms after the last: what ran on the core meanwhile
  (this is a shared virtual machine) took its caches, and touching the model's
  arrays first gets back a third of it, the rest being code (the interpreter's and
  numpy's); a sleep of 1 ms already costs 0.3 ms. It is what the end-to-end latency
  at 100 Hz pays, and why it is lower at 250-900 Hz;
- ``reference_p50_ms`` / ``reference_p99_ms``: the scipy reference
  (:meth:`GPDM.infer_latent` + the GPDM's prediction methods, ``solver="scipy"``) on
  the first ``n_reference`` of the same messages, in the same run (``reference_cpu_*``
  in thread CPU time); ``speedup_vs_reference``: reference p50 / core p50, and
  ``speedup_vs_reference_cpu`` the same in CPU time;
- ``fallbacks``: frames the Newton solver handed to scipy; ``exact_evaluations``:
  evaluations that needed all eigen-directions;
- ``max_latent_diff`` / ``max_horizon_diff_rad``: fast vs reference on those frames;
- ``onestep_rmse`` / ``last_pose_rmse``: the filter's next pose against the frame
  that followed, and repeating the last pose;
- ``inference_p50_ms`` / ``inference_p99_ms``: the latent inference alone (a
  second pass), and ``prediction_p50_ms`` the rest (next state, poses, horizon);
- ``evaluations_mean`` / ``evaluations_p99``: objective evaluations per message;
- the fit's settings (``outer`` I = 10 by default to keep the run short: the core's
  cost depends on the model's size, not on how long it was fitted), the load
  average before and after, and the BLAS thread count.

Usage: ``python benchmarks/_predict_core.py [--messages 2000] [--reference 150]``
prints one JSON object. Like the nodes, it runs with one BLAS thread unless the
environment sets ``OPENBLAS_NUM_THREADS`` (measured: the core is the same with two,
the scipy reference slower).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

from nao_gpdm.parallel import prefer_one_blas_thread

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
os.environ.setdefault("ROS_DOMAIN_ID", "73")
# As the nodes and the command line: one BLAS thread unless the environment says
# otherwise (no effect when numpy was imported before this module).
prefer_one_blas_thread()

import numpy as np  # noqa: E402

from nao_gpdm.correction import fit_correction  # noqa: E402
from nao_gpdm.gpdm import GPDM  # noqa: E402
from nao_gpdm.joints import DEFAULT_JOINT_NAMES  # noqa: E402
from nao_gpdm.online import LatentFilter  # noqa: E402
from nao_gpdm.parallel import blas_threads  # noqa: E402
from nao_gpdm.synth import synthesize  # noqa: E402
from nao_gpdm.training import CORRECTION_FOLDS, TrainingConfig  # noqa: E402

GOAL_P99_MS = 0.5  # issue #14 item 2


def _time_steps(filt: LatentFilter, messages: np.ndarray, wrap: int):
    """Wall and thread-CPU ms of each ``step``, the steps, and the solver's evaluations."""
    wall = np.empty(len(messages))
    cpu = np.empty(len(messages))
    evaluations = np.empty(len(messages), dtype=int)
    steps = []
    for i, pose in enumerate(messages):
        if i % wrap == 0:
            filt.reset()
        w0, c0 = time.perf_counter_ns(), time.thread_time_ns()
        step = filt.step(pose)
        c1, w1 = time.thread_time_ns(), time.perf_counter_ns()
        wall[i], cpu[i] = (w1 - w0) / 1e6, (c1 - c0) / 1e6
        evaluations[i] = filt.iterations_
        steps.append(step)
    return wall, cpu, steps, evaluations


def _time_steps_at_rate(filt: LatentFilter, messages: np.ndarray, rate_hz: float) -> np.ndarray:
    """Wall ms of each ``step`` with the messages due every ``1 / rate_hz`` s, the thread
    idle in between, as the node sees a stream (the first 5 left out: the pass's start)."""
    period = 1.0 / rate_hz
    wall = np.empty(len(messages))
    filt.reset()
    due = time.perf_counter()
    for i, pose in enumerate(messages):
        due += period
        time.sleep(max(due - time.perf_counter(), 0.0))
        w0 = time.perf_counter_ns()
        filt.step(pose)
        wall[i] = (time.perf_counter_ns() - w0) / 1e6
    return wall[5:]


def _percentiles(prefix: str, values: np.ndarray) -> dict[str, float]:
    return {
        f"{prefix}_p50_ms": round(float(np.percentile(values, 50)), 4),
        f"{prefix}_p90_ms": round(float(np.percentile(values, 90)), 4),
        f"{prefix}_p99_ms": round(float(np.percentile(values, 99)), 4),
        f"{prefix}_max_ms": round(float(values.max()), 4),
        f"{prefix}_mean_ms": round(float(values.mean()), 4),
    }


def walk_poses(n_frames: int = 500, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """The benchmark's data: ``n_frames`` of the synthetic walk to train on (23 default
    joints, 100 Hz) and the ``n_frames`` that follow, held out."""
    poses = synthesize("walk_forward", n_frames=2 * n_frames, seed=seed).select(DEFAULT_JOINT_NAMES)
    return poses[:n_frames], poses[n_frames:]


def walk_model(
    n_frames: int = 500, outer: int = 10, inner: int = 10, seed: int = 0, correction: bool = True
) -> GPDM:
    """The benchmark's model: the trainer's default (:class:`TrainingConfig`: the
    second-order B-GPDM with the product's floors and anneal and, with ``correction``,
    its stacked correction from blocked folds, as :func:`nao_gpdm.training.train` fits
    it) on :func:`walk_poses`' training frames, the kind of model the predictor node
    serves."""
    train, _ = walk_poses(n_frames, seed)
    config = TrainingConfig(n_outer=outer, n_inner=inner, seed=seed)
    model = config.make_model().fit(train, DEFAULT_JOINT_NAMES)
    if correction:
        model.correction_ = fit_correction(
            [train], config.make_model, DEFAULT_JOINT_NAMES, n_folds=CORRECTION_FOLDS
        )
    return model


def measure_core(
    n_frames: int = 500,
    n_messages: int = 2000,
    n_reference: int = 150,
    outer: int = 10,
    inner: int = 10,
    horizon: int = 10,
    seed: int = 0,
    model: GPDM | None = None,
    at_rate_hz: float = 100.0,
    n_at_rate: int = 300,
) -> dict:
    """Fit (unless ``model`` is given: :func:`walk_model` with the same ``n_frames``
    and ``seed``, e.g. to share it with an end-to-end run) and time the core; see the
    module docstring."""
    load_before = os.getloadavg()
    train, test = walk_poses(n_frames, seed)
    fit_s = None
    if model is None:
        start = time.perf_counter()
        model = walk_model(n_frames, outer, inner, seed)
        fit_s = time.perf_counter() - start
    messages = test[np.arange(n_messages) % len(test)]

    # Filters as the node builds them (GPDM.latent_filter: the model's correction, one
    # shared FastPosterior).
    fast = model.latent_filter(horizon=horizon)
    _time_steps(fast, test[:50], len(test))  # warm-up: caches, lazy imports
    fast.fallbacks_ = 0
    fast.fast_.exact_evaluations = 0
    wall, cpu, steps, evaluations = _time_steps(fast, messages, len(test))
    exact_evaluations = int(fast.fast_.exact_evaluations)

    # Where the time goes: a second pass with the inference timed on its own.
    infer_ms: list[float] = []
    timed = model.latent_filter(horizon=horizon)
    inner_infer = timed._infer

    def timed_infer(*args):
        start = time.perf_counter_ns()
        result = inner_infer(*args)
        infer_ms.append((time.perf_counter_ns() - start) / 1e6)
        return result

    timed._infer = timed_infer
    split_wall, _, _, _ = _time_steps(timed, messages[: min(n_messages, 1000)], len(test))
    infer = np.array(infer_ms)

    # What the node computes when nobody subscribes to the trajectory: next state only.
    next_only = model.latent_filter(horizon=1)
    _time_steps(next_only, test[:50], len(test))
    next_wall, _, _, _ = _time_steps(next_only, messages, len(test))

    # The same steps at a stream's pace: idle between messages, the caches go cold.
    at_rate = _time_steps_at_rate(fast, messages[: n_at_rate + 5], at_rate_hz)

    reference = model.latent_filter(horizon=horizon, solver="scipy")
    n_reference = min(n_reference, n_messages)
    ref_wall, ref_cpu, ref_steps, _ = _time_steps(reference, messages[:n_reference], len(test))

    latent_diff = max(float(np.abs(a.latent - b.latent).max()) for a, b in zip(steps, ref_steps))
    horizon_diff = max(float(np.abs(a.horizon - b.horizon).max()) for a, b in zip(steps, ref_steps))
    # one-step prediction over the first pass (no reset inside it)
    n_pass = min(len(test), n_messages)
    predicted = np.array([s.next_pose for s in steps[: n_pass - 1]])
    onestep = float(np.sqrt(np.mean((predicted - test[1:n_pass]) ** 2)))
    last_pose = float(np.sqrt(np.mean((test[: n_pass - 1] - test[1:n_pass]) ** 2)))

    core_p50 = float(np.percentile(wall, 50))
    result = {
        "benchmark": "predict_core",
        "frames": n_frames,
        "joints": int(train.shape[1]),
        "latent_dim": int(model.n_components),
        "outer": int(model.n_outer),
        "inner": int(model.n_inner),
        "note": "model fitted with a modest I to keep the run short; the core's cost "
        "depends on the model's size (frames, joints, latent dim), not on I",
        "fit_s": None if fit_s is None else round(fit_s, 2),
        "horizon": horizon,
        "messages": n_messages,
        "resets": int(np.ceil(n_messages / len(test))),
        **_percentiles("core", wall),
        **_percentiles("core_cpu", cpu),
        "max_core_rate_hz": round(1e3 / float(wall.mean()), 1),
        "at_rate_hz": at_rate_hz,
        **_percentiles("core_at_rate", at_rate),
        "core_at_rate_over_core_p50": round(float(np.percentile(at_rate, 50)) / core_p50, 2),
        **_percentiles("core_next_only", next_wall),
        "inference_p50_ms": round(float(np.percentile(infer, 50)), 4),
        "inference_p99_ms": round(float(np.percentile(infer, 99)), 4),
        "prediction_p50_ms": round(float(np.percentile(split_wall - infer, 50)), 4),
        "evaluations_mean": round(float(evaluations.mean()), 2),
        "evaluations_p99": int(np.percentile(evaluations, 99)),
        "fallbacks": int(fast.fallbacks_),
        "exact_evaluations": exact_evaluations,
        "eig_rank": fast.fast_.eig_rank,
        "hess_rank": fast.fast_.hess_rank,
        "dynamics_order": int(model.dynamics_order),
        "correction": model.correction_ is not None,
        "reference_messages": n_reference,
        "reference_p50_ms": round(float(np.percentile(ref_wall, 50)), 3),
        "reference_p99_ms": round(float(np.percentile(ref_wall, 99)), 3),
        "reference_cpu_p50_ms": round(float(np.percentile(ref_cpu, 50)), 3),
        "reference_cpu_p99_ms": round(float(np.percentile(ref_cpu, 99)), 3),
        "speedup_vs_reference": round(float(np.percentile(ref_wall, 50)) / core_p50, 1),
        # the same ratio in thread CPU time (less disturbed by other processes)
        "speedup_vs_reference_cpu": round(
            float(np.percentile(ref_cpu, 50)) / float(np.percentile(cpu, 50)), 1
        ),
        "max_latent_diff": latent_diff,
        "max_horizon_diff_rad": horizon_diff,
        "onestep_rmse": round(onestep, 6),
        "last_pose_rmse": round(last_pose, 6),
        "goal_p99_ms": GOAL_P99_MS,
        "goal_met": bool(np.percentile(wall, 99) < GOAL_P99_MS),
        "load_average_before": [round(v, 2) for v in load_before],
        "load_average_after": [round(v, 2) for v in os.getloadavg()],
        "cpus": os.cpu_count(),
        "blas_threads": blas_threads(),
        "python": platform.python_version(),
        "numpy": np.__version__,
    }
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=500)
    parser.add_argument("--messages", type=int, default=2000)
    parser.add_argument("--reference", type=int, default=150)
    parser.add_argument("--outer", type=int, default=10)
    parser.add_argument("--horizon", type=int, default=10)
    args = parser.parse_args()
    print(
        json.dumps(
            measure_core(
                n_frames=args.frames,
                n_messages=args.messages,
                n_reference=args.reference,
                outer=args.outer,
                horizon=args.horizon,
            )
        )
    )


if __name__ == "__main__":
    main()
