"""``nao-gpdm record``: run the recorder node (:mod:`nao_gpdm.nodes.recorder`)."""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import sys
from pathlib import Path
from types import ModuleType
from typing import Any

import nao_gpdm

NODES_PACKAGE = "nao_gpdm.nodes"


def import_node_module(name: str) -> ModuleType:
    """``nao_gpdm.nodes.<name>``, installed or straight from the source tree."""
    ensure_nodes_package()
    return importlib.import_module(f"{NODES_PACKAGE}.{name}")


def ensure_nodes_package() -> None:
    """Make ``nao_gpdm.nodes`` importable, installed or not.

    Installed, ``nodes/`` is the subpackage ``nao_gpdm.nodes`` (setup.py's
    package_dir); in a source tree that was never installed it is registered
    under that name here, so the nodes run the same way in both.
    """
    if NODES_PACKAGE in sys.modules or importlib.util.find_spec(NODES_PACKAGE) is not None:
        return
    nodes_dir = Path(nao_gpdm.__file__).resolve().parent.parent / "nodes"
    init = nodes_dir / "__init__.py"
    if not init.is_file():
        raise ModuleNotFoundError(
            f"{NODES_PACKAGE} is not installed and {nodes_dir} is not a source tree's nodes/",
            name=NODES_PACKAGE,
        )
    spec = importlib.util.spec_from_file_location(
        NODES_PACKAGE, init, submodule_search_locations=[str(nodes_dir)]
    )
    assert spec is not None and spec.loader is not None
    package = importlib.util.module_from_spec(spec)
    sys.modules[NODES_PACKAGE] = package
    spec.loader.exec_module(package)
    nao_gpdm.nodes = package  # type: ignore[attr-defined]


def yaml_parameter(name: str, value: Any) -> list[str]:
    """``-p name:=value`` with the value spelled so rcl's YAML parser keeps its type."""
    return ["-p", f"{name}:={_yaml(value)}"]


def _yaml(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (list, tuple)):
        return "[" + ",".join(_yaml(item) for item in value) + "]"
    if isinstance(value, str):
        # Quoted, so "123" or "true" stay strings.
        return "'" + value.replace("'", "''") + "'"
    if isinstance(value, (int, float)):
        return repr(value)
    raise TypeError(f"cannot pass {type(value).__name__} as a ROS parameter")


def ros_argv(program: str, parameters: dict[str, Any], extra: list[str] | None = None) -> list[str]:
    """The argv a node's ``main`` takes: program, then ``--ros-args -p ...``."""
    argv = [program, "--ros-args"]
    for name, value in parameters.items():
        argv += yaml_parameter(name, value)
    return argv + list(extra or [])


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "record",
        help="record topics into a crash-safe rosbag2 (MCAP) bag",
        description="Record ROS 2 topics into a rosbag2 bag (MCAP) until SIGINT/SIGTERM. "
        "A SIGKILL loses at most --flush-interval of data; `nao-gpdm bag recover` "
        "completes such a bag.",
    )
    parser.add_argument(
        "output", nargs="?", default="", help="bag directory to create (must not exist)"
    )
    parser.add_argument(
        "-t",
        "--topics",
        nargs="+",
        default=["/joint_states"],
        help="topics to record (default: /joint_states)",
    )
    parser.add_argument(
        "--qos-reliability",
        choices=("reliable", "best_effort"),
        default="reliable",
        help="subscription reliability; reliable falls back to best effort for "
        "best-effort-only publishers (default: reliable)",
    )
    parser.add_argument("--qos-depth", type=int, default=1000, help="history depth (1000)")
    parser.add_argument(
        "--max-bag-size", type=int, default=0, help="split at this many bytes (0: never)"
    )
    parser.add_argument(
        "--max-bag-duration", type=float, default=0.0, help="split after this many s (0: never)"
    )
    parser.add_argument(
        "--flush-interval", type=float, default=0.1, help="s of data a SIGKILL may lose (0.1)"
    )
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    recorder = import_node_module("recorder")
    parameters = {
        "output": args.output,
        "topics": list(args.topics),
        "qos_reliability": args.qos_reliability,
        "qos_depth": args.qos_depth,
        "max_bag_size": args.max_bag_size,
        "max_bag_duration": float(args.max_bag_duration),
        "flush_interval": float(args.flush_interval),
    }
    return int(recorder.main(ros_argv("nao-gpdm record", parameters)))
