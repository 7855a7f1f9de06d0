"""``nao-gpdm play``: run the player node (:mod:`nao_gpdm.nodes.player`)."""

from __future__ import annotations

import argparse

from nao_gpdm.ros_params import ros_args


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "play",
        help="replay rosbag2 (MCAP) bags at their recorded timing",
        description="Publish the messages of one or more bags with their recorded types, "
        "QoS and timing; ends at the end of the bags unless --loop.",
    )
    parser.add_argument("bags", nargs="+", help="bag directories or .mcap files")
    parser.add_argument("--topics", nargs="+", default=[], help="only these topics")
    parser.add_argument("-r", "--rate", type=float, default=1.0, help="speed multiplier (1.0)")
    parser.add_argument("-l", "--loop", action="store_true", help="play again at the end")
    parser.add_argument(
        "--start-offset", type=float, default=0.0, help="s of the beginning to skip (0)"
    )
    parser.add_argument(
        "--remap", nargs="+", default=[], metavar="FROM:=TO", help="publish topics renamed"
    )
    parser.add_argument(
        "--restamp", action="store_true", help="set header.stamp to the time of publishing"
    )
    parser.add_argument(
        "--wait-for-subscribers",
        type=int,
        default=0,
        metavar="N",
        help="wait until every topic has N subscribers before playing (0: do not wait)",
    )
    parser.add_argument(
        "--wait-timeout", type=float, default=10.0, help="s to wait for subscribers (10)"
    )
    parser.add_argument(
        "--qos-depth", type=int, default=1000, help="history depth when the bag has none"
    )
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from nao_gpdm.nodes import player

    parameters = {
        "bags": list(args.bags),
        "rate": float(args.rate),
        "loop": bool(args.loop),
        "start_offset": float(args.start_offset),
        "restamp": bool(args.restamp),
        "wait_for_subscribers": args.wait_for_subscribers,
        "wait_for_subscribers_timeout": float(args.wait_timeout),
        "qos_depth": args.qos_depth,
    }
    # An empty list has no type on the command line; leaving it out means "none".
    if args.topics:
        parameters["topics"] = list(args.topics)
    if args.remap:
        parameters["remap"] = list(args.remap)
    return player.main(["nao-gpdm play", *ros_args(**parameters)])
