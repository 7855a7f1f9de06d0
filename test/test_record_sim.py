"""``bags/record_sim.py``: the sim recorded through the recorder while the player commands it.

One short recording (3 s of the synthetic wave, real node processes on loopback)
is checked against the first-order lag's closed-form step (each step of a moving
joint heads for one of the commands the bag recorded) and the encoders' read-noise
statistics; the plans, the recording checks and the shipped sim bags are tested
without starting nodes.
"""

from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rclpy")

from ros_helpers import REPO_ROOT, next_domain_id  # noqa: E402

from nao_gpdm.bag.convert import write_motion_bag  # noqa: E402
from nao_gpdm.bag.dataset import read_stamped  # noqa: E402
from nao_gpdm.joints import BODY_JOINT_NAMES, limits_arrays  # noqa: E402
from nao_gpdm.motion import Motion  # noqa: E402
from nao_gpdm.servo import DEFAULT_TIME_CONSTANT_S  # noqa: E402
from nao_gpdm.synth import HELD_JOINTS, SENSOR_NOISE_RAD, STANCE  # noqa: E402

STEP = 2 * np.pi / 4096
JOINT_STATE = "sensor_msgs/msg/JointState"
SECONDS = 3.0


def _load_script():
    spec = importlib.util.spec_from_file_location(
        "record_sim", REPO_ROOT / "bags" / "record_sim.py"
    )
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


record_sim = _load_script()


@pytest.fixture(scope="module")
def wave(tmp_path_factory: pytest.TempPathFactory, loopback: None):
    plan = record_sim.synth_plan("hand_wave", SECONDS, seed=2)
    bag = tmp_path_factory.mktemp("sim") / "wave"
    record_sim.record(plan, bag, domain_id=next_domain_id(), noise_seed=5)
    return plan, bag


@pytest.fixture(scope="module")
def loopback():
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        yield


def _column(messages, name: str) -> np.ndarray:
    index = list(messages[0].message.name).index(name)
    return np.array([m.message.position[index] for m in messages])


def test_the_bag_holds_the_states_at_100_hz_and_the_commands_sent(wave) -> None:
    plan, bag = wave
    states = read_stamped(bag, record_sim.STATES_TOPIC, JOINT_STATE)
    commands = read_stamped(bag, record_sim.COMMANDS_TOPIC, JOINT_STATE)
    assert all(tuple(m.message.name) == BODY_JOINT_NAMES for m in states)
    # Every command frame arrived, naming only the commanded joints.
    assert len(commands) == plan.commands.n_frames == round(SECONDS * 50)
    assert {tuple(m.message.name) for m in commands} == {plan.commands.joint_names}
    assert set(plan.commands.joint_names) == {
        "RShoulderPitch",
        "RShoulderRoll",
        "RElbowYaw",
        "RElbowRoll",
        "RWristYaw",
    }
    np.testing.assert_array_equal(
        _column(commands, "RElbowRoll"), plan.commands.select(["RElbowRoll"])[:, 0]
    )
    stamps = np.array([m.stamp_ns for m in states]) / 1e9
    assert np.median(np.diff(stamps)) == pytest.approx(0.01, rel=0.05)
    # From about the first command to the tail after the last one: within 3 s, as DDS
    # discovery here has taken over 3 s to match one of the recorder's two topics (seen
    # in CI: a 2.4 s lead-in on an idle machine).
    assert abs(record_sim.lead_in_s(bag)) < 3.0
    end = commands[-1].log_time_ns / 1e9 - stamps[0]
    assert stamps[-1] - stamps[0] == pytest.approx(end + record_sim.DEFAULT_TAIL_S, abs=0.3)


def _true_angles_and_setpoints(states, joint: str, tau: float) -> tuple[np.ndarray, ...]:
    """From the published true velocities: the true angle before each step, the setpoint
    the step moved toward (``x + dx / (1 - exp(-dt / tau))``, the first-order lag's
    exact step), and the measured minus the true angle after it.

    Only steps between consecutive states count (a state the recorder did not get
    breaks the sum). The sum of ``velocity * dt`` drifts by a few mrad where a stamp
    was taken late (a loaded machine), so it is anchored to the measurements by a
    running median over 21 states (0.2 mrad of noise left).
    """
    stamps = np.array([m.stamp_ns for m in states]) / 1e9
    measured = _column(states, joint)
    index = list(states[0].message.name).index(joint)
    velocity = np.array([m.message.velocity[index] for m in states])
    dt = np.diff(stamps)
    consecutive = dt < 1.5 * np.median(dt)
    before, setpoint, read_error = [], [], []
    start = 0
    for stop in [*np.flatnonzero(~consecutive), len(dt)]:
        if stop - start >= 20:
            moved = velocity[start + 1 : stop + 1] * dt[start:stop]
            true = np.concatenate([[0.0], np.cumsum(moved)])
            offset = measured[start : stop + 1] - true
            windows = np.lib.stride_tricks.sliding_window_view(np.pad(offset, 10, "edge"), 21)
            true += np.median(windows, axis=1)
            before.append(true[:-1])
            setpoint.append(true[:-1] + moved / -np.expm1(-dt[start:stop] / tau))
            read_error.append(measured[start : stop + 1] - true)
        start = stop + 1
    return np.concatenate(before), np.concatenate(setpoint), np.concatenate(read_error)


