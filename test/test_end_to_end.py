"""End to end with real processes: train on a shipped bag, replay its held-out part
through player -> predictor -> recorder on loopback DDS, score what was recorded."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rclpy")

sys.path.insert(0, str(Path(__file__).resolve().parent))
from ros_helpers import next_domain_id  # noqa: E402

from nao_gpdm.bag.dataset import load_joint_states  # noqa: E402
from nao_gpdm.datasets import load_training_data  # noqa: E402
from nao_gpdm.joints import BODY_JOINT_NAMES, limits_arrays  # noqa: E402
from nao_gpdm.model_io import load_model, save_model  # noqa: E402
from nao_gpdm.pipeline import Recording, replay_through_predictor, score_replay  # noqa: E402
from nao_gpdm.shipped import shipped_bags  # noqa: E402
from nao_gpdm.training import TrainingConfig, train  # noqa: E402
from nao_gpdm.training_report import training_metadata  # noqa: E402

TRAIN_FRAMES = 500


@pytest.fixture(scope="module")
def walk_model(tmp_path_factory: pytest.TempPathFactory) -> Path:
    bag = shipped_bags()[0]
    config = TrainingConfig(n_frames=TRAIN_FRAMES, n_outer=4, n_inner=10)
    data = load_training_data(bag, config)
    path = tmp_path_factory.mktemp("e2e") / "walk.npz"
    # The trainer's file, without its report (the trainer's own tests cover that).
    save_model(train(data, config), path, metadata=training_metadata(data))
    return path


def test_replay_through_the_predictor_beats_repeating_the_last_pose(
    walk_model: Path, tmp_path: Path
) -> None:
    bag = shipped_bags()[0]
    model = load_model(walk_model)
    step_s = 1.0 / model.metadata_["rate_hz"]
    recording = tmp_path / "replay"
    run = replay_through_predictor(
        walk_model, bag, recording, next_domain_id(), start_offset_s=TRAIN_FRAMES * step_s
    )
    assert run.exit_codes == {"player": 0, "predictor": 0, "recorder": 0}, run.logs

    score = score_replay(recording, model.joint_names_, step_s)
    held_out = load_joint_states(bag).segments[0].n_frames - TRAIN_FRAMES
    # Every held-out frame went in, and every input produced both outputs.
    assert score["inputs"] == held_out, (score, run.logs)
    assert score["outputs"] == score["inputs"], (score, run.logs)
    assert score["trajectories"] == score["inputs"], (score, run.logs)
    assert score["unmatched_outputs"] == 0, score
    assert score["onestep_rmse"] < 0.9 * score["baseline_last_pose_rmse"], score
    assert score["tenstep_rmse"] < 0.7 * score["baseline_last_pose_tenstep_rmse"], score
    assert np.isfinite(score["latency_p99_ms"]) and score["latency_p50_ms"] > 0

    # The recorded commands are the model's joints within the NAO limits, one step ahead.
    rec = Recording.read(recording, model.joint_names_, step_s)
    lower, upper, _ = limits_arrays(model.joint_names_)
    assert np.all((rec.next_pose >= lower) & (rec.next_pose <= upper))
    assert "500 inputs, 500 predictions, 0 dropped" in run.logs["predictor"], run.logs["predictor"]


def test_generated_motion_drives_the_simulated_nao(walk_model: Path, tmp_path: Path) -> None:
    """predictor (generate mode) -> sim -> recorder: the stand-in NAO follows the model."""
    from nao_gpdm.launch import node_command, node_process, ros_args
    from nao_gpdm.pipeline import COMMAND_TOPIC, INPUT_TOPIC

    model = load_model(walk_model)
    steps = 200
    domain = next_domain_id()
    recording = tmp_path / "loop"
    recorder_argv = node_command("recorder") + ros_args(
        output=str(recording), topics=[INPUT_TOPIC, COMMAND_TOPIC]
    )
    # The sim starts where the generated motion does, so what is compared is tracking,
    # not the velocity-limited move from the zero pose.
    start_pose = dict(zip(model.joint_names_, model.latent_to_pose(model.latent_[0])))
    start_pose.setdefault("RHipYawPitch", start_pose.get("LHipYawPitch", 0.0))
    lower, upper, _ = limits_arrays(BODY_JOINT_NAMES)
    initial = np.clip([start_pose.get(n, 0.0) for n in BODY_JOINT_NAMES], lower, upper)
    sim_argv = node_command("sim") + ros_args(
        command_topic=COMMAND_TOPIC, initial_positions=[float(v) for v in initial]
    )
    predictor_argv = node_command("predictor") + ros_args(
        model=str(walk_model), mode="generate", generate_steps=steps, wait_for_subscribers=2
    )
    with (
        node_process(recorder_argv, domain, "recorder") as recorder,
        node_process(sim_argv, domain, "sim") as sim,
    ):
        recorder.wait_for_line(f"subscribed to {INPUT_TOPIC}", timeout=30)
        # The predictor waits for its two subscribers (sim and recorder) before generating.
        with node_process(predictor_argv, domain, "predictor") as predictor:
            predictor.wait_for_line(f"generated {steps} poses", timeout=60)
            assert predictor.stop() == 0
        assert sim.stop() == 0
        assert recorder.stop() == 0

    from nao_gpdm.bag.dataset import read_stamped  # the recording's messages with their stamps

    commands = read_stamped(recording, COMMAND_TOPIC, "sensor_msgs/msg/JointState")
    states = read_stamped(recording, INPUT_TOPIC, "sensor_msgs/msg/JointState")
    assert len(commands) == steps
    names = list(model.joint_names_)
    t_cmd = np.array([c.stamp_ns for c in commands]) / 1e9
    cmd = np.array(
        [[dict(zip(c.message.name, c.message.position))[n] for n in names] for c in commands]
    )
    t_sim = np.array([s.stamp_ns for s in states]) / 1e9
    sim_pos = np.array(
        [[dict(zip(s.message.name, s.message.position))[n] for n in names] for s in states]
    )
    moving = np.ptp(cmd, axis=0) > 0.05
    assert moving.sum() >= 4, "the generated walk should move several joints"
    # The sim lags its command (first-order, 40 ms): compare with the best delay.
    window = (t_cmd > t_cmd[0] + 0.1) & (t_cmd < t_cmd[-1] - 0.3)
    errors = []
    for delay in np.arange(0.0, 0.2, 0.01):
        follow = np.array(
            [np.interp(t_cmd[window] + delay, t_sim, sim_pos[:, j]) for j in range(len(names))]
        ).T
        errors.append(np.sqrt(np.mean((follow - cmd[window]) ** 2, axis=0))[moving])
    best = min(errors, key=lambda e: float(e.mean()))
    # Tracking within a few encoder steps plus the lag's residue, against ranges of >= 0.05.
    assert np.all(best < 0.015), best
