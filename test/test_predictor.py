"""The predictor node as a separate process over real DDS on loopback.

A small rclpy node in the test process (its own context and domain id) publishes
JointStates and records every output. The node's numbers are compared with a
:class:`LatentFilter` run here on the same poses (the core's numerics are checked
against it in test_streaming.py), clipped to :func:`limits_arrays`.
"""

from __future__ import annotations

import argparse
import math
import re
import signal
import subprocess
import sys
import time
from contextlib import ExitStack
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip("rclpy")

from ros_helpers import (  # noqa: E402
    REPO_ROOT,
    next_domain_id,
    node_command,
    ros_args,
    ros_process,
)
from ros_probe import InProcessNode  # noqa: E402

from nao_gpdm.gpdm import GPDM  # noqa: E402
from nao_gpdm.joints import DEFAULT_JOINT_NAMES, limits_arrays  # noqa: E402
from nao_gpdm.model_io import load_model, save_model  # noqa: E402
from nao_gpdm.online import LatentFilter  # noqa: E402
from nao_gpdm.synth import synthesize  # noqa: E402

EX_USAGE, EX_DATAERR, EX_NOINPUT = 64, 65, 66
PARAMS_YAML = REPO_ROOT / "config" / "predictor.yaml"
NAMES = list(DEFAULT_JOINT_NAMES)
STEP_NS = 10_000_000
HORIZON = 10  # the params file's
_NS = 1_000_000_000


def _ns(stamp: Any) -> int:
    return stamp.sec * _NS + stamp.nanosec


class Probe(InProcessNode):
    """Publishes JointStates and records the predictor's outputs, spinning in a thread.

    ``prefixes`` are the node namespaces of the ``~/`` topics (``/predictor`` by default).
    """

    def __init__(self, domain_id: int, prefixes: tuple[str, ...] = ("/predictor",)) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import PointStamped
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import JointState
        from trajectory_msgs.msg import JointTrajectory
        from visualization_msgs.msg import MarkerArray

        super().__init__(domain_id, "predictor_probe")
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        self.states = self.node.create_publisher(JointState, "/joint_states", qos)
        topics: list[tuple[str, type]] = [("/diagnostics", DiagnosticArray)]
        for prefix in prefixes:
            topics += [
                (f"{prefix}/next_joint_command", JointState),
                (f"{prefix}/trajectory", JointTrajectory),
                (f"{prefix}/latent", PointStamped),
                (f"{prefix}/next_latent", PointStamped),
                (f"{prefix}/latent_state", JointState),
                (f"{prefix}/next_latent_state", JointState),
                (f"{prefix}/markers", MarkerArray),
            ]
        for topic, msgtype in topics:
            self.keep(msgtype, topic, qos)
        self.start()

    def send(self, names: list[str], positions: Any, stamp_ns: int) -> None:
        from sensor_msgs.msg import JointState

        message = JointState()
        message.header.stamp.sec, message.header.stamp.nanosec = divmod(stamp_ns, _NS)
        message.name = list(names)
        message.position = [float(p) for p in positions]
        self.states.publish(message)


def _diagnostic_values(array: Any) -> dict[str, str]:
    (status,) = [s for s in array.status if s.name.endswith(": prediction")]
    return {kv.key: kv.value for kv in status.values}


def _predictor(model: Path, *parameters: str, **overrides: object) -> list[str]:
    """predictor --ros-args --params-file config/predictor.yaml -p model:=... -p ..."""
    argv = node_command("predictor") + ["--ros-args", "--params-file", str(PARAMS_YAML)]
    return argv + ros_args(model=str(model), **overrides)[1:] + list(parameters)


