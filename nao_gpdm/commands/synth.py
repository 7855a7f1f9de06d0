"""``nao-gpdm synth``: write synthetic NAO motions (the default data of the demo and tests)."""

from __future__ import annotations

import argparse
from pathlib import Path


def register(subparsers: argparse._SubParsersAction) -> None:
    from nao_gpdm.synth import MOTIONS

    parser = subparsers.add_parser(
        "synth",
        help="write synthetic NAO motions as .npz/.csv",
        description="Write synthetic NAO motions (26 joints, 100 Hz) as motion files.",
    )
    parser.add_argument(
        "motions",
        nargs="*",
        metavar="MOTION",
        help=f"one or more of {', '.join(MOTIONS)} (default: all)",
    )
    parser.add_argument("--out", type=Path, default=Path("."), help="output directory (default: .)")
    parser.add_argument(
        "--frames", type=int, default=1000, help="frames per motion (default: 1000)"
    )
    parser.add_argument(
        "--rate", type=float, default=100.0, help="sample rate in Hz (default: 100)"
    )
    parser.add_argument("--seed", type=int, default=0, help="random seed (default: 0)")
    parser.add_argument(
        "--format", choices=("npz", "csv"), default="npz", help="file type (default: npz)"
    )
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from nao_gpdm.datasets import save_motion
    from nao_gpdm.synth import MOTIONS, synthesize

    unknown = [m for m in args.motions if m not in MOTIONS]
    if unknown:
        raise ValueError(f"unknown motion(s) {unknown}; choose from {', '.join(MOTIONS)}")
    args.out.mkdir(parents=True, exist_ok=True)
    for name in args.motions or MOTIONS:
        motion = synthesize(name, n_frames=args.frames, rate_hz=args.rate, seed=args.seed)
        path = save_motion(motion, args.out / f"{name}.{args.format}")
        print(
            f"{path}: {motion.n_frames} frames x {len(motion.joint_names)} joints at {args.rate:g} Hz"
        )
    return 0
