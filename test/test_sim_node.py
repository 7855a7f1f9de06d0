"""The sim node as a separate process over real DDS on loopback.

A small rclpy node in the test process (its own context and domain id) sends
the commands and records ``/joint_states``; the responses are compared with
the first-order lag's closed form and scipy's simulation of it, not with the
servo code.
"""

from __future__ import annotations

import math
import signal
import time
from collections.abc import Iterator
from contextlib import ExitStack
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rclpy")

import yaml  # noqa: E402
from ros_helpers import (  # noqa: E402
    REPO_ROOT,
    RosProcess,
    next_domain_id,
    node_command,
    ros_args,
    ros_process,
)
from ros_probe import InProcessNode  # noqa: E402
from scipy import signal as scipy_signal  # noqa: E402

from nao_gpdm.joints import BODY_JOINT_NAMES, JOINT_LIMITS  # noqa: E402

EX_USAGE = 64
STEP = 2 * math.pi / 4096  # the NAO's 12-bit encoders
SIM_YAML = REPO_ROOT / "config" / "sim.yaml"


@dataclass(frozen=True)
class Sample:
    stamp_s: float  # header.stamp (ROS time, s)
    names: tuple[str, ...]
    positions: np.ndarray
    velocities: np.ndarray


class Probe(InProcessNode):
    """Publishes commands and records joint states, spinning in a background thread."""

    def __init__(self, domain_id: int, command_topic: str, trajectory_topic: str) -> None:
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import JointState
        from trajectory_msgs.msg import JointTrajectory

        super().__init__(domain_id, "sim_probe")
        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        self.commands = self.node.create_publisher(JointState, command_topic, qos)
        self.trajectories = self.node.create_publisher(JointTrajectory, trajectory_topic, qos)
        self.samples: list[Sample] = []
        self.node.create_subscription(JointState, "/joint_states", self._on_state, qos)
        self.start()

    def _on_state(self, message) -> None:  # noqa: ANN001
        stamp = message.header.stamp.sec + message.header.stamp.nanosec * 1e-9
        sample = Sample(
            stamp,
            tuple(message.name),
            np.array(message.position, dtype=float),
            np.array(message.velocity, dtype=float),
        )
        with self._lock:
            self.samples.append(sample)

    def now_s(self) -> float:
        return self.node.get_clock().now().nanoseconds * 1e-9

    def wait_connected(self, timeout: float = 20.0) -> None:
        """Until the sim's states arrive and it subscribes to both command topics."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if (
                self.samples
                and self.commands.get_subscription_count() >= 1
                and self.trajectories.get_subscription_count() >= 1
            ):
                return
            time.sleep(0.02)
        raise TimeoutError("the sim did not connect")

    def since(self, stamp_s: float) -> list[Sample]:
        with self._lock:
            return [s for s in self.samples if s.stamp_s >= stamp_s]

    def send_command(self, names: list[str], positions: list[float]) -> None:
        from sensor_msgs.msg import JointState

        message = JointState()
        message.header.stamp = self.node.get_clock().now().to_msg()
        message.name = names
        message.position = positions
        self.commands.publish(message)

    def send_trajectory(
        self, names: list[str], times: list[float], points: list[list[float]], start_s: float
    ) -> None:
        from builtin_interfaces.msg import Duration, Time
        from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

        message = JointTrajectory()
        sec = math.floor(start_s)
        message.header.stamp = Time(sec=sec, nanosec=int(round((start_s - sec) * 1e9)))
        message.joint_names = names
        for t, positions in zip(times, points):
            point = JointTrajectoryPoint()
            point.positions = [float(p) for p in positions]
            whole = math.floor(t)
            point.time_from_start = Duration(sec=whole, nanosec=int(round((t - whole) * 1e9)))
            message.points.append(point)
        self.trajectories.publish(message)


@pytest.fixture
def loopback(monkeypatch: pytest.MonkeyPatch) -> None:
    """The in-process rclpy node must stay on loopback too (read at context init)."""
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    monkeypatch.delenv("ROS_STATIC_PEERS", raising=False)


@pytest.fixture
def sim_run(loopback: None) -> Iterator:
    """``start(params_file=None, **parameters)`` -> (sim process, probe), ended afterwards."""
    with ExitStack() as stack:

        def start(
            params_file: Path | None = None, **parameters: object
        ) -> tuple[RosProcess, Probe]:
            domain = next_domain_id()
            parameters.setdefault("command_topic", "/test/command")
            parameters.setdefault("trajectory_topic", "/test/trajectory")
            # A later override wins, so -p values come after the file.
            files = ["--params-file", str(params_file)] if params_file else []
            argv = node_command("sim") + ["--ros-args", *files, *ros_args(**parameters)[1:]]
            sim = stack.enter_context(ros_process(argv, domain, "sim"))
            sim.wait_for_line("publishing /joint_states")
            probe = Probe(
                domain, str(parameters["command_topic"]), str(parameters["trajectory_topic"])
            )
            stack.callback(probe.close)
            probe.wait_connected()
            return sim, probe

        yield start


def _initial_pose() -> np.ndarray:
    """Zeros clamped into the limits, on the encoder grid (kept inside the limits)."""
    lower = np.array([JOINT_LIMITS[n].lower for n in BODY_JOINT_NAMES])
    upper = np.array([JOINT_LIMITS[n].upper for n in BODY_JOINT_NAMES])
    pose = np.clip(0.0, lower, upper)
    grid = np.clip(np.round(pose / STEP), np.ceil(lower / STEP), np.floor(upper / STEP))
    return grid * STEP


def _joint(name: str) -> int:
    return BODY_JOINT_NAMES.index(name)


def test_params_file_starts_and_publishes_quantised_states_at_100_hz(sim_run) -> None:
    sim, probe = sim_run(SIM_YAML)
    assert "time constant 40 ms" in sim.output  # the file's value
    start = probe.now_s()
    time.sleep(2.0)
    samples = probe.since(start)
    stamps = np.array([s.stamp_s for s in samples])
    rate = (len(stamps) - 1) / (stamps[-1] - stamps[0])
    intervals_ms = np.diff(stamps) * 1000
    print(
        f"{len(samples)} states, rate {rate:.2f} Hz, interval median "
        f"{np.median(intervals_ms):.2f} ms, p99 {np.percentile(intervals_ms, 99):.2f} ms"
    )
    assert 97.0 < rate < 103.0
    assert abs(np.median(intervals_ms) - 10.0) < 1.0
    assert abs(stamps[-1] - probe.now_s()) < 0.5  # stamped with the current time
    for sample in samples:
        assert sample.names == BODY_JOINT_NAMES
        np.testing.assert_allclose(sample.positions, _initial_pose(), atol=1e-12)
        np.testing.assert_array_equal(sample.velocities, 0.0)
    assert sim.stop(signal.SIGINT) == 0, sim.output
    assert "stopped after" in sim.output


def test_params_file_lists_every_parameter_with_its_default(loopback: None) -> None:
    import rclpy

    from nao_gpdm.nodes.sim import SimNode

    listed = yaml.safe_load(SIM_YAML.read_text())["sim"]["ros__parameters"]
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=next_domain_id())
    try:
        node = SimNode(context=context)
        try:
            declared = {
                name: parameter.value
                for name, parameter in node._parameters.items()
                if name not in ("use_sim_time", "start_type_description_service")
            }
        finally:
            node.destroy_node()
    finally:
        context.try_shutdown()
    assert set(listed) == set(declared)
    for name, value in declared.items():
        expected = listed[name]
        if value is None:  # unset by default: the file's [] leaves it unset
            assert expected == [], name
        elif isinstance(value, float):
            assert expected == pytest.approx(value, rel=1e-15), name
        else:  # strings and the joint-name list
            assert expected == value, name
    assert declared["encoder_resolution_rad"] == pytest.approx(STEP, rel=1e-15)


def test_joint_state_command_is_followed_with_the_lag(sim_run) -> None:
    tau = 0.1
    sim, probe = sim_run(time_constant_s=tau)
    sent = probe.now_s()
    # Initial speeds 0.5/tau = 5 and 0.4/tau = 4 rad/s: below the 8.27 rad/s limits.
    probe.send_command(["HeadYaw", "LShoulderPitch"], [0.5, -0.4])
    time.sleep(1.5)
    samples = probe.since(sent - 0.05)
    stamps = np.array([s.stamp_s for s in samples])
    x = np.array([s.positions for s in samples])
    head, shoulder = _joint("HeadYaw"), _joint("LShoulderPitch")
    # Nothing moved before the command was sent.
    before = stamps < sent
    np.testing.assert_allclose(x[before], np.broadcast_to(_initial_pose(), x[before].shape))
    # tau from the decay: log(1 - x/target) falls with slope -1/tau, whenever it started.
    for j, target in ((head, 0.5), (shoulder, -0.4)):
        remaining = 1 - x[:, j] / target
        use = (remaining > 0.05) & (remaining < 0.9)
        assert use.sum() >= 8, remaining
        slope = np.polyfit(stamps[use], np.log(remaining[use]), 1)[0]
        estimate = -1 / slope
        print(f"joint {BODY_JOINT_NAMES[j]}: tau estimated {estimate * 1000:.1f} ms")
        assert estimate == pytest.approx(tau, rel=0.15)
        # Converged to the target's grid point; started within 0.2 s of sending.
        assert abs(x[-1, j] - target) <= STEP / 2 + 1e-12
        moving = stamps[np.abs(x[:, j] - x[0, j]) > STEP]
        assert sent < moving[0] < sent + 0.2
    # The other joints stay where they were.
    others = [j for j in range(len(BODY_JOINT_NAMES)) if j not in (head, shoulder)]
    np.testing.assert_allclose(
        x[:, others], np.broadcast_to(_initial_pose()[others], (len(x), len(others)))
    )
    # Published velocities: the mean over each step, which for the lag is
    # (target - x_k) (exp(dt/tau) - 1) / dt with dt the step (the stamps' spacing).
    v = np.array([s.velocities for s in samples])[1:, head]
    dt = np.diff(stamps)
    after = x[1:, head]
    assert v.max() <= JOINT_LIMITS["HeadYaw"].max_velocity
    mid = (after > 0.1) & (after < 0.45)
    expected = (0.5 - after[mid]) * np.expm1(dt[mid] / tau) / dt[mid]
    np.testing.assert_allclose(v[mid], expected, rtol=0.05, atol=0.05)
    assert sim.stop(signal.SIGINT) == 0, sim.output
    assert "receiving commands on /test/command" in sim.output
    assert "(1 commands, 0 trajectories, 0 messages skipped)" in sim.output


def test_joint_trajectory_is_followed_at_its_times(sim_run) -> None:
    tau = 0.04
    sim, probe = sim_run(time_constant_s=tau)
    names = ["HeadYaw", "LKneePitch"]
    times = [0.3, 0.6]
    points = [[0.4, 1.0], [-0.3, 0.4]]
    start = probe.now_s() + 0.3  # header.stamp in the future: the sim waits for it
    probe.send_trajectory(names, times, points, start)
    time.sleep(0.3 + 0.6 + 0.6)
    samples = probe.since(start - 0.25)
    t = np.array([s.stamp_s for s in samples]) - start
    columns = [_joint(n) for n in names]
    x = np.array([s.positions for s in samples])[:, columns]
    initial = _initial_pose()[columns]
    # Before the start the setpoint holds.
    np.testing.assert_allclose(x[t < -0.02], np.broadcast_to(initial, x[t < -0.02].shape))
    # scipy: 1/(tau s + 1) driven by the piecewise-linear setpoint, from rest at t = 0.
    grid = np.arange(0.0, t[-1] + 0.0005, 0.0005)
    knots_t = np.array([0.0, *times])
    knots = np.vstack([initial, points])
    errors = []
    for k in range(2):
        # In deviations from the initial pose, so the lag starts from rest at zero.
        u = np.interp(grid, knots_t, knots[:, k]) - initial[k]
        _, y, _ = scipy_signal.lsim(scipy_signal.lti([1.0], [tau, 1.0]), u, grid)
        y = y + initial[k]
        after = t >= 0
        reference = np.interp(t[after], grid, y)
        errors.append(np.abs(x[after, k] - reference))
    worst = max(e.max() for e in errors)
    print(f"trajectory: max |sim - scipy| {worst:.4f} rad over {len(t)} states")
    # Half an encoder step plus a few ms of stamp jitter at the steepest slope (3.3 rad/s);
    # ignoring the lag would be off by slope * tau = 0.13 rad.
    assert worst < 0.015
    # At each point's time, within the lag of it: |error| <= slope * (tau + 2 steps).
    slopes = np.abs(np.diff(knots, axis=0) / np.diff(knots_t)[:, None])
    for i, (ti, point) in enumerate(zip(times, points)):
        k = int(np.argmin(np.abs(t - ti)))
        assert np.all(np.abs(x[k] - point) <= slopes[i] * (tau + 0.02) + STEP), (ti, x[k])
    np.testing.assert_allclose(x[-1], points[-1], atol=STEP)
    assert sim.stop(signal.SIGINT) == 0, sim.output
    assert "receiving trajectories on /test/trajectory" in sim.output


def test_bad_messages_are_logged_and_skipped(sim_run) -> None:
    sim, probe = sim_run()
    sent = probe.now_s()
    probe.send_command(["HeadYaw", "LKneePitch"], [0.3, math.nan])
    probe.send_command(["HeadYaw", "Tail"], [0.3, 0.2])
    probe.send_command(["HeadYaw", "LKneePitch"], [0.3])
    probe.send_command(["HeadYaw", "HeadYaw"], [0.3, 0.2])
    probe.send_command([], [])
    probe.send_trajectory(["HeadYaw"], [0.5, 0.2], [[0.3], [0.2]], 0.0)
    probe.send_trajectory(["HeadYaw"], [0.5], [[0.3, 0.1]], 0.0)
    # The first of each kind is logged at once (the two topics may interleave).
    expected = (
        "non-finite positions (NaN or inf) for LKneePitch",
        "does not simulate: Tail",
        "2 names but 1 positions",
        "more than once: HeadYaw",
        "names no joints",
        "strictly increasing",
    )
    deadline = time.monotonic() + 10
    while not all(text in sim.output for text in expected):
        assert time.monotonic() < deadline, sim.output
        time.sleep(0.05)
    time.sleep(0.3)
    # Nothing moved, and the states kept coming at the rate.
    during = probe.since(sent)
    x = np.array([s.positions for s in during])
    np.testing.assert_allclose(x, np.broadcast_to(_initial_pose(), x.shape))
    stamps = np.array([s.stamp_s for s in during])
    assert np.diff(stamps).max() < 0.1
    # A good command after them is followed.
    probe.send_command(["HeadYaw"], [0.3])
    time.sleep(0.5)
    assert abs(probe.since(probe.now_s() - 0.05)[-1].positions[_joint("HeadYaw")] - 0.3) <= STEP
    # Clipped commands are followed to the limit and reported.
    probe.send_command(["HeadPitch"], [2.0])
    sim.wait_for_line("outside the joint limits for HeadPitch; clipped", timeout=10)
    time.sleep(0.5)
    last = probe.since(probe.now_s() - 0.05)[-1].positions[_joint("HeadPitch")]
    assert JOINT_LIMITS["HeadPitch"].upper - STEP <= last <= JOINT_LIMITS["HeadPitch"].upper
    assert sim.stop(signal.SIGINT) == 0, sim.output
    assert "(2 commands, 0 trajectories, 7 messages skipped)" in sim.output


@pytest.mark.parametrize(
    ("parameters", "text"),
    [
        ({"rate_hz": 0.0}, "rate_hz"),
        ({"time_constant_s": -0.1}, "time_constant_s"),
        ({"joint_names": ["HeadYaw", "Tail"]}, "Tail"),
        ({"joint_names": ["HeadYaw"], "initial_positions": [0.1, 0.2]}, "one value per joint"),
        ({"rate_hz": "fast"}, "rate_hz"),
        ({"joint_states_topic": "not a topic!"}, "bad parameter"),
    ],
    ids=["rate", "tau", "unknown-joint", "initial-length", "wrong-type", "topic-name"],
)
def test_bad_parameter_exits_64(parameters: dict, text: str) -> None:
    argv = node_command("sim") + ros_args(**parameters)
    with ros_process(argv, next_domain_id(), "sim") as sim:
        assert sim.wait(timeout=30) == EX_USAGE, sim.output
    assert "bad parameter" in sim.output and text in sim.output, sim.output


def test_sigterm_stops_cleanly_too(sim_run) -> None:
    sim, _ = sim_run()
    assert sim.stop(signal.SIGTERM) == 0, sim.output
    assert "stopped after" in sim.output
