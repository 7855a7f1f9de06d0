"""``nao-gpdm study``: the paper's kernel study on your recordings, measured.

For each motion x reduction x model it fits a (B-)GPDM with the paper's settings
and writes a report folder: ``report.md`` (tables, rankings, the verdict on the
paper's claims), ``results.json`` and the paper-style PNG figures. The study
itself is :mod:`nao_gpdm.study`; this module turns the options into its settings.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from nao_gpdm.study import StudySettings

log = logging.getLogger(__name__)

# StudySettings field -> the option that sets it, so an error names what to change.
OPTION_FOR_FIELD = {
    "reductions": "--reductions",
    "models": "--models",
    "train_frames": "--train-frames",
    "n_components": "--dims",
    "n_outer": "--iterations",
    "n_inner": "--inner",
    "seed": "--seed",
    "k": "--steps-ahead",
    "rollout_steps": "--rollout-steps",
    "joints": "--joints",
    "prediction": "--prediction",
}


def default_inputs() -> list[Path]:
    """The three shipped bags (source tree or installed share directory).

    ``ValueError`` saying what to pass instead when they are not there.
    """
    from nao_gpdm.shipped import shipped_bags

    try:
        return shipped_bags()
    except FileNotFoundError as exc:
        raise ValueError(
            f"no inputs given and {exc}; or pass bag directories or motion files "
            "(.npz, .csv, .motion) explicitly"
        ) from exc


def _name_list(text: str, allowed: tuple[str, ...], what: str) -> tuple[str, ...]:
    names = tuple(n.strip() for n in text.split(",") if n.strip())
    if names == ("all",):
        return allowed
    unknown = [n for n in names if n not in allowed]
    if unknown or not names:
        raise argparse.ArgumentTypeError(
            f"unknown {what} {unknown or text!r}; choose a comma list from {', '.join(allowed)} "
            "or 'all'"
        )
    return names


def _reductions(text: str) -> tuple[str, ...]:
    from nao_gpdm.reduction import REDUCTION_NAMES

    return _name_list(text, REDUCTION_NAMES, "reduction(s)")


def _models(text: str) -> tuple[str, ...]:
    from nao_gpdm.study import MODEL_NAMES

    return _name_list(text, MODEL_NAMES, "model(s)")


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "study",
        help="run the paper's kernel study (PCA, auto-encoder, kernel PCA x GPDM, B-GPDM)",
        description="For each motion, reduction and model, fit with the paper's settings, "
        "measure METHOD.md section 4's metrics, and write report.md, results.json and "
        "figures that test the paper's claims. Configurations run in parallel.",
    )
    parser.add_argument(
        "inputs",
        nargs="*",
        type=Path,
        metavar="INPUT",
        help="bag directories or motion files (.npz, .csv, .motion); default: the three "
        "shipped bags (walk_forward, lateral_walk, hand_wave)",
    )
    parser.add_argument(
        "--out",
        type=Path,
        default=Path("study_output"),
        help="report folder (default: study_output)",
    )
    parser.add_argument(
        "--reductions",
        type=_reductions,
        default=None,
        help="comma list of reductions (default: all eight: pca, autoencoder, linear, "
        "polynomial, tanh, rbf, rbf_ht_a, rbf_ht_b)",
    )
    parser.add_argument(
        "--models", type=_models, default=None, help="comma list of gpdm, bgpdm (default: both)"
    )
    parser.add_argument(
        "--train-frames", type=int, default=500, help="training frames (default: 500)"
    )
    parser.add_argument(
        "--iterations", "-I", type=int, default=50, help="outer iterations I (default: 50)"
    )
    parser.add_argument(
        "--inner", "-L", type=int, default=10, help="optimiser steps per iteration L (default: 10)"
    )
    parser.add_argument("--dims", type=int, default=3, help="latent dimension (default: 3)")
    parser.add_argument(
        "--steps-ahead",
        type=int,
        default=10,
        help="k of the k-step prediction error on the held-out frames (default: 10)",
    )
    parser.add_argument(
        "--rollout-steps",
        type=int,
        default=2000,
        help="length of the mean rollout; its last quarter is judged for period and "
        "amplitude, so periods up to an eighth of it are found (default: 2000)",
    )
    parser.add_argument(
        "--prediction",
        choices=("filter", "reference"),
        default="filter",
        help="held-out predictions by one LatentFilter pass (1- and k-step at once) "
        "or by GPDM.predict_next/predict_ahead, one pass per horizon (default: filter)",
    )
    parser.add_argument(
        "--joints",
        default="default",
        help="'default' (the paper's 23), 'all' or a comma list of joint names",
    )
    parser.add_argument(
        "--jobs",
        "-j",
        type=int,
        default=None,
        help=f"parallel workers (default: the number of cores, {os.cpu_count()})",
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of the auto-encoder (default: 0)")
    parser.add_argument(
        "--topic", default="/joint_states", help="JointState topic when an input is a bag"
    )
    parser.add_argument(
        "--rate", type=float, default=100.0, help="resampling rate for bags/.motion (Hz)"
    )
    parser.set_defaults(func=run)


def _motion_names(paths: list[Path]) -> list[str]:
    """Input names for the report (bag folder name or file stem), made unique."""
    names: list[str] = []
    for path in paths:
        base = path.name if path.is_dir() else path.stem
        name, n = base or str(path), 2
        while name in names:
            name, n = f"{base}_{n}", n + 1
        names.append(name)
    return names


def settings_from_args(args: argparse.Namespace) -> StudySettings:
    """The :class:`~nao_gpdm.study.StudySettings` of the options, checked.

    Raises:
        ValueError: a bad value, its message starting with the option to change.
    """
    from nao_gpdm.exceptions import ParameterError
    from nao_gpdm.reduction import REDUCTION_NAMES
    from nao_gpdm.study import MODEL_NAMES, StudySettings

    try:
        return StudySettings(
            reductions=args.reductions or REDUCTION_NAMES,
            models=args.models or MODEL_NAMES,
            train_frames=args.train_frames,
            n_components=args.dims,
            n_outer=args.iterations,
            n_inner=args.inner,
            seed=args.seed,
            k=args.steps_ahead,
            rollout_steps=args.rollout_steps,
            joints=args.joints,
            prediction=args.prediction,
        ).check()
    except ParameterError as exc:
        raise ValueError(f"{OPTION_FOR_FIELD.get(exc.field, exc.field)}: {exc.reason}") from None


def run(args: argparse.Namespace) -> int:
    from nao_gpdm.datasets import load_motion
    from nao_gpdm.study import prepare_motion, run_study

    if args.jobs is not None and args.jobs < 1:
        raise ValueError(f"--jobs must be >= 1, got {args.jobs}")
    settings = settings_from_args(args)
    paths = list(args.inputs) or default_inputs()
    motions = []
    for path, name in zip(paths, _motion_names(paths)):
        motion = load_motion(path, topic=args.topic, rate_hz=args.rate)
        motions.append(prepare_motion(motion, name, settings))
        log.info(
            "%s: %d frames x %d joints from %s",
            name,
            motion.n_frames,
            len(motion.joint_names),
            path,
        )
    try:
        results = run_study(motions, settings, out_dir=args.out, jobs=args.jobs)
    except KeyboardInterrupt:
        print("nao-gpdm study: interrupted; no report written", file=sys.stderr)
        return 130
    n_ok = sum(c["status"] == "ok" for c in results["configurations"])
    print(f"study: {n_ok} of {len(results['configurations'])} configurations fitted")
    for claim in results["claims"]:
        verdict = {True: "holds", False: "does not hold", None: "not tested"}[claim["holds"]]
        print(f"  claim {claim['id']}: {verdict}: {claim['claim']}")
    for failure in results["failed"]:
        print(
            f"  failed: {failure['motion']} {failure['reduction']} {failure['model']}: {failure['error']}"
        )
    print(
        f"report: {args.out / 'report.md'} (results.json and {len(results['figures'])} figures beside it)"
    )
    # Every configuration failing is a failed study; some failing is a result (in the report).
    return 0 if n_ok else 1
