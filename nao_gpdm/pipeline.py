"""Closed-loop replay: player -> predictor -> recorder as real processes, and its score.

:func:`replay_through_predictor` plays the held-out part of a bag into a
predictor node on a loopback ROS domain while a recorder node records both the
inputs and the predictions; :func:`score_replay` then reads that recording and
compares each prediction with what actually came next. This is what
``nao-gpdm demo`` and the end-to-end test run.

Latency is measured across processes: the player stamps each JointState when it
publishes it (``restamp``), the recorder logs the DDS receive time of each
prediction, so ``receive time - input stamp`` is the time from publishing a
JointState to having its prediction in another process.
"""

from __future__ import annotations

import os
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from nao_gpdm.bag.dataset import JOINT_STATE_TYPE, read_stamped
from nao_gpdm.joints import JointMapper
from nao_gpdm.launch import node_command, node_process, ros_args

INPUT_TOPIC = "/joint_states"
COMMAND_TOPIC = "/predictor/next_joint_command"
TRAJECTORY_TOPIC = "/predictor/trajectory"
LATENT_TOPIC = "/predictor/latent_state"
TRAJECTORY_TYPE = "trajectory_msgs/msg/JointTrajectory"


@dataclass
class ReplayRun:
    recording: Path  # the recorder's bag
    exit_codes: dict[str, int] = field(default_factory=dict)
    logs: dict[str, str] = field(default_factory=dict)

    @property
    def clean(self) -> bool:
        return all(code == 0 for code in self.exit_codes.values())


def replay_through_predictor(
    model_path: str | os.PathLike[str],
    bag: str | os.PathLike[str],
    recording: str | os.PathLike[str],
    domain_id: int,
    start_offset_s: float = 0.0,
    horizon: int = 10,
    settle_s: float = 1.0,
    timeout_s: float = 120.0,
    extra_predictor_parameters: dict[str, Any] | None = None,
) -> ReplayRun:
    """Play ``bag`` from ``start_offset_s`` through a predictor; record into ``recording``.

    Every process is ended by its own handle, also when something fails.
    """
    recording = Path(recording)
    run = ReplayRun(recording)
    predictor_parameters = {
        "model": str(model_path),
        "horizon": horizon,
        "joint_states_topic": INPUT_TOPIC,
        "diagnostics_period_s": 1.0,
        "markers_period_s": 0.0,
        **(extra_predictor_parameters or {}),
    }
    recorder_argv = node_command("recorder") + ros_args(
        output=str(recording),
        topics=[INPUT_TOPIC, COMMAND_TOPIC, TRAJECTORY_TOPIC, LATENT_TOPIC],
    )
    predictor_argv = node_command("predictor") + ros_args(**predictor_parameters)
    # Two subscribers on the input: the predictor and the recorder.
    player_argv = node_command("player") + ros_args(
        bags=[str(bag)],
        topics=[INPUT_TOPIC],
        start_offset=float(start_offset_s),
        restamp=True,
        wait_for_subscribers=2,
        wait_for_subscribers_timeout=30.0,
    )
    with (
        node_process(recorder_argv, domain_id, "recorder") as recorder,
        node_process(predictor_argv, domain_id, "predictor") as predictor,
    ):
        recorder.wait_for_line("recording", timeout=30)
        predictor.wait_for_line("filter: model", timeout=30)
        recorder.wait_for_all(
            [f"subscribed to {t}" for t in (COMMAND_TOPIC, TRAJECTORY_TOPIC, LATENT_TOPIC)],
            timeout=30,
        )
        with node_process(player_argv, domain_id, "player") as player:
            run.exit_codes["player"] = player.wait(timeout_s)
            run.logs["player"] = player.output
        # The last predictions are still on their way; then stop the producer first.
        time.sleep(settle_s)
        run.exit_codes["predictor"] = predictor.stop()
        run.exit_codes["recorder"] = recorder.stop()
        run.logs["predictor"] = predictor.output
        run.logs["recorder"] = recorder.output
    return run


def _positions(names: Sequence[str], positions: Any, joint_names: Sequence[str]) -> np.ndarray:
    return JointMapper(tuple(names), joint_names)(np.asarray(positions, dtype=float))


