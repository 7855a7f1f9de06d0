"""``nao-gpdm import``: write a bag from a Webots ``.motion`` file or from the synthesiser.

Stamps start at the fixed epoch of :mod:`nao_gpdm.bag.convert` (2023-11-14 22:13:20
UTC), never the current time, so the same input always gives the same bytes; this is
how ``bags/`` is made (``bags/remake.py``).
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

DEFAULT_TOPIC = "/joint_states"


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "import",
        help="write a JointState bag from a Webots .motion file or a synthetic motion",
        description=(
            "Write a rosbag2 (MCAP) bag with one sensor_msgs/JointState per frame. Stamps "
            "start at a fixed epoch (2023-11-14 22:13:20 UTC), so the same input always "
            "gives the same bytes."
        ),
    )
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("--webots", type=Path, metavar="FILE", help="a Webots .motion file")
    source.add_argument("--synth", metavar="MOTION", help="a synthetic motion (nao-gpdm synth)")
    parser.add_argument("--frames", type=int, default=None, help="frames to synthesise (1000)")
    parser.add_argument("--seed", type=int, default=None, help="synthesiser seed (0)")
    parser.add_argument("--out", type=Path, required=True, metavar="DIR", help="new bag dir")
    parser.add_argument("--topic", default=DEFAULT_TOPIC, help=f"topic ({DEFAULT_TOPIC})")
    parser.add_argument("--rate", type=float, default=100.0, help="frame rate in Hz (100)")
    parser.set_defaults(func=run)


def import_synth(
    motion: str,
    out: str | os.PathLike[str],
    *,
    n_frames: int = 1000,
    seed: int = 0,
    rate_hz: float = 100.0,
    topic: str = DEFAULT_TOPIC,
) -> str:
    """Synthesise ``motion`` and write it as a bag at ``out``; returns a one-line report."""
    from nao_gpdm.bag.convert import write_motion_bag
    from nao_gpdm.synth import synthesize

    data = synthesize(motion, n_frames=n_frames, rate_hz=rate_hz, seed=seed)
    write_motion_bag(data, out, topic=topic, custom_data={"source": data.source})
    return _report(out, data.n_frames, len(data.joint_names), data.duration, topic)


def import_webots(
    path: str | os.PathLike[str],
    out: str | os.PathLike[str],
    *,
    rate_hz: float = 100.0,
    topic: str = DEFAULT_TOPIC,
) -> str:
    """Play a Webots ``.motion`` file at ``rate_hz`` and write it as a bag at ``out``."""
    from nao_gpdm.bag.convert import write_motion_bag
    from nao_gpdm.webots import read_webots_motion

    data = read_webots_motion(path).to_motion(rate_hz)
    # The file name, not its path, so the bag does not depend on where it was read.
    source = f"webots:{Path(path).name}"
    write_motion_bag(data, out, topic=topic, custom_data={"source": source})
    return _report(out, data.n_frames, len(data.joint_names), data.duration, topic)


def _report(out: object, n_frames: int, n_joints: int, duration: float, topic: str) -> str:
    return (
        f"wrote {out}: {n_frames} JointState messages ({n_joints} joints, {duration:.2f} s) "
        f"on {topic}"
    )


def run(args: argparse.Namespace) -> int:
    if args.webots is not None:
        if args.frames is not None or args.seed is not None:
            raise ValueError("--frames and --seed apply to --synth only")
        print(import_webots(args.webots, args.out, rate_hz=args.rate, topic=args.topic))
    else:
        frames = 1000 if args.frames is None else args.frames
        seed = 0 if args.seed is None else args.seed
        print(
            import_synth(
                args.synth,
                args.out,
                n_frames=frames,
                seed=seed,
                rate_hz=args.rate,
                topic=args.topic,
            )
        )
    return 0
