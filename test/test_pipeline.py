"""Scoring a replay recording (nao_gpdm.pipeline), without ROS.

A recording is written as the recorder would write it - inputs on
``/joint_states``, next-pose commands stamped one step later, k-step
trajectories and latent states stamped like their input, each logged a known
time after its input - and the score is compared with the same formulas
computed here.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("mcap")
pytest.importorskip("rosbags")

from nao_gpdm.bag.convert import joint_state_cdr  # noqa: E402
from nao_gpdm.bag.msgdefs import message_class, message_definition, serialize_cdr  # noqa: E402
from nao_gpdm.bag.writer import BagWriter  # noqa: E402
from nao_gpdm.pipeline import (  # noqa: E402
    COMMAND_TOPIC,
    INPUT_TOPIC,
    LATENT_TOPIC,
    TRAJECTORY_TOPIC,
    TRAJECTORY_TYPE,
    Recording,
    recorded_latents,
    score_replay,
)

JOINT_STATE = "sensor_msgs/msg/JointState"
NAMES = ("HeadYaw", "HeadPitch", "LElbowRoll")
N, K, STEP_NS = 40, 3, 10_000_000
EPOCH_NS = 1_700_000_000 * 10**9
LATENCY_NS = 2_000_000  # each output is logged 2 ms after its input


def trajectory_cdr(names, points: np.ndarray, stamp_ns: int) -> bytes:
    trajectory = message_class(TRAJECTORY_TYPE)
    point = message_class("trajectory_msgs/msg/JointTrajectoryPoint")
    header = message_class("std_msgs/msg/Header")
    time = message_class("builtin_interfaces/msg/Time")
    duration = message_class("builtin_interfaces/msg/Duration")
    sec, nanosec = divmod(stamp_ns, 10**9)
    empty = np.zeros(0)
    message = trajectory(
        header=header(stamp=time(sec=sec, nanosec=nanosec), frame_id=""),
        joint_names=list(names),
        points=[
            point(
                positions=np.asarray(p, dtype=np.float64),
                velocities=empty,
                accelerations=empty,
                effort=empty,
                time_from_start=duration(sec=0, nanosec=(j + 1) * STEP_NS),
            )
            for j, p in enumerate(points)
        ],
    )
    return serialize_cdr(message, TRAJECTORY_TYPE)


@pytest.fixture(scope="module")
def replay(tmp_path_factory) -> tuple[Path, np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(5)
    truth = np.cumsum(rng.normal(0.0, 0.01, (N, len(NAMES))), axis=0)
    error = rng.normal(0.0, 0.001, (N, len(NAMES)))
    latents = rng.normal(size=(N, 3))
    path = tmp_path_factory.mktemp("replay") / "recording"
    with BagWriter(path, flush_interval_s=None) as writer:
        for topic, kind in (
            (INPUT_TOPIC, JOINT_STATE),
            (COMMAND_TOPIC, JOINT_STATE),
            (TRAJECTORY_TOPIC, TRAJECTORY_TYPE),
            (LATENT_TOPIC, JOINT_STATE),
        ):
            writer.add_topic(topic, kind, definition=message_definition(kind, source="typestore"))
        # The recorder stores the inputs in another joint order than the model's.
        order = [2, 0, 1]
        for t in range(N):
            stamp = EPOCH_NS + t * STEP_NS
            row = truth[t]
            writer.write(
                INPUT_TOPIC, joint_state_cdr([NAMES[j] for j in order], row[order], stamp), stamp
            )
            logged = stamp + LATENCY_NS
            if t + 1 < N:
                # The prediction for t + 1, made at t, is stamped t + 1.
                command = truth[t + 1] + error[t]
                writer.write(
                    COMMAND_TOPIC, joint_state_cdr(NAMES, command, stamp + STEP_NS), logged
                )
            ahead = truth[np.minimum(np.arange(t + 1, t + 1 + K), N - 1)] + error[t]
            writer.write(TRAJECTORY_TOPIC, trajectory_cdr(NAMES, ahead, stamp), logged)
            names = [f"x{i}" for i in range(3)]
            writer.write(LATENT_TOPIC, joint_state_cdr(names, latents[t], stamp), logged)
    return path, truth, error, latents


def rmse(errors: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(errors))))


def test_recording_matches_predictions_to_their_inputs(replay):
    path, truth, error, _ = replay
    recorded = Recording.read(path, NAMES, STEP_NS / 1e9, k=K)
    np.testing.assert_array_equal(recorded.truth, truth)
    np.testing.assert_allclose(recorded.next_pose[:-1], truth[1:] + error[:-1], atol=1e-15)
    assert np.isnan(recorded.next_pose[-1]).all()
    assert recorded.horizon.shape == (N, K, len(NAMES))
    np.testing.assert_allclose(recorded.horizon[:, K - 1][: N - K], truth[K:] + error[: N - K])
    # Latency is that of the next-pose command; the last input has none.
    np.testing.assert_allclose(recorded.latency_ms[:-1], LATENCY_NS / 1e6)
    assert np.isnan(recorded.latency_ms[-1])
    np.testing.assert_allclose(recorded.times_s, np.arange(N) * STEP_NS / 1e9, atol=1e-12)
    assert (recorded.n_commands, recorded.n_trajectories, recorded.unmatched) == (N - 1, N, 0)
    predicted = recorded.predicted_series()
    assert np.isnan(predicted[0]).all()
    np.testing.assert_array_equal(predicted[1:], recorded.next_pose[:-1])


def test_score_is_the_rmse_of_what_came_next(replay):
    path, truth, error, _ = replay
    score = score_replay(path, NAMES, STEP_NS / 1e9, k=K)
    assert score["onestep_rmse"] == pytest.approx(rmse(error[:-1]), rel=1e-12)
    assert score["tenstep_rmse"] == pytest.approx(rmse(error[: N - K]), rel=1e-12)
    assert score["baseline_last_pose_rmse"] == pytest.approx(rmse(truth[1:] - truth[:-1]))
    assert score["baseline_last_pose_tenstep_rmse"] == pytest.approx(rmse(truth[K:] - truth[:-K]))
    assert score["latency_p50_ms"] == pytest.approx(LATENCY_NS / 1e6)
    assert (score["inputs"], score["outputs"], score["trajectories"]) == (N, N - 1, N)
    assert (score["unmatched_outputs"], score["k"]) == (0, K)


def test_recorded_latents_in_stamp_order(replay):
    path, _, _, latents = replay
    np.testing.assert_array_equal(recorded_latents(path), latents)


def test_a_recording_without_inputs_is_an_error(tmp_path):
    path = tmp_path / "empty"
    with BagWriter(path, flush_interval_s=None) as writer:
        writer.add_topic(
            INPUT_TOPIC, JOINT_STATE, definition=message_definition(JOINT_STATE, source="typestore")
        )
    with pytest.raises(ValueError, match="no /joint_states messages recorded"):
        Recording.read(path, NAMES, 0.01)
