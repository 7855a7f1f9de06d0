"""``nao-gpdm demo``: the main job on the shipped default data (``make demo``).

For each shipped bag (walk forward, lateral walk, hand wave; 1000 frames at 100 Hz):
train the paper's final model (RBF-HT set A kernel PCA -> B-GPDM, I=50, L=10) on
its first 500 frames, then replay the held-out frames through real processes,
player -> predictor -> recorder on a loopback ROS domain, and score the recorded
predictions against what came next: one- and 10-step joint RMSE against repeating
the last pose, cross-process latency p50/p99, inputs and outputs. Writes
``demo_output/`` (``summary.json``, ``summary.md``, figures, models) and prints the
table.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from nao_gpdm.training import TrainingConfig

# Held-out frames start after the training window; the replay skips to them.
TRAIN_FRAMES = 500


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "demo",
        help="train on the shipped bags, replay the held-out part through the nodes; demo_output/",
        description=__doc__.splitlines()[0],
    )
    parser.add_argument(
        "--out", type=Path, default=Path("demo_output"), help="report folder (default: demo_output)"
    )
    parser.add_argument(
        "bags",
        nargs="*",
        type=Path,
        help="bags to use instead of the shipped ones (100 Hz /joint_states, > 500 frames)",
    )
    parser.add_argument("-I", "--iterations", type=int, default=50, help="outer iterations (50)")
    parser.add_argument("-L", "--inner", type=int, default=10, help="steps per iteration (10)")
    parser.add_argument(
        "--train-frames", type=int, default=TRAIN_FRAMES, help="training frames per bag (500)"
    )
    parser.add_argument(
        "--domain-id",
        type=int,
        default=int(os.environ.get("ROS_DOMAIN_ID", "71") or 71),
        help="ROS domain of the replay (default: $ROS_DOMAIN_ID or 71); DDS stays on loopback",
    )
    parser.add_argument("--jobs", type=int, default=0, help="training processes (0: one per core)")
    parser.set_defaults(func=run)


def _model_text(config: TrainingConfig) -> str:
    """What the demo trains, from the configuration (the trainer's defaults but I and L)."""
    model = "B-GPDM" if config.balanced else "GPDM"
    return (
        f"the trainer's default {model} ({config.reduction} initialisation, "
        f"{config.n_components}-D, order-{config.dynamics_order} dynamics, I={config.n_outer}, "
        f"L={config.n_inner}, {config.correction} correction, cycle check "
        f"{'on' if config.cycle_check else 'off'})"
    )


def _train_one(bag: str, model_path: str, config_fields: dict[str, Any]) -> dict[str, Any]:
    """Train one model (in a worker process) and write it with its report."""
    from nao_gpdm.datasets import load_training_data
    from nao_gpdm.training import TrainingConfig, every_fold_step, train
    from nao_gpdm.training_report import write_training_report

    config = TrainingConfig(**config_fields)
    data = load_training_data(bag, config)
    name = Path(bag).name

    def progress(step: Any) -> None:
        print(f"   {name}: {step}", flush=True)

    model = train(data, config, progress=every_fold_step(progress))
    report = write_training_report(model, data, model_path)
    return {
        "model": model_path,
        "joint_names": list(model.joint_names_ or ()),
        "rate_hz": float(data.rate_hz),
        "fit_time_s": float(model.fit_time_s_),
        "evaluations": int(model.n_evaluations_),
        "objective": float(model.objective_history_[-1]),
        "report_dir": str(report.report_dir),
        "offline": report.metrics,
    }


def _train_all(bags: list[Path], out: Path, config_fields: dict[str, Any], jobs: int) -> list:
    from nao_gpdm.parallel import single_threaded_pool

    models = out / "models"
    models.mkdir(parents=True, exist_ok=True)
    jobs = jobs or min(len(bags), os.cpu_count() or 1)
    with single_threaded_pool(jobs) as pool:
        futures = [
            pool.submit(_train_one, str(bag), str(models / f"{bag.name}.npz"), config_fields)
            for bag in bags
        ]
        return [future.result() for future in futures]


def _figures(
    out: Path, name: str, recording: Path, recorded: Any, trained: dict[str, Any]
) -> list[str]:
    """Predicted vs recorded joints and the online latent; ``recorded`` is its Recording."""
    try:
        from nao_gpdm import plotting
    except ImportError:
        return []
    import numpy as np

    from nao_gpdm.model_io import load_model
    from nao_gpdm.pipeline import recorded_latents

    model = load_model(trained["model"])
    times, truth, predicted = recorded.times_s, recorded.truth, recorded.predicted_series()
    keep = np.isfinite(predicted).all(axis=1)
    written = [
        plotting.plot_joint_traces(
            times[keep],
            truth[keep],
            predicted[keep],
            list(model.joint_names_ or ()),
            path=out / f"{name}_predicted_vs_recorded.png",
            title=f"{name}: recorded (purple) vs predicted one step ahead (green), held-out",
            restored_label="predicted",
        )
    ]
    online = recorded_latents(recording)
    if online.shape[1] == 3:
        written.append(
            plotting.plot_latent_3d(
                model.latent_,
                out / f"{name}_latent.png",
                title=f"{name}: training latent (by time) and the online latent (red)",
                overlay=online,
                overlay_label="online filter, held-out",
            )
        )
    return [str(path) for path in written]


def _table(summary: dict[str, dict[str, Any]]) -> str:
    rows = [
        "| motion | one-step RMSE (rad) | last pose | 10-step RMSE | last pose 10-step "
        "| latency p50 (ms) | p99 (ms) | inputs | outputs |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for name, s in summary.items():
        rows.append(
            f"| {name} | {s['onestep_rmse']:.4f} | {s['baseline_last_pose_rmse']:.4f} | "
            f"{s['tenstep_rmse']:.4f} | {s['baseline_last_pose_tenstep_rmse']:.4f} | "
            f"{s['latency_p50_ms']:.2f} | {s['latency_p99_ms']:.2f} | {s['inputs']} | "
            f"{s['outputs']} |"
        )
    return "\n".join(rows)


def run(args: argparse.Namespace) -> int:
    from nao_gpdm.pipeline import Recording, replay_through_predictor
    from nao_gpdm.shipped import shipped_bags

    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    if not 0 <= args.domain_id <= 101:
        raise ValueError(f"--domain-id must be in 0..101, got {args.domain_id}")
    bags = list(args.bags) or shipped_bags()
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    config_fields = {
        "n_frames": args.train_frames,
        "n_outer": args.iterations,
        "n_inner": args.inner,
    }
    from nao_gpdm.training import TrainingConfig

    model_text = _model_text(TrainingConfig(**config_fields))
    print(
        f"== training {model_text} on the first {args.train_frames} frames of {len(bags)} bags",
        flush=True,
    )
    trained = _train_all(bags, out, config_fields, args.jobs)
    summary: dict[str, dict[str, Any]] = {}
    for bag, model in zip(bags, trained):
        name = bag.name
        recording = out / "recordings" / name
        if recording.exists():
            shutil.rmtree(recording)
        recording.parent.mkdir(parents=True, exist_ok=True)
        offset_s = args.train_frames / model["rate_hz"]
        print(f"== {name}: replaying from {offset_s:g} s through the predictor", flush=True)
        replay = replay_through_predictor(
            model["model"], bag, recording, args.domain_id, start_offset_s=offset_s
        )
        if not replay.clean:
            raise RuntimeError(
                f"{name}: a node did not end cleanly {replay.exit_codes}; logs:\n"
                + "\n".join(f"--- {k}\n{v}" for k, v in replay.logs.items())
            )
        recorded = Recording.read(recording, model["joint_names"], 1.0 / model["rate_hz"])
        score = recorded.score()
        score["figures"] = _figures(out, name, recording, recorded, model)
        score["training"] = {
            key: model[key] for key in ("fit_time_s", "evaluations", "objective", "report_dir")
        }
        score["offline_prediction"] = model["offline"].get("prediction")
        summary[name] = score
        print(
            f"   one-step {score['onestep_rmse']:.4f} rad (last pose "
            f"{score['baseline_last_pose_rmse']:.4f}), latency p99 "
            f"{score['latency_p99_ms']:.2f} ms, {score['outputs']}/{score['inputs']} predicted",
            flush=True,
        )
    (out / "summary.json").write_text(json.dumps(summary, indent=2, allow_nan=False))
    table = _table(summary)
    elapsed = time.perf_counter() - start
    (out / "summary.md").write_text(
        "# nao_gpdm demo\n\n"
        f"{model_text[0].upper()}{model_text[1:]} trained "
        f"on the first {args.train_frames} frames of each bag; the rest replayed at its "
        "recorded rate through player -> predictor -> recorder (separate processes, "
        "loopback DDS). RMSE over all joints of the predictions received, against the "
        "frames that followed; latency from publishing a JointState to receiving its "
        f"prediction.\n\n{table}\n\nRun time: {elapsed:.0f} s.\n"
    )
    print(f"\n{table}\n\nwrote {out}/ in {elapsed:.0f} s")
    return 0