def test_filter_mode_outputs_and_bad_inputs(tiny_model_path: Path, tiny_walk: np.ndarray) -> None:
    model = load_model(tiny_model_path)
    lower, upper, _ = limits_arrays(NAMES)
    reference = LatentFilter(model, horizon=HORIZON)
    expected: dict[int, Any] = {}  # input stamp -> the reference's FilterStep

    domain = next_domain_id()
    probe = Probe(domain)
    try:
        # A deeper input queue than the file's 100, so that the burst below is lossless
        # (with KEEP_LAST 100 a slow node keeps the newest 100) and every prediction
        # can be checked against the reference.
        argv = _predictor(tiny_model_path, diagnostics_period_s=0.25, qos_depth=1000)
        with ros_process(argv, domain, "predictor") as node:
            node.wait_for_line("filter: model")
            probe.wait_matched("the predictor to match the probe", probe.states)
            probe.wait_for("diagnostics", lambda: len(probe.get("/diagnostics")) > 0)
            waiting = probe.get("/diagnostics")[0]
            assert "waiting for input on /joint_states" in waiting.status[0].message
            t0 = probe.node.get_clock().now().nanoseconds // STEP_NS * STEP_NS

            def stamp(k: int) -> int:
                return t0 + k * STEP_NS

            # -- good inputs, at the model's rate ---------------------------------------
            for k in range(40):
                probe.send(NAMES, tiny_walk[200 + k], stamp(k))
                expected[stamp(k)] = reference.step(tiny_walk[200 + k])
                time.sleep(0.01)
            # -- bad and odd inputs, each kind twice --------------------------------------
            pose = tiny_walk[240]
            probe.send(NAMES, np.full(len(NAMES), np.nan), stamp(40))  # too few joints
            probe.send(NAMES, np.full(len(NAMES), np.nan), stamp(41))
            probe.send(NAMES, pose[:20], stamp(42))  # 23 names, 20 positions
            probe.send(NAMES, pose[:20], stamp(43))
            probe.send(NAMES, pose, stamp(39))  # the last accepted stamp again
            probe.send(NAMES, pose, stamp(39))
            probe.send(NAMES, pose, stamp(30))  # before the last accepted one
            probe.send(NAMES, pose, stamp(31))
            gone = NAMES.index("HeadYaw")
            for k in (44, 45, 46):  # HeadYaw not sent: predicted from the rest
                values = tiny_walk[200 + k]
                probe.send(NAMES[:gone] + NAMES[gone + 1 :], np.delete(values, gone), stamp(k))
                with_nan = values.copy()
                with_nan[gone] = np.nan
                # the bad ones at 40-43 were dropped: 44 is five model steps after 39
                expected[stamp(k)] = reference.step(with_nan, steps=5 if k == 44 else 1)
            rng = np.random.default_rng(5)
            extra = ["RHand", "LHand", "RHipYawPitch"]
            for k in (47, 48, 49):  # reordered, with joints the model does not have
                order = rng.permutation(len(NAMES) + len(extra))
                names = np.array(NAMES + extra)[order].tolist()
                values = np.concatenate([tiny_walk[200 + k], [0.5, 0.5, tiny_walk[200 + k][7]]])[
                    order
                ]
                probe.send(names, values, stamp(k))
                expected[stamp(k)] = reference.step(tiny_walk[200 + k])
            time.sleep(0.2)
            # -- a burst of 200 at once, then one more -----------------------------------
            for k in range(50, 250):
                probe.send(NAMES, tiny_walk[200 + k % 200], stamp(k))
                expected[stamp(k)] = reference.step(tiny_walk[200 + k % 200])
            probe.send(NAMES, tiny_walk[250], stamp(250))
            expected[stamp(250)] = reference.step(tiny_walk[250])
            command = "/predictor/next_joint_command"
            probe.wait_for(
                "the prediction after the burst",
                lambda: any(
                    _ns(m.header.stamp) == stamp(250) + STEP_NS for m in probe.get(command)
                ),
                timeout=30,
            )

            def final_diagnostics() -> dict[str, str] | None:
                for array in reversed(probe.get("/diagnostics")):
                    values = _diagnostic_values(array)
                    if int(values["outputs"]) == len(probe.get(command)):
                        return values
                return None

            probe.wait_for("diagnostics counting every output", lambda: final_diagnostics())
            diagnostics = final_diagnostics()
            assert diagnostics is not None
            assert node.popen.poll() is None, "the predictor died"
            assert node.stop(signal.SIGINT, timeout=15) == 0, node.output
        output = node.output
    finally:
        probe.close()

    # -- every accepted input got each output, with the reference's numbers --------------
    commands = {_ns(m.header.stamp): m for m in probe.get("/predictor/next_joint_command")}
    trajectories = {_ns(m.header.stamp): m for m in probe.get("/predictor/trajectory")}
    latents = {_ns(m.header.stamp): m for m in probe.get("/predictor/latent")}
    next_latents = {_ns(m.header.stamp): m for m in probe.get("/predictor/next_latent")}
    latent_states = {_ns(m.header.stamp): m for m in probe.get("/predictor/latent_state")}
    for input_stamp, step in expected.items():
        message = commands[input_stamp + STEP_NS]
        assert list(message.name) == NAMES
        positions = np.array(message.position)
        np.testing.assert_allclose(
            positions, np.clip(step.next_pose, lower, upper), rtol=0, atol=1e-9
        )
        trajectory = trajectories[input_stamp]
        assert list(trajectory.joint_names) == NAMES
        assert len(trajectory.points) == HORIZON
        for i, point in enumerate(trajectory.points):
            assert _ns(point.time_from_start) == (i + 1) * STEP_NS
        points = np.array([p.positions for p in trajectory.points])
        np.testing.assert_allclose(points, np.clip(step.horizon, lower, upper), rtol=0, atol=1e-9)
        np.testing.assert_array_equal(points[0], positions)
        latent = latents[input_stamp]
        assert latent.header.frame_id == "nao_gpdm_latent"
        np.testing.assert_allclose(
            [latent.point.x, latent.point.y, latent.point.z], step.latent, rtol=0, atol=1e-9
        )
        ahead = next_latents[input_stamp + STEP_NS].point
        np.testing.assert_allclose([ahead.x, ahead.y, ahead.z], step.next_latent, atol=1e-9)
        state = latent_states[input_stamp]
        assert list(state.name) == ["latent_0", "latent_1", "latent_2"]
        np.testing.assert_allclose(state.position, step.latent, rtol=0, atol=1e-9)
    # Nothing was predicted for the dropped inputs (their stamps 40..43 never appear).
    assert not {stamp(k) for k in range(40, 44)} & set(trajectories)
    for message in commands.values():
        positions = np.array(message.position)
        assert np.all((positions >= lower) & (positions <= upper))
    assert len(commands) == len(trajectories) == len(expected) == 40 + 6 + 201
    print(f"diagnostics at the end: {diagnostics}")

    # -- diagnostics count the drops; inputs = outputs + dropped -----------------------
    assert int(diagnostics["dropped_too_few_joints"]) == 2
    assert int(diagnostics["dropped_malformed"]) == 2
    assert int(diagnostics["dropped_duplicate_stamp"]) == 2
    assert int(diagnostics["dropped_out_of_order"]) == 2
    assert int(diagnostics["dropped"]) == 8
    assert int(diagnostics["inputs"]) == int(diagnostics["outputs"]) + 8
    assert int(diagnostics["outputs"]) == len(commands)
    assert int(diagnostics["filter_resets"]) == 0
    assert float(diagnostics["compute_p99_ms"]) >= float(diagnostics["compute_p50_ms"]) > 0
    assert diagnostics["mode"] == "filter"

    # -- each problem kind logged once ---------------------------------------------------
    for reason in ("too_few_joints", "malformed", "duplicate_stamp", "out_of_order"):
        lines = [line for line in output.splitlines() if f"dropped a message ({reason})" in line]
        assert len(lines) == 1, (reason, output)
    assert "23 names but 20 positions" in output
    missing = [line for line in output.splitlines() if "input lacks model joint(s)" in line]
    assert len(missing) == 1 and "HeadYaw" in missing[0]
    summary = re.search(r"(\d+) inputs, (\d+) predictions, (\d+) dropped", output)
    assert summary is not None, output
    assert summary.groups() == (diagnostics["inputs"], diagnostics["outputs"], "8")

    # -- markers: the training trajectory, the current point, the horizon --------------
    markers = probe.get("/predictor/markers")
    assert markers, "no markers"
    spaces = {m.ns: m for m in markers[-1].markers}
    assert set(spaces) == {"training", "current", "horizon"}
    assert len(spaces["training"].points) == 200
    assert len(spaces["horizon"].points) == HORIZON + 1


