"""``nao-gpdm fit``: fit a kPCA-GPDM to a motion file or bag and print its metrics.

The input is read by :func:`nao_gpdm.datasets.load_training_data`, as ``nao-gpdm
train`` reads it (a bag's first gap-free segment, the same frames), and fitted by
:mod:`nao_gpdm.training` (shared with ``train``, the trainer node and the demo);
this module holds the command-line options every fitting command shares and turns
them into a :class:`~nao_gpdm.training.TrainingConfig`.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

# TrainingConfig field -> the option that sets it, so an error names what to change.
OPTION_FOR_FIELD = {
    "topic": "--topic",
    "joint_names": "--joints",
    "rate_hz": "--rate",
    "start_frame": "--start-frame",
    "n_frames": "--train-frames",
    "reduction": "--reduction",
    "reduction_params": "--kernel-param",
    "n_components": "--dims",
    "balanced": "--model",
    "dynamics_order": "--dynamics-order",
    "dynamics_schedule": "--dynamics-schedule",
    "joint_noise_floor": "--joint-noise-floor",
    "n_outer": "--iterations",
    "n_inner": "--inner",
    "optimizer": "--optimizer",
    "seed": "--seed",
    "n_restarts": "--restarts",
    "approximation": "--approximation",
    "inducing_points": "--inducing-points",
    "correction": "--correction",
    "cycle_check": "--cycle-check",
}


def add_model_arguments(parser: argparse.ArgumentParser) -> None:
    """The fitting options, shared by every command that fits a model."""
    from nao_gpdm.gpdm import DYNAMICS_SCHEDULES, OPTIMIZERS
    from nao_gpdm.posterior import APPROXIMATIONS
    from nao_gpdm.reduction import REDUCTION_NAMES
    from nao_gpdm.training import (
        CORRECTIONS,
        PAPER_FIELDS,
        PRODUCT_JOINT_NOISE_FLOOR,
        TrainingConfig,
    )

    group = parser.add_argument_group("model")
    group.add_argument(
        "--joints",
        default="default",
        help="'default' (the paper's 23 NAO joints), 'all' (every joint in the input) "
        "or a comma-separated list",
    )
    group.add_argument(
        "--train-frames",
        type=int,
        default=500,
        help="frames fitted, from --start-frame; the rest is held out (default: 500)",
    )
    group.add_argument("--start-frame", type=int, default=0, help="first frame fitted (default: 0)")
    group.add_argument(
        "--reduction",
        choices=REDUCTION_NAMES,
        help="initialisation of the latent space (default: "
        f"{TrainingConfig.reduction}, the product's; with --paper {PAPER_FIELDS['reduction']})",
    )
    group.add_argument(
        "--kernel-param",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="a reduction/kernel parameter, e.g. sigma=3.5 or degree=2 (repeatable; "
        "default: the reduction's own, RBF-HT set A for rbf_ht_a)",
    )
    group.add_argument("--dims", type=int, default=3, help="latent dimension (default: 3)")
    group.add_argument("--model", choices=("bgpdm", "gpdm"), default="bgpdm", help="default: bgpdm")
    group.add_argument(
        "--dynamics-order",
        type=int,
        choices=(1, 2),
        help="latent dynamics x_t = f(x_t-1) (1, the paper's) or f(x_t-1, x_t-2) (2); "
        f"default: {TrainingConfig.dynamics_order}, with --paper {PAPER_FIELDS['dynamics_order']}",
    )
    group.add_argument(
        "--correction",
        choices=CORRECTIONS,
        help="stacked: the published prediction mixes the GPDM's with the simple "
        "predictors', weights fitted by blocked cross-validation (five more fits); none: "
        f"the GPDM's alone (default: {TrainingConfig.correction}, with --paper "
        f"{PAPER_FIELDS['correction']})",
    )
    group.add_argument(
        "--cycle-check",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="refit, with more dynamics noise, a model whose mean rollout does not keep the "
        "training cycle (what generate mode publishes; nao_gpdm.cycle) (default: on, with "
        "--paper off)",
    )
    group.add_argument(
        "--dynamics-schedule",
        choices=DYNAMICS_SCHEDULES,
        default=TrainingConfig.dynamics_schedule,
        help="how the dynamics kernel's hyper-parameters are fitted: free (the paper's), "
        "fixed, or anneal (held for the first half of the fit, then free); "
        f"default: {TrainingConfig.dynamics_schedule}",
    )
    group.add_argument(
        "--joint-noise-floor",
        type=float,
        default=PRODUCT_JOINT_NOISE_FLOOR,
        metavar="RAD",
        help="least observation noise (std, rad) assumed on any joint; caps W so a joint "
        "that jitters by encoder counts does not weigh like motion (default: "
        f"{PRODUCT_JOINT_NOISE_FLOOR}, the product's, see TrainingConfig; 0: none)",
    )
    group.add_argument(
        "--paper",
        action="store_true",
        help="the paper's model: no joint noise floor, the reductions' plain z-score and "
        "free dynamics hyper-parameters, whatever --joint-noise-floor and "
        "--dynamics-schedule say; RBF-HT kernel PCA, first-order dynamics and no "
        "correction unless --reduction, --dynamics-order or --correction say otherwise",
    )
    group.add_argument(
        "--iterations", "-I", type=int, default=50, help="outer iterations I (default: 50)"
    )
    group.add_argument(
        "--inner", "-L", type=int, default=10, help="optimiser steps per iteration L (default: 10)"
    )
    group.add_argument(
        "--optimizer",
        choices=OPTIMIZERS,
        default=None,
        help=f"the fit's optimiser (default: {TrainingConfig.optimizer}, with --paper "
        f"{PAPER_FIELDS['optimizer']}: the noise variances bounded at their floor)",
    )
    group.add_argument(
        "--restarts",
        dest="n_restarts",
        type=int,
        default=None,
        metavar="N",
        help="N more fits from the initial latent perturbed (seeded by --seed), the lowest "
        f"objective kept (default: {TrainingConfig.n_restarts}, with --paper "
        f"{PAPER_FIELDS['n_restarts']})",
    )
    group.add_argument(
        "--approximation",
        choices=APPROXIMATIONS,
        default=TrainingConfig.approximation,
        help="exact GPs (METHOD.md §3), or sparse: both GPs through --inducing-points "
        "inducing inputs, O(N M^2) for long recordings (default: "
        f"{TrainingConfig.approximation})",
    )
    group.add_argument(
        "--inducing-points",
        type=int,
        default=TrainingConfig.inducing_points,
        metavar="M",
        help="inducing inputs of each GP with --approximation sparse (default: "
        f"{TrainingConfig.inducing_points})",
    )
    group.add_argument("--seed", type=int, default=0)
    group.add_argument(
        "--topic", default="/joint_states", help="JointState topic when the input is a bag"
    )
    group.add_argument(
        "--rate",
        type=float,
        default=0.0,
        help="resampling rate for bags/.motion (Hz), the model's time step (default 0: "
        "the first input's own rate)",
    )
    group.add_argument(
        "--strict",
        action="store_true",
        help="refuse a bag with more than 1%% bad messages (NaN, malformed, outlier stamps, "
        "...) instead of dropping them and training on the good ones",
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


def config_from_args(args: argparse.Namespace, joint_names: tuple[str, ...] | None = None):
    """The :class:`~nao_gpdm.training.TrainingConfig` of :func:`add_model_arguments`' options.

    ``joint_names`` overrides ``--joints``.

    Raises:
        ParameterError: a bad value; ``field`` is the option to change (``--dims``, ...).
    """
    from nao_gpdm.datasets import parse_joint_spec
    from nao_gpdm.exceptions import ParameterError
    from nao_gpdm.training import (
        PAPER_FIELDS,
        TrainingConfig,
        TrainingConfigError,
        parse_reduction_params,
        with_product_floors,
    )

    def chosen(name: str) -> Any:
        """An option's value, or the paper's / the product's default when not given."""
        value = getattr(args, name)
        if value is not None:
            return value
        return PAPER_FIELDS[name] if args.paper else getattr(TrainingConfig, name)

    params = parse_reduction_params(args.kernel_param)
    floors: dict[str, Any]
    if args.paper:
        floors = {"reduction_params": params, "joint_noise_floor": None}
    else:
        floors = with_product_floors(params, args.joint_noise_floor, chosen("reduction"))
    try:
        return TrainingConfig(
            topic=args.topic,
            joint_names=joint_names if joint_names is not None else parse_joint_spec(args.joints),
            rate_hz=args.rate,
            start_frame=args.start_frame,
            n_frames=args.train_frames,
            reduction=chosen("reduction"),
            n_components=args.dims,
            balanced=args.model == "bgpdm",
            dynamics_order=chosen("dynamics_order"),
            dynamics_schedule="free" if args.paper else args.dynamics_schedule,
            **floors,
            n_outer=args.iterations,
            n_inner=args.inner,
            optimizer=chosen("optimizer"),
            seed=args.seed,
            n_restarts=chosen("n_restarts"),
            approximation=args.approximation,
            inducing_points=args.inducing_points,
            correction=chosen("correction"),
            cycle_check=chosen("cycle_check"),
        )
    except TrainingConfigError as exc:
        raise ParameterError(OPTION_FOR_FIELD.get(exc.field, exc.field), exc.reason) from None


def run(args: argparse.Namespace) -> int:
    from nao_gpdm.datasets import load_training_data, recorded_joint_names, select_joints
    from nao_gpdm.model_io import save_model
    from nao_gpdm.training import train
    from nao_gpdm.training_report import (
        evaluate_training,
        format_report,
        training_metadata,
        write_report_files,
    )

    # 'default' here keeps the default joints the input has (train requires all 23).
    joint_names = select_joints(recorded_joint_names(args.input, args.topic), args.joints)
    data = load_training_data([args.input], config_from_args(args, joint_names), strict=args.strict)
    model = train(data)
    report = evaluate_training(model, data)
    name = args.input.stem or args.input.name
    if args.out:
        save_model(model, args.out, metadata=training_metadata(data, report))
        print(f"model written to {args.out}")
    if args.report:
        written = write_report_files(
            args.report, model, data.sequences, report, data.rate_hz, prefix=f"{name}_", title=name
        )
        for path in written:
            print(f"wrote {path}")
    print(json.dumps(report, indent=2) if args.json else format_report(name, report))
    return 0
