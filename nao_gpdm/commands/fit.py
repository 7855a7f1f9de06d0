"""``nao-gpdm fit``: fit a kPCA-GPDM to a motion file or bag and print its metrics."""

from __future__ import annotations

import argparse
import json
import logging
from pathlib import Path
from typing import Any

log = logging.getLogger(__name__)


def add_model_arguments(parser: argparse.ArgumentParser) -> None:
    """The fitting options, shared by every command that fits a model."""
    from nao_gpdm.gpdm import OPTIMIZERS
    from nao_gpdm.reduction import REDUCTION_NAMES

    group = parser.add_argument_group("model")
    group.add_argument(
        "--joints",
        default="default",
        help="'default' (the paper's 23), 'all' (every channel in the file) or a comma list",
    )
    group.add_argument(
        "--train-frames",
        type=int,
        default=500,
        help="frames from the start used to fit; the rest is held out (default: 500)",
    )
    group.add_argument(
        "--reduction",
        choices=REDUCTION_NAMES,
        default="rbf_ht_a",
        help="initialisation of the latent space (default: rbf_ht_a)",
    )
    group.add_argument("--dims", type=int, default=3, help="latent dimension (default: 3)")
    group.add_argument("--model", choices=("bgpdm", "gpdm"), default="bgpdm", help="default: bgpdm")
    group.add_argument(
        "--iterations", "-I", type=int, default=50, help="outer iterations I (default: 50)"
    )
    group.add_argument(
        "--inner", "-L", type=int, default=10, help="optimiser steps per iteration L (default: 10)"
    )
    group.add_argument("--optimizer", choices=OPTIMIZERS, default="L-BFGS-B")
    group.add_argument("--seed", type=int, default=0)
    group.add_argument(
        "--topic", default="/joint_states", help="JointState topic when the input is a bag"
    )
    group.add_argument(
        "--rate", type=float, default=100.0, help="resampling rate for bags/.motion (Hz)"
    )


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "fit",
        help="fit a model to a motion file or bag and print its metrics",
        description="Fit a kernel-PCA-initialised (B-)GPDM and report METHOD.md §4 metrics "
        "on the held-out frames against the last-pose and AR(1) baselines.",
    )
    parser.add_argument(
        "input", type=Path, help="motion file (.npz, .csv, .motion) or bag directory"
    )
    add_model_arguments(parser)
    parser.add_argument("--out", type=Path, help="write the model file here (.npz)")
    parser.add_argument(
        "--report", type=Path, help="write metrics.json and PNG figures into this directory"
    )
    parser.add_argument("--json", action="store_true", help="print the metrics as JSON")
    parser.set_defaults(func=run)


def select_joints(motion, spec: str) -> tuple[str, ...]:
    from nao_gpdm.joints import DEFAULT_JOINT_NAMES

    if spec == "all":
        return motion.joint_names
    if spec == "default":
        present = set(motion.joint_names) | (
            {"LHipYawPitch"} if "RHipYawPitch" in motion.joint_names else set()
        )
        names = tuple(n for n in DEFAULT_JOINT_NAMES if n in present)
        if len(names) < len(DEFAULT_JOINT_NAMES):
            log.info(
                "using the %d of the 23 default joints present in %s", len(names), motion.source
            )
        return names
    return tuple(n.strip() for n in spec.split(",") if n.strip())


def fit_motion(
    motion, args: argparse.Namespace, source: str = ""
) -> tuple[Any, Any, Any, tuple[str, ...]]:
    """Fit per ``args`` (see :func:`add_model_arguments`); returns model, train, test, joint names."""
    from nao_gpdm.gpdm import GPDM

    joint_names = select_joints(motion, args.joints)
    poses = motion.select(joint_names)
    if args.train_frames < 3:
        raise ValueError(f"--train-frames must be >= 3, got {args.train_frames}")
    if poses.shape[0] < args.train_frames:
        raise ValueError(
            f"{source or motion.source}: {poses.shape[0]} frames, fewer than --train-frames {args.train_frames}"
        )
    moving = poses[: args.train_frames].std(axis=0) > 1e-8
    if not moving.all():
        dropped = [n for n, m in zip(joint_names, moving) if not m]
        log.info("dropping joints that do not move in the training frames: %s", ", ".join(dropped))
        joint_names = tuple(n for n, m in zip(joint_names, moving) if m)
        poses = poses[:, moving]
    train, test = poses[: args.train_frames], poses[args.train_frames :]
    model = GPDM(
        n_components=args.dims,
        reduction=args.reduction,
        balanced=args.model == "bgpdm",
        n_outer=args.iterations,
        n_inner=args.inner,
        optimizer=args.optimizer,
        seed=args.seed,
    ).fit(train, joint_names)
    return model, train, (test if len(test) > 2 else None), joint_names


