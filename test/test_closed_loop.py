"""Closed loop through the node processes: the predictor takes over a walking sim and
keeps the gait going for 60 s.

``sim`` plays the first 85 frames of the shared Webots walk (25 Hz, as a
JointTrajectory) while the predictor, in ``continue`` mode, filters the sim's
``/joint_states``; then ``~/generate`` (std_srvs/SetBool) true makes the predictor
take over, and the sim follows the generated commands for 60 s; false stops it.
The model is the trainer's default configuration fitted on those 85 frames (second
order, with the correction, which generation does not use); through the sim's 40 ms
servo lag its rollout keeps the gait (measured here with the second-order default: period
ratio 0.996 and an amplitude ratio of at least 0.82 on every joint; 0.995-0.997 and 0.83
with the first-order one before).
What the sim did is judged against the training frames with
:func:`nao_gpdm.metrics.rollout_report` and :func:`nao_gpdm.metrics.dominant_period`:
the period within 5 %, an amplitude ratio of at least 0.8 on every joint that moves.
About 70 s.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip("rclpy")

sys.path.insert(0, str(Path(__file__).resolve().parent))
from ros_helpers import next_domain_id, node_command, ros_args, ros_process  # noqa: E402
from ros_probe import InProcessNode  # noqa: E402

from nao_gpdm.datasets import TrainingData, load_motion, prepare_training_data  # noqa: E402
from nao_gpdm.joints import BODY_JOINT_NAMES, limits_arrays  # noqa: E402
from nao_gpdm.metrics import dominant_period, rollout_report  # noqa: E402
from nao_gpdm.model_io import save_model  # noqa: E402
from nao_gpdm.training import TrainingConfig, train  # noqa: E402
from nao_gpdm.training_report import training_metadata  # noqa: E402

RATE_HZ = 25.0
TRAIN_FRAMES = 85
GENERATE_S = 60.0
DRIVE_S = 3.0  # the sim walks under the trajectory this long before the take-over
BLEND_S = 1.0
COMMANDS = "/predictor/next_joint_command"
VARIANCE = "/predictor/command_variance"
TRAJECTORY = "/joint_trajectory"
STATES = "/joint_states"
_NS = 1_000_000_000


@pytest.fixture(scope="module")
def walk(shared_data: Path) -> TrainingData:
    motion = load_motion(shared_data / "webots_nao" / "Forwards50.motion", rate_hz=RATE_HZ)
    # The paper's model as plain L-BFGS-B fits it (the GPDM's default optimiser): its
    # rollout on this walk keeps the cycle (period ratio 0.996, amplitude 0.961), which is
    # what generate mode is tested with here.
    config = replace(
        TrainingConfig.paper(optimizer="L-BFGS-B", n_restarts=0),
        rate_hz=RATE_HZ,
        joint_names=(),
        n_frames=TRAIN_FRAMES,
    )
    return prepare_training_data([motion], config)


@pytest.fixture(scope="module")
def model_path(walk: TrainingData, tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("loop") / "webots_walk.npz"
    return save_model(train(walk), path, metadata=training_metadata(walk))


class LoopProbe(InProcessNode):
    """Drives the sim with a trajectory, calls the service, records states and commands."""

    def __init__(self, domain_id: int) -> None:
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import JointState
        from std_srvs.srv import SetBool
        from trajectory_msgs.msg import JointTrajectory

        super().__init__(domain_id, "loop_probe")
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        self.received: dict[str, list[tuple[int, dict[str, float]]]] = {
            topic: [] for topic in (STATES, COMMANDS, VARIANCE)
        }
        self.subscriptions = [
            self.node.create_subscription(JointState, topic, self._recorder(topic), qos)
            for topic in self.received
        ]
        self.trajectory = self.node.create_publisher(JointTrajectory, TRAJECTORY, 10)
        self.generate = self.node.create_client(SetBool, "/predictor/generate")
        self.start()

    def _recorder(self, topic: str) -> Callable[[Any], None]:
        def record(message: Any) -> None:
            stamp = message.header.stamp.sec * _NS + message.header.stamp.nanosec
            with self._lock:
                self.received[topic].append((stamp, dict(zip(message.name, message.position))))

        return record

    def get(self, topic: str) -> list[tuple[int, dict[str, float]]]:
        with self._lock:
            return list(self.received[topic])

    def now_ns(self) -> int:
        return self.node.get_clock().now().nanoseconds

    def send_trajectory(self, names: tuple[str, ...], poses: np.ndarray) -> None:
        from builtin_interfaces.msg import Duration
        from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

        message = JointTrajectory(joint_names=list(names))  # stamp 0: from when it arrives
        for i, pose in enumerate(poses):
            sec, nanosec = divmod(int(round(i / RATE_HZ * _NS)), _NS)
            message.points.append(
                JointTrajectoryPoint(
                    positions=[float(v) for v in pose],
                    time_from_start=Duration(sec=sec, nanosec=nanosec),
                )
            )
        self.trajectory.publish(message)

    def request(self, data: bool, timeout: float = 10.0) -> Any:
        from std_srvs.srv import SetBool

        future = self.generate.call_async(SetBool.Request(data=data))
        deadline = time.monotonic() + timeout
        while not future.done():
            if time.monotonic() > deadline:
                raise TimeoutError(f"no answer from /predictor/generate ({data})")
            time.sleep(0.01)
        return future.result()


def _wait(what: str, condition: Callable[[], bool], timeout: float = 30.0) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            raise TimeoutError(f"timed out waiting for {what}")
        time.sleep(0.02)


def _on_grid(
    samples: list[tuple[int, dict[str, float]]], names: tuple[str, ...], times_ns: np.ndarray
) -> np.ndarray:
    """The samples' joints ``names`` interpolated at ``times_ns`` (the model's rate)."""
    stamps = np.array([stamp for stamp, _ in samples], dtype=float)
    values = np.array([[joints[n] for n in names] for _, joints in samples])
    return np.column_stack([np.interp(times_ns, stamps, values[:, j]) for j in range(len(names))])


def test_the_sim_keeps_walking_when_the_predictor_takes_over(
    model_path: Path, walk: TrainingData, shared_data: Path
) -> None:
    names = walk.joint_names
    data = walk.sequences[0]
    lower, upper, max_velocity = limits_arrays(names)
    # The sim stands in the walk's first pose (the joints the model lacks: their zero).
    motion = load_motion(shared_data / "webots_nao" / "Forwards50.motion", rate_hz=RATE_HZ)
    standing = dict(zip(motion.joint_names, motion.select(motion.joint_names)[0]))
    body_lower, body_upper, _ = limits_arrays(BODY_JOINT_NAMES)
    initial = np.clip([standing.get(n, 0.0) for n in BODY_JOINT_NAMES], body_lower, body_upper)
    sim_argv = node_command("sim") + ros_args(
        command_topic=COMMANDS,
        trajectory_topic=TRAJECTORY,
        initial_positions=[float(v) for v in initial],
    )
    predictor_argv = node_command("predictor") + ros_args(
        model=str(model_path), mode="continue", blend_s=BLEND_S, markers_period_s=0.0
    )
    domain = next_domain_id()
    probe = LoopProbe(domain)
    try:
        with (
            ros_process(sim_argv, domain, "sim") as sim,
            ros_process(predictor_argv, domain, "predictor") as predictor,
        ):
            assert probe.generate.wait_for_service(timeout_sec=30), predictor.output
            _wait("the sim", lambda: probe.trajectory.get_subscription_count() > 0)
            _wait("the sim's joint states", lambda: len(probe.get(STATES)) > 10)
            probe.send_trajectory(names, data)
            time.sleep(DRIVE_S)
            assert probe.get(COMMANDS) == [], "continue mode commanded before taking over"
            taken_over_ns = probe.now_ns()
            answer = probe.request(True)
            assert answer.success, (answer.message, predictor.output)
            time.sleep(GENERATE_S)
            stop_ns = probe.now_ns()
            answer = probe.request(False)
            assert answer.success, (answer.message, predictor.output)
            predictor.wait_for_line("holding the pose", timeout=BLEND_S + 5.0)
            time.sleep(0.5)  # the sim settles on the held command
            assert predictor.stop() == 0, predictor.output
            assert sim.stop() == 0, sim.output
    finally:
        probe.close()
    assert "Traceback" not in predictor.output, predictor.output

    states, commands, variances = probe.get(STATES), probe.get(COMMANDS), probe.get(VARIANCE)
    command_poses = np.array([[joints[n] for n in names] for _, joints in commands])
    # At the model's rate, each command moves no joint faster than its NAO limit: the
    # take-over and the stop included (25 Hz: 0.17-0.26 rad a step).
    assert len(commands) >= 0.95 * (GENERATE_S + BLEND_S) * RATE_HZ, len(commands)
    assert np.all(np.abs(np.diff(command_poses, axis=0)) <= max_velocity / RATE_HZ + 1e-9)
    assert np.all((command_poses >= lower) & (command_poses <= upper))
    # The take-over continues from where the sim was: within the gait's own step (and
    # the servo's lag of about one) of the sim's pose then.
    at_take_over = _on_grid(states, names, np.array([commands[0][0]], dtype=float))[0]
    gait_step = np.abs(np.diff(data, axis=0)).max(axis=0)
    jump = np.abs(command_poses[0] - at_take_over)
    assert np.all(jump <= 2.0 * gait_step + 0.02), dict(zip(names, jump))
    # The variance comes with every command: same joints, positive, finite.
    assert len(variances) == len(commands)
    variance = np.array([[joints[n] for n in names] for _, joints in variances])
    assert np.all(np.isfinite(variance) & (variance > 0))

    # 60 s of what the sim did, at the model's rate, against the training frames.
    grid = np.arange(taken_over_ns + _NS, stop_ns, _NS / RATE_HZ)
    walked = _on_grid(states, names, grid)
    report = rollout_report(walked, data)
    tail = walked[len(walked) // 2 :]
    period_ratio = dominant_period(tail) / dominant_period(data)
    amplitude = np.ptp(tail, axis=0) / np.ptp(data, axis=0)
    print(
        f"{len(commands)} commands; period ratio {period_ratio:.4f}; amplitude ratios "
        + ", ".join(f"{n} {a:.3f}" for n, a in zip(names, amplitude))
        + f"; report {report}"
    )
    assert report["settles"], report
    assert abs(report["period_ratio"] - 1.0) <= 0.05, report
    assert abs(period_ratio - 1.0) <= 0.05, period_ratio
    # Every joint here moves (the trainer dropped the two that do not).
    assert np.all(np.ptp(data, axis=0) > 0.05)
    assert np.all(amplitude >= 0.8), dict(zip(names, amplitude))

    # Stopped cleanly: the commands eased into the held one (the last change is 0.4 % of
    # the gap left), and the sim came to rest there.
    assert np.abs(command_poses[-1] - command_poses[-2]).max() < 0.01
    rest = _on_grid(states, names, np.linspace(states[-1][0] - 0.3 * _NS, states[-1][0], 10))
    assert np.ptp(rest, axis=0).max() <= 0.005  # a few encoder steps (0.0015 rad)
    np.testing.assert_allclose(rest[-1], command_poses[-1], atol=0.005)