def test_moving_joints_move_toward_the_recorded_commands_through_the_lag(wave) -> None:
    """Each step of a moving joint heads for a setpoint that is one of the commands the
    player sent (within 1 mrad), if and only if the lag is the sim's 40 ms: timing-free,
    so a loaded machine delivering commands late does not matter."""
    _, bag = wave
    states = read_stamped(bag, record_sim.STATES_TOPIC, JOINT_STATE)
    commands = read_stamped(bag, record_sim.COMMANDS_TOPIC, JOINT_STATE)
    t_commands = np.array([m.log_time_ns for m in commands]) / 1e9
    t_states = np.array([m.stamp_ns for m in states]) / 1e9

    def matched(joint: str, tau: float) -> float:
        before, setpoint, _ = _true_angles_and_setpoints(states, joint, tau)
        commanded = _column(commands, joint)
        stamps = t_states[1:][: len(setpoint)]  # the steps' times, near enough for a window
        heading = np.abs(setpoint - before) > 0.005  # a step that moves
        hits = [
            np.abs(commanded[np.abs(t_commands - t) < 0.5] - u).min(initial=np.inf) < 0.001
            for t, u in zip(stamps[heading], setpoint[heading])
        ]
        return float(np.mean(hits))

    for joint in ("RShoulderRoll", "RElbowRoll", "RElbowYaw"):
        # 99-100 % measured; another lag finds a command by chance for 5-10 % of the steps.
        assert matched(joint, DEFAULT_TIME_CONSTANT_S) > 0.9, joint
        assert matched(joint, 0.75 * DEFAULT_TIME_CONSTANT_S) < 0.3, joint
        # What the encoders add to the true angle: the read noise and the grid, 0.00089
        # rad (0.00085-0.00099 measured, 0.0011 where late stamps left some drift);
        # without noise it would be 0.00044, with a count of noise 0.0016.
        _, _, read_error = _true_angles_and_setpoints(states, joint, DEFAULT_TIME_CONSTANT_S)
        expected = np.sqrt(SENSOR_NOISE_RAD**2 + STEP**2 / 12)
        assert 0.75 * expected < np.std(read_error) < 1.4 * expected, joint


def test_held_joints_read_their_start_pose_with_one_or_two_counts_of_jitter(wave) -> None:
    plan, bag = wave
    states = read_stamped(bag, record_sim.STATES_TOPIC, JOINT_STATE)
    held = plan.held_joints
    assert set(held) == set(HELD_JOINTS["hand_wave"])
    lower, upper, _ = limits_arrays(BODY_JOINT_NAMES)
    at_mode = []
    for joint in held:
        counts = _column(states, joint) / STEP
        np.testing.assert_allclose(counts, np.round(counts), atol=1e-6)
        start = plan.start_pose[BODY_JOINT_NAMES.index(joint)] / STEP
        assert np.abs(counts - start).max() <= 3.0, joint
        values, frequency = np.unique(np.round(counts), return_counts=True)
        at_mode.append(frequency.max() / frequency.sum())
        assert len(values) >= 2, joint  # it jitters
    # Half a count of noise: the most frequent count holds 40-80 % of the readings.
    assert 0.4 < np.median(at_mode) < 0.8
    # The start pose is the stance for the joints the wave does not move.
    for joint in ("LKneePitch", "LShoulderPitch"):
        assert plan.start_pose[BODY_JOINT_NAMES.index(joint)] == STANCE[joint]


def test_a_webots_plan_loops_the_keyframes_at_25_hz(shared_data: Path) -> None:
    path = shared_data / "webots_nao" / "Forwards50.motion"
    once = record_sim.webots_plan(path, loops=1).commands
    plan = record_sim.webots_plan(path, loops=3)
    assert plan.commands.n_frames == 3 * once.n_frames
    np.testing.assert_allclose(np.diff(plan.commands.times), 1 / 25, rtol=1e-9)
    np.testing.assert_array_equal(plan.commands.positions[: once.n_frames], once.positions)
    np.testing.assert_array_equal(
        plan.commands.positions[once.n_frames :][: once.n_frames], once.positions
    )
    lower, upper, _ = limits_arrays(BODY_JOINT_NAMES)
    assert np.all(plan.start_pose >= lower) and np.all(plan.start_pose <= upper)
    knee = BODY_JOINT_NAMES.index("LKneePitch")
    assert plan.start_pose[knee] == pytest.approx(once.select(["LKneePitch"])[0, 0])
    assert "LShoulderPitch" in plan.held_joints and "LKneePitch" not in plan.held_joints