@dataclass
class Recording:
    """A replay's recording, matched up: input ``t`` and the predictions made at ``t``.

    ``truth`` (N x M) are the inputs in ``joint_names`` order, sorted by stamp;
    ``next_pose[t]`` is the prediction for ``t + 1`` made at ``t`` and
    ``horizon[t]`` the ``k``-step trajectory (NaN where none arrived);
    ``latency_ms[t]`` from publishing input ``t`` to receiving its prediction.
    """

    stamps_ns: np.ndarray
    truth: np.ndarray
    next_pose: np.ndarray
    horizon: np.ndarray  # N x k x M
    latency_ms: np.ndarray
    n_commands: int
    n_trajectories: int
    unmatched: int
    k: int

    @classmethod
    def read(
        cls,
        recording: str | os.PathLike[str],
        joint_names: Sequence[str],
        step_s: float,
        k: int = 10,
    ) -> Recording:
        recording = Path(recording)
        step_ns = int(round(step_s * 1e9))
        inputs = sorted(
            read_stamped(recording, INPUT_TOPIC, JOINT_STATE_TYPE), key=lambda s: s.stamp_ns
        )
        if not inputs:
            raise ValueError(f"{recording}: no {INPUT_TOPIC} messages recorded")
        index = {s.stamp_ns: i for i, s in enumerate(inputs)}
        n, m = len(inputs), len(joint_names)
        truth = np.array(
            [_positions(s.message.name, s.message.position, joint_names) for s in inputs]
        )
        next_pose = np.full((n, m), np.nan)
        horizon = np.full((n, k, m), np.nan)
        latency = np.full(n, np.nan)
        commands = read_stamped(recording, COMMAND_TOPIC, JOINT_STATE_TYPE)
        unmatched = 0
        for command in commands:
            i = index.get(command.stamp_ns - step_ns)
            if i is None:
                unmatched += 1
                continue
            latency[i] = (command.log_time_ns - inputs[i].stamp_ns) / 1e6
            next_pose[i] = _positions(command.message.name, command.message.position, joint_names)
        trajectories = read_stamped(recording, TRAJECTORY_TOPIC, TRAJECTORY_TYPE)
        for trajectory in trajectories:
            i = index.get(trajectory.stamp_ns)
            points = trajectory.message.points
            if i is None:
                unmatched += 1
                continue
            for j, point in enumerate(points[:k]):
                horizon[i, j] = _positions(
                    trajectory.message.joint_names, point.positions, joint_names
                )
        return cls(
            np.array([s.stamp_ns for s in inputs]),
            truth,
            next_pose,
            horizon,
            latency,
            len(commands),
            len(trajectories),
            unmatched,
            k,
        )

    @property
    def times_s(self) -> np.ndarray:
        return (self.stamps_ns - self.stamps_ns[0]) / 1e9

    def score(self) -> dict[str, Any]:
        """One- and ``k``-step joint RMSE of the predictions, baselines, latency.

        The truth for the prediction made at input ``t`` is input ``t + 1`` (and
        ``t + k``) as the predictor received it; the last-pose baseline repeats input
        ``t``, on the same frames. Returns ``onestep_rmse``, ``tenstep_rmse`` (the
        ``k``-step one), ``baseline_last_pose_rmse``, ``baseline_last_pose_tenstep_rmse``,
        ``latency_p50_ms``/``latency_p99_ms``/``latency_max_ms``, ``inputs``,
        ``outputs`` (next-pose commands), ``trajectories``, ``unmatched_outputs``, ``k``.
        """
        truth, k = self.truth, self.k
        # Frames whose successor is in the recording and for which a prediction arrived.
        one = np.isfinite(self.next_pose[:-1]).all(axis=1)
        ahead = (
            np.isfinite(self.horizon[:-k, k - 1]).all(axis=1)
            if len(truth) > k
            else np.array([], bool)
        )
        latency = self.latency_ms[np.isfinite(self.latency_ms)]
        if latency.size == 0:
            latency = np.array([np.nan])
        return {
            "onestep_rmse": _rmse((self.next_pose[:-1] - truth[1:])[one]),
            "tenstep_rmse": _rmse((self.horizon[:-k, k - 1] - truth[k:])[ahead]),
            "baseline_last_pose_rmse": _rmse((truth[:-1] - truth[1:])[one]),
            "baseline_last_pose_tenstep_rmse": _rmse((truth[:-k] - truth[k:])[ahead]),
            "latency_p50_ms": float(np.percentile(latency, 50)),
            "latency_p99_ms": float(np.percentile(latency, 99)),
            "latency_max_ms": float(np.max(latency)),
            "inputs": len(truth),
            "outputs": self.n_commands,
            "trajectories": self.n_trajectories,
            "unmatched_outputs": self.unmatched,
            "k": k,
        }

    def predicted_series(self) -> np.ndarray:
        """Row ``t``: the prediction for input ``t`` made at ``t - 1`` (NaN if none), for figures."""
        predicted = np.full_like(self.truth, np.nan)
        predicted[1:] = self.next_pose[:-1]
        return predicted


def _rmse(errors: np.ndarray) -> float:
    errors = errors[np.isfinite(errors).all(axis=-1)]
    return float(np.sqrt(np.mean(np.square(errors)))) if errors.size else float("nan")


def score_replay(
    recording: str | os.PathLike[str],
    joint_names: Sequence[str],
    step_s: float,
    k: int = 10,
) -> dict[str, Any]:
    """:meth:`Recording.score` of the recording (poses in ``joint_names`` order)."""
    return Recording.read(recording, joint_names, step_s, k).score()


def recorded_latents(recording: str | os.PathLike[str]) -> np.ndarray:
    """The online latent trajectory the predictor published (``LATENT_TOPIC``), N x d."""
    latents = sorted(
        read_stamped(recording, LATENT_TOPIC, JOINT_STATE_TYPE), key=lambda s: s.stamp_ns
    )
    return np.array([list(s.message.position) for s in latents]).reshape(len(latents), -1)
