"""``nao-gpdm bag info|recover|check``: inspect, repair and vet rosbag2 (MCAP) bags."""

from __future__ import annotations

import argparse
from pathlib import Path


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("bag", help="inspect, recover or check rosbag2 bags")
    actions = parser.add_subparsers(dest="bag_command", required=True, metavar="ACTION")

    info = actions.add_parser("info", help="what `ros2 bag info` prints, plus offered QoS")
    info.add_argument("path", type=Path, metavar="BAG", help="bag directory or .mcap file")
    info.set_defaults(func=run_info)

    recover = actions.add_parser(
        "recover", help="complete a bag left by a killed recorder (salvage complete chunks)"
    )
    recover.add_argument("path", type=Path, metavar="DIR", help="bag directory")
    recover.add_argument(
        "--keep-original", action="store_true", help="keep each rewritten file as <file>.orig"
    )
    recover.set_defaults(func=run_recover)

    check = actions.add_parser(
        "check", help="load JointState data as for training and report what is unusable"
    )
    check.add_argument("paths", type=Path, nargs="+", metavar="BAG")
    check.add_argument("--topic", default="/joint_states")
    check.add_argument(
        "--rate",
        type=float,
        default=0.0,
        help="resampling rate in Hz (default 0: the rate the bag was recorded at)",
    )
    check.add_argument(
        "--max-gap",
        type=float,
        default=None,
        help="longest step bridged, in s (default: 0.1, or three frames where that is longer)",
    )
    check.add_argument("--joints", nargs="+", default=None, help="joint names (default: all)")
    check.set_defaults(func=run_check)


def run_info(args: argparse.Namespace) -> int:
    from nao_gpdm.bag.info import bag_info_text

    print(bag_info_text(args.path), end="")
    return 0


def run_recover(args: argparse.Namespace) -> int:
    from nao_gpdm.bag.recovery import recover_bag

    report = recover_bag(args.path, keep_original=args.keep_original)
    print(report.summary())
    return 0


def run_check(args: argparse.Namespace) -> int:
    from nao_gpdm.bag.dataset import load_joint_states

    dataset = load_joint_states(
        args.paths,
        topic=args.topic,
        joint_names=args.joints,
        rate_hz=args.rate,
        max_gap_s=args.max_gap,
    )
    print(dataset.summary())
    return 0 if dataset.segments else 1
