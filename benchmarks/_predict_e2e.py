"""End-to-end predictor latency and the highest input rate it sustains, across processes.

``measure_e2e(model_path)`` starts the predictor node and ``_predict_probe.py`` (a
publisher of walk poses that times the predictions coming back) on a loopback
ROS domain of its own:

- at 100 Hz for ``duration_s``: ``e2e_p50_ms`` / ``e2e_p99_ms``, from publishing a
  JointState to receiving its predicted next pose in the other process;
- then a ramp of rates: a rate is *sustained* when every input got its
  prediction and the latency did not grow over the run (the last tenth's median
  within 2 ms + 2x of the first tenth's: no backlog building up), and
  ``max_rate_hz`` is the highest sustained rate (as achieved by the publisher).

``measure_echo`` does the same against ``_predict_echo.py``, a node that publishes
each input straight back: the floor rclpy and FastDDS set for any node here.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np

from nao_gpdm.launch import node_command, node_process, ros_args, ros_env

PROBE = Path(__file__).resolve().parent / "_predict_probe.py"
ECHO = Path(__file__).resolve().parent / "_predict_echo.py"
RAMP_HZ = (250, 500, 600, 700, 800, 900, 1000, 1500, 2000, 3000, 4000)


def _run_probe(domain_id: int, rate_hz: float, duration_s: float, step_ns: int) -> dict[str, Any]:
    argv = [
        sys.executable,
        str(PROBE),
        f"--rate={rate_hz}",
        f"--duration={duration_s}",
        f"--step-ns={step_ns}",
    ]
    done = subprocess.run(
        argv,
        env=ros_env(domain_id),
        capture_output=True,
        text=True,
        timeout=duration_s + 60,
        check=True,
    )
    return json.loads(done.stdout.strip().splitlines()[-1])


def _sustained(result: dict[str, Any]) -> bool:
    latencies = np.asarray(result["latencies_ms"])
    if result["received"] < result["sent"] or len(latencies) < 20:
        return False
    tenth = max(1, len(latencies) // 10)
    first, last = np.median(latencies[:tenth]), np.median(latencies[-tenth:])
    return bool(last <= 2.0 * first + 2.0)


def measure_e2e(
    model_path: str | Path,
    domain_id: int,
    step_ns: int,
    duration_s: float = 10.0,
    ramp_duration_s: float = 3.0,
) -> dict[str, Any]:
    """The predictor node serving ``model_path``, as the module docstring says."""
    predictor_argv = node_command("predictor") + ros_args(
        model=str(model_path), markers_period_s=0.0, diagnostics_period_s=1.0
    )
    return _measure(
        predictor_argv, "filter: model", domain_id, step_ns, duration_s, ramp_duration_s
    )


def measure_echo(
    domain_id: int, step_ns: int, duration_s: float = 10.0, ramp_duration_s: float = 3.0
) -> dict[str, Any]:
    """The same measures against the echo node (keys as :func:`measure_e2e`'s)."""
    argv = [sys.executable, str(ECHO), f"--step-ns={step_ns}"]
    return _measure(argv, "echo: ready", domain_id, step_ns, duration_s, ramp_duration_s)


def _measure(
    argv: list[str],
    ready_line: str,
    domain_id: int,
    step_ns: int,
    duration_s: float,
    ramp_duration_s: float,
) -> dict[str, Any]:
    with node_process(argv, domain_id, "server") as server:
        server.wait_for_line(ready_line, timeout=60)
        steady = _run_probe(domain_id, 100.0, duration_s, step_ns)
        latencies = np.asarray(steady["latencies_ms"])
        trials = []
        max_rate = 0.0
        for rate in RAMP_HZ:
            result = _run_probe(domain_id, rate, ramp_duration_s, step_ns)
            ok = _sustained(result)
            lat = (
                np.asarray(result["latencies_ms"]) if result["latencies_ms"] else np.array([np.nan])
            )
            trials.append(
                {
                    "rate_hz": rate,
                    "achieved_rate_hz": round(result["achieved_rate_hz"], 1),
                    "sent": result["sent"],
                    "received": result["received"],
                    "p50_ms": round(float(np.percentile(lat, 50)), 3),
                    "p99_ms": round(float(np.percentile(lat, 99)), 3),
                    "sustained": ok,
                }
            )
            if not ok:
                break
            max_rate = result["achieved_rate_hz"]
        server.stop()
    return {
        "e2e_p50_ms": float(np.percentile(latencies, 50)),
        "e2e_p99_ms": float(np.percentile(latencies, 99)),
        "e2e_max_ms": float(np.max(latencies)),
        "e2e_inputs": steady["sent"],
        "e2e_outputs": steady["received"],
        "max_rate_hz": float(max_rate),
        "rate_trials": trials,
        "log_tail": server.output.splitlines()[-1:],
    }