def write_report(
    directory: Path, name: str, model, train, report: dict, rate_hz: float
) -> list[Path]:
    """metrics JSON and the paper-style figures, if matplotlib is there."""
    import numpy as np

    directory.mkdir(parents=True, exist_ok=True)
    written = [directory / f"{name}_metrics.json"]
    written[0].write_text(json.dumps(report, indent=2, allow_nan=True))
    try:
        from nao_gpdm import plotting

        times = np.arange(len(train)) / rate_hz
        written.append(
            plotting.plot_latent_3d(
                model.latent_,
                directory / f"{name}_latent.png",
                title=f"{name}: B-GPDM latent trajectory"
                if model.balanced
                else f"{name}: GPDM latent trajectory",
                overlay=model.rollout(model.latent_[-1], 300),
            )
        )
        written.append(
            plotting.plot_joint_traces(
                times,
                train,
                model.reconstruct(),
                list(model.joint_names_),
                path=directory / f"{name}_joints.png",
                title=f"{name}: recorded vs restored",
            )
        )
        written.append(
            plotting.plot_objective(model.objective_history_, directory / f"{name}_objective.png")
        )
    except ImportError as exc:
        log.warning("figures skipped (%s); install the 'plot' extra for them", exc)
    return written


def format_report(name: str, report: dict) -> str:
    lat, rec = report["latent"], report["reconstruction"]
    tr = report["training"]
    lines = [
        f"{name}: {tr['frames']} frames x {tr['joints']} joints, {'B-GPDM' if tr['balanced'] else 'GPDM'}, "
        f"{tr['evaluations']} evaluations in {tr['fit_time_s']:.1f} s, objective {tr['objective']:.6g}",
        f"  latent: smoothness {lat['smoothness']:.4f}, crowding {lat['crowding']:.3f}, detached {lat['detached']:.3f}",
        f"  reconstruction RMSE {rec['rmse']:.4f} rad",
    ]
    if "prediction" in report:
        p = report["prediction"]
        lines.append(
            f"  held-out {p['test_frames']} frames: one-step RMSE {p['onestep_rmse']:.4f} rad "
            f"(last pose {p['baseline_last_pose_rmse']:.4f}, AR(1) PCA-3 {p['baseline_ar1_pca3_rmse']:.4f}); "
            f"{p['k']}-step {p['kstep_rmse']:.4f} (last pose {p['baseline_last_pose_kstep_rmse']:.4f})"
        )
    ro = report["rollout"]
    lines.append(
        f"  rollout: settles {ro['settles']}, period ratio {ro['period_ratio']:.3f}, "
        f"amplitude ratio {ro['amplitude_ratio']:.3f}"
    )
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    from nao_gpdm.evaluation import evaluate
    from nao_gpdm.model_io import save_model
    from nao_gpdm.motion_files import load_motion

    motion = load_motion(args.input, topic=args.topic, rate_hz=args.rate)
    model, train, test, joint_names = fit_motion(motion, args, str(args.input))
    report = evaluate(model, train, test)
    name = args.input.stem or args.input.name
    if args.out:
        save_model(
            model,
            args.out,
            metadata={
                "source": str(args.input),
                "train_frames": int(len(train)),
                "rate_hz": float(motion.rate_hz),
                "reduction": args.reduction,
            },
        )
        print(f"model written to {args.out}")
    if args.report:
        for path in write_report(args.report, name, model, train, report, motion.rate_hz):
            print(f"wrote {path}")
    print(json.dumps(report, indent=2) if args.json else format_report(name, report))
    return 0