#: Generated poses compared value for value with the rollout computed here.
COMPARED_STEPS = 300


def _rollout_poses(model: GPDM, start: np.ndarray, steps: int) -> np.ndarray:
    lower, upper, _ = limits_arrays(NAMES)
    return np.clip(model.latent_to_pose(model.rollout(start, steps)), lower, upper)


def test_generate_mode_publishes_the_rollout_at_the_model_rate(tiny_model_path: Path) -> None:
    model = load_model(tiny_model_path)
    # Both wait for the probe (wait_for_subscribers), so it sees every generated pose.
    steps = 300
    start = model.latent_[50]
    domain = next_domain_id()
    probe = Probe(domain, prefixes=("/predictor", "/generator_b"))
    try:
        given = _predictor(
            tiny_model_path,
            mode="generate",
            generate_steps=steps,
            start_latent=start.tolist(),
            wait_for_subscribers=1,
        )
        default = _predictor(
            tiny_model_path, "-r", "__node:=generator_b", mode="generate", wait_for_subscribers=1
        )
        with ExitStack() as stack:
            node = stack.enter_context(ros_process(given, domain, "generator"))
            other = stack.enter_context(ros_process(default, domain, "generator_b"))
            node.wait_for_line(f"generated {steps} poses", timeout=30)
            time.sleep(0.5)
            count = len(probe.get("/predictor/next_joint_command"))
            time.sleep(0.3)
            assert len(probe.get("/predictor/next_joint_command")) == count  # it stopped
            assert node.popen.poll() is None and other.popen.poll() is None
            assert node.stop(signal.SIGINT) == 0, node.output
            assert other.stop(signal.SIGINT) == 0, other.output
    finally:
        probe.close()

    for prefix, first, limit in (("/predictor", start, steps), ("/generator_b", None, None)):
        messages = probe.get(f"{prefix}/next_joint_command")
        assert len(messages) >= 30, prefix
        received = np.array([m.position for m in messages])
        assert list(messages[0].name) == NAMES
        n = limit if limit is not None else len(messages) + 400
        expected = _rollout_poses(model, model.latent_[0] if first is None else first, n)
        # The first command is the first step of the rollout: nothing went out unheard.
        offset = int(np.argmin(np.abs(expected - received[0]).max(axis=1)))
        assert offset == 1, (prefix, offset)
        # The default generator runs until the test stops it, and this tiny model's
        # rollout leaves the training latents at step 491, where generate mode eases out
        # into a held pose instead (a slow CI run got that far): the values are compared
        # over the first COMPARED_STEPS, before that.
        compared = min(len(received), COMPARED_STEPS)
        np.testing.assert_allclose(
            received[:compared], expected[offset : offset + compared], rtol=0, atol=1e-9
        )
        if limit is not None:
            assert offset + len(received) - 1 == limit  # the last one is step N
        stamps = np.array([_ns(m.header.stamp) for m in messages])
        intervals_ms = np.diff(stamps) / 1e6
        print(
            f"{prefix}: {len(messages)} commands, interval median {np.median(intervals_ms):.2f} ms"
        )
        assert abs(np.median(intervals_ms) - 10.0) < 1.5
        latents = probe.get(f"{prefix}/latent")
        assert len(latents) >= 30


