"""Every node ships a parameter file (config/<node>.yaml) and starts with it.

Node-specific start-up checks for the predictor, trainer and sim live in their own
tests; here: each file holds exactly its node's declared parameters, at their
defaults (but for the documented examples), and the recorder and player start with
theirs.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
import yaml

pytest.importorskip("rclpy")

sys.path.insert(0, str(Path(__file__).resolve().parent))
from ros_helpers import REPO_ROOT, next_domain_id, node_command, ros_process  # noqa: E402

from nao_gpdm.pipeline import INPUT_TOPIC  # noqa: E402
from nao_gpdm.shipped import shipped_bags  # noqa: E402

CONFIG = REPO_ROOT / "config"
NODES = ("recorder", "player", "trainer", "predictor", "sim")
# Parameters a node needs that have no default: the file gives an example.
EXAMPLES = {"player": {"bags"}, "trainer": {"bags", "output"}}
_ROS_OWN = ("use_sim_time", "start_type_description_service")


def _listed(node: str) -> dict:
    return yaml.safe_load((CONFIG / f"{node}.yaml").read_text())[node]["ros__parameters"]


def _declared(node: str, tmp_path: Path) -> dict:
    """The node's declared parameters and defaults, from an instance in this process."""
    import importlib

    import rclpy
    from rclpy.parameter import Parameter

    module = importlib.import_module(f"nao_gpdm.nodes.{node}")
    cls = next(
        value
        for name, value in vars(module).items()
        if name.endswith("Node") and isinstance(value, type) and value.__module__ == module.__name__
    )
    # Just enough for each node's constructor to succeed.
    overrides = {
        "recorder": [Parameter("output", value=str(tmp_path / "bag"))],
        "player": [Parameter("bags", value=[str(shipped_bags()[0])])],
    }[node]
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=next_domain_id())
    try:
        instance = cls(context=context, parameter_overrides=overrides)
        try:
            return {
                name: parameter.value
                for name, parameter in instance._parameters.items()
                if name not in _ROS_OWN
            }
        finally:
            if hasattr(instance, "close"):
                instance.close()
            instance.destroy_node()
    finally:
        context.try_shutdown()


@pytest.mark.parametrize("node", ("recorder", "player"))
def test_params_file_holds_the_declared_parameters_at_their_defaults(
    node: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    listed = _listed(node)
    declared = _declared(node, tmp_path)
    unset = {name for name, value in declared.items() if value is None}
    # Typed parameters without a default are either examples or left out (documented).
    assert set(listed) == (set(declared) - unset) | EXAMPLES.get(node, set())
    for name, value in listed.items():
        if name in EXAMPLES.get(node, ()) or name == "output":
            continue
        assert declared[name] == value, name


def test_every_node_has_a_params_file() -> None:
    for node in NODES:
        assert node in yaml.safe_load((CONFIG / f"{node}.yaml").read_text()), node


def test_recorder_and_player_start_with_their_params_files(tmp_path: Path) -> None:
    from nao_gpdm.bag.reader import bag_info

    domain = next_domain_id()
    bag = tmp_path / "recorded"
    recorder_argv = node_command("recorder") + [
        "--ros-args",
        "--params-file",
        str(CONFIG / "recorder.yaml"),
        "-p",
        f"output:={bag}",
    ]
    # The file's example bag, from its last half second (so the test is short).
    player_argv = node_command("player") + [
        "--ros-args",
        "--params-file",
        str(CONFIG / "player.yaml"),
        "-p",
        "start_offset:=9.5",
        "-p",
        "wait_for_subscribers:=1",
    ]
    with ros_process(recorder_argv, domain, "recorder") as recorder:
        recorder.wait_for_line("recording", timeout=30)
        with ros_process(player_argv, domain, "player") as player:
            assert player.wait(60) == 0, player.output
        recorder.wait_for_line(f"subscribed to {INPUT_TOPIC}", timeout=10)
        assert recorder.stop() == 0, recorder.output
    info = bag_info(bag)
    assert info.topic(INPUT_TOPIC).message_count == 50