@pytest.mark.parametrize(
    ("make", "error", "text"),
    [
        (lambda: record_sim.synth_plan("hand_wave", 0.0), ValueError, "seconds must be > 0"),
        (lambda: record_sim.synth_plan("moonwalk", 1.0), ValueError, "unknown motion"),
        (lambda: record_sim.webots_plan("x.motion", loops=0), ValueError, "loops must be"),
    ],
)
def test_bad_plans_are_refused(make, error, text) -> None:
    with pytest.raises(error, match=text):
        make()


def test_an_existing_output_is_refused_before_any_node_starts(tmp_path: Path) -> None:
    plan = record_sim.synth_plan("walk_forward", 1.0)
    (tmp_path / "bag").mkdir()
    with pytest.raises(FileExistsError, match="exists"):
        record_sim.record(plan, tmp_path / "bag", domain_id=next_domain_id())


def _fake_recording(path: Path, plan, *, seconds: float, jitter: bool) -> Path:
    """A bag as the recorder would write it, made without ROS: the start pose held."""
    n = int(seconds * 100)
    rng = np.random.default_rng(0)
    positions = np.tile(plan.start_pose, (n, 1))
    if jitter:
        positions = positions + STEP * rng.integers(-1, 2, size=positions.shape)
    motion = Motion(BODY_JOINT_NAMES, positions, np.arange(n) / 100.0)
    return write_motion_bag(motion, path, topic=record_sim.STATES_TOPIC)


def test_the_recording_check_names_a_stall_and_a_sim_without_read_noise(tmp_path: Path) -> None:
    plan = record_sim.synth_plan("hand_wave", 2.0)
    short = _fake_recording(tmp_path / "short", plan, seconds=1.0, jitter=True)
    with pytest.raises(RuntimeError, match="stalled"):
        record_sim.check_recording(short, plan, SENSOR_NOISE_RAD)
    still = _fake_recording(tmp_path / "still", plan, seconds=2.0, jitter=False)
    with pytest.raises(RuntimeError, match="ignored sensor_noise_rad"):
        record_sim.check_recording(still, plan, SENSOR_NOISE_RAD)
    # Without noise asked for, a still joint reading one count is what was asked for.
    assert math.isclose(record_sim.check_recording(still, plan, 0.0).duration, 1.99)


@pytest.mark.parametrize("name", sorted(record_sim.SHIPPED))
def test_the_shipped_sim_bags_are_what_they_claim(name: str) -> None:
    from nao_gpdm.datasets import load_motion

    bag = REPO_ROOT / "bags" / name
    motion_name, seed = record_sim.SHIPPED[name]
    plan = record_sim.synth_plan(motion_name, record_sim.SHIPPED_SECONDS, seed)
    # The commands in the bag are today's synthesiser's: a change to it means re-recording.
    commands = read_stamped(bag, record_sim.COMMANDS_TOPIC, JOINT_STATE)
    assert len(commands) == plan.commands.n_frames
    recorded = np.array([m.message.position for m in commands])
    # To an ulp, not the bit: numpy's SIMD sin/cos differ by one between CPUs (AVX-512
    # or not); a change to the synthesiser moves the commands by far more.
    np.testing.assert_allclose(recorded, plan.commands.positions, rtol=0, atol=1e-12)
    assert {tuple(m.message.name) for m in commands} == {plan.commands.joint_names}
    # The states: one gap-free segment at 100 Hz covering the commands, on the grid.
    motion = load_motion(bag, rate_hz=record_sim.SIM_RATE_HZ)
    assert motion.joint_names == BODY_JOINT_NAMES
    assert motion.duration > 0.95 * record_sim.SHIPPED_SECONDS
    assert abs(record_sim.lead_in_s(bag)) < 1.0
    states = read_stamped(bag, record_sim.STATES_TOPIC, JOINT_STATE)
    for joint in plan.held_joints:
        counts = _column(states, joint) / STEP
        np.testing.assert_allclose(counts, np.round(counts), atol=1e-6)
        start = plan.start_pose[BODY_JOINT_NAMES.index(joint)] / STEP
        assert np.abs(counts - start).max() <= 3.0, joint
        assert len(np.unique(np.round(counts))) >= 2, joint  # the encoders' jitter