def test_exit_codes_for_bad_models_and_parameters(tiny_model_path: Path, tmp_path: Path) -> None:
    corrupt = tmp_path / "corrupt.npz"
    corrupt.write_bytes(tiny_model_path.read_bytes()[: tiny_model_path.stat().st_size // 2])
    source = synthesize("hand_wave", 120, 100.0, seed=1).select(DEFAULT_JOINT_NAMES)
    foreign = save_model(
        GPDM(n_outer=1, n_inner=2).fit(source, [f"joint{i}" for i in range(len(NAMES))]),
        tmp_path / "foreign.npz",
        metadata={"rate_hz": 100.0},
    )
    cases = {
        "missing": (_predictor(tmp_path / "nope.npz"), EX_NOINPUT, "nope.npz: no such model"),
        "corrupt": (_predictor(corrupt), EX_NOINPUT, "truncated or corrupt"),
        "mode": (_predictor(tiny_model_path, mode="bogus"), EX_USAGE, "mode must be one of"),
        "horizon": (_predictor(tiny_model_path, horizon=0), EX_USAGE, "horizon must be >= 1"),
        "foreign": (_predictor(foreign), EX_DATAERR, "joint0"),
        "params file": (
            node_command("predictor") + ["--ros-args", "--params-file", str(tmp_path / "no.yaml")],
            EX_USAGE,
            "--params-file",
        ),
    }
    domain = next_domain_id()
    with ExitStack() as stack:
        running = {
            name: stack.enter_context(ros_process(argv, domain, name))
            for name, (argv, _, _) in cases.items()
        }
        for name, node in running.items():
            _, code, text = cases[name]
            assert node.wait(timeout=60) == code, (name, node.output)
            assert text in node.output, (name, node.output)
            assert "Traceback" not in node.output, (name, node.output)


def test_predict_command_help_and_missing_model(tmp_path: Path) -> None:
    cli = [sys.executable, "-m", "nao_gpdm.cli", "predict"]
    done = subprocess.run([*cli, "--help"], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    for option in ("--horizon", "--mode", "--start-latent", "--steps", "--params-file", "model"):
        assert option in done.stdout
    with ros_process([*cli, str(tmp_path / "absent.npz")], next_domain_id(), "cli") as proc:
        code = proc.wait(timeout=60)
    assert code != 0
    assert code == EX_NOINPUT, proc.output
    assert "absent.npz: no such model file" in proc.output


def test_predict_command_passes_only_the_options_given() -> None:
    from nao_gpdm.cli import build_parser
    from nao_gpdm.commands.predict import predictor_argv

    def argv(*words: str) -> list[str]:
        args = build_parser().parse_args(["predict", *words])
        assert isinstance(args, argparse.Namespace)
        return predictor_argv(args)

    assert argv("walk.npz") == ["nao-gpdm predict", "--ros-args", "-p", "model:='walk.npz'"]
    full = argv(
        "walk.npz",
        "--params-file",
        "config/predictor.yaml",
        "--mode",
        "generate",
        "--start-latent",
        "1",
        "2.5",
        "-3",
        "--steps",
        "7",
        "--horizon",
        "4",
        "--rate-hz",
        "50",
        "--topic",
        "/nao/joint_states",
        "--no-clamp",
        "--best-effort",
    )
    # The file first: the -p options after it win.
    assert full[:4] == ["nao-gpdm predict", "--ros-args", "--params-file", "config/predictor.yaml"]
    pairs = dict(item.split(":=", 1) for item in full[4:] if item != "-p")
    assert pairs == {
        "model": "'walk.npz'",
        "mode": "'generate'",
        "start_latent": "[1.0,2.5,-3.0]",
        "generate_steps": "7",
        "horizon": "4",
        "rate_hz": "50.0",
        "joint_states_topic": "'/nao/joint_states'",
        "clamp": "false",
        "input_reliability": "'best_effort'",
    }
    assert math.isclose(float(pairs["rate_hz"]), 50.0)
