"""The predictor's speed: per-message core time, cross-process latency, sustained input rate.

Prints one JSON object with, at least:

- ``core_p50_ms`` / ``core_p99_ms``: per-message compute time of the predictor core
  (latent inference + next state + restored pose + the 10-pose horizon, corrected)
  for the trainer's default model of a 500-frame, 23-joint walk (3-D, second-order
  dynamics, the stacked correction); ``core_next_only_*`` without the horizon (what
  the node computes when nobody subscribes to the trajectory); ``core_at_rate_*``
  the same steps with the messages 10 ms apart (100 Hz) and the thread idle in
  between, as the node sees a stream (the caches go cold: ``_predict_core.py``);
  ``speedup_vs_reference`` against the scipy reference in the same run
  (``_predict_core.py`` says how);
- ``e2e_p50_ms`` / ``e2e_p99_ms``: from publishing a JointState in one process to
  receiving its predicted next pose back from the predictor node, at 100 Hz;
- ``max_rate_hz``: the highest input rate at which every input got its prediction
  and the latency did not grow (no backlog), from a ramp (``_predict_e2e.py``);
- ``echo_e2e_p50_ms``, ``echo_e2e_p99_ms``, ``echo_max_rate_hz``: the same against a
  node that publishes each input straight back (``_predict_echo.py``), measured in
  the same run: what rclpy and FastDDS cost any node here; ``e2e_p50_over_echo``,
  ``e2e_p99_over_echo`` and ``max_rate_over_echo`` the predictor's over it;
- the goals of issue #14 item 2 (core p99 < 0.5 ms, e2e p99 < 2 ms at 100 Hz,
  >= 2000 Hz) and whether each is met.

The model file the node serves carries the correction too.

The probe subscribes to the next-pose commands only, as a bridge would; the
predictor fills and publishes only the outputs somebody subscribes to.

Usage: ``python benchmarks/predict.py [--quick]``. Sets
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and its own ``ROS_DOMAIN_ID``; every
process it starts is ended by it.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
from pathlib import Path

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("ROS_DOMAIN_ID", "74")
sys.path.insert(0, str(Path(__file__).resolve().parent))

from nao_gpdm.parallel import prefer_one_blas_thread  # noqa: E402

prefer_one_blas_thread()  # as the predictor node runs

from _predict_core import measure_core, walk_model  # noqa: E402
from _predict_e2e import measure_e2e, measure_echo  # noqa: E402

from nao_gpdm.model_io import save_model  # noqa: E402

GOALS = {"core_p99_ms": 0.5, "e2e_p99_ms": 2.0, "max_rate_hz": 2000.0}
RATE_HZ = 100.0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="shorter runs (a smoke test)")
    args = parser.parse_args()
    model = walk_model()
    core = measure_core(model=model, n_messages=500 if args.quick else 2000)
    with tempfile.TemporaryDirectory() as tmp:
        path = save_model(model, Path(tmp) / "walk.npz", metadata={"rate_hz": RATE_HZ})
        e2e = measure_e2e(
            path,
            int(os.environ["ROS_DOMAIN_ID"]),
            step_ns=int(1e9 / RATE_HZ),
            duration_s=3.0 if args.quick else 10.0,
            ramp_duration_s=1.0 if args.quick else 3.0,
        )
    echo = measure_echo(
        int(os.environ["ROS_DOMAIN_ID"]),
        step_ns=int(1e9 / RATE_HZ),
        duration_s=3.0 if args.quick else 10.0,
        ramp_duration_s=1.0 if args.quick else 3.0,
    )
    result = {**core, **e2e, "benchmark": "predict", "goals": GOALS}
    for key in ("e2e_p50_ms", "e2e_p99_ms", "max_rate_hz", "rate_trials"):
        result[f"echo_{key}"] = echo[key]
    for key in ("e2e_p50_ms", "e2e_p99_ms"):
        result[f"{key[:-3]}_over_echo"] = round(result[key] / echo[key], 2)
    result["max_rate_over_echo"] = round(result["max_rate_hz"] / max(echo["max_rate_hz"], 1.0), 2)
    for key in ("goal_p99_ms", "goal_met"):
        result.pop(key, None)
    result["goals_met"] = {
        "core_p99_ms": result["core_p99_ms"] < GOALS["core_p99_ms"],
        "e2e_p99_ms": result["e2e_p99_ms"] < GOALS["e2e_p99_ms"],
        "max_rate_hz": result["max_rate_hz"] >= GOALS["max_rate_hz"],
    }
    print(json.dumps(result))


if __name__ == "__main__":
    main()
