"""Generate and continue modes' core (:class:`nao_gpdm.streaming.StreamPredictor`), ROS-free.

The model is the trainer's default configuration fitted on the first 85 frames of the
shared Webots walk at 25 Hz (real keyframes nobody on the team wrote; its mean rollout
settles into the gait: period ratio 0.996, amplitude ratio 0.961). The commands are
checked against the GP's textbook formulas (np.linalg.solve, no stored inverse), the
blends against the raised cosine written out, and the continue mode in a loop with the
kinematic sim's servo model (:class:`nao_gpdm.servo.ServoModel`) standing in for the
robot; ``test_closed_loop.py`` runs the same loop through the node processes.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from nao_gpdm.datasets import TrainingData, load_motion, prepare_training_data
from nao_gpdm.gpdm import GPDM
from nao_gpdm.joints import BODY_JOINT_NAMES, limits_arrays
from nao_gpdm.metrics import dominant_period, rollout_report
from nao_gpdm.posterior import GPDMPosterior
from nao_gpdm.ros_params import NodeParameterError
from nao_gpdm.servo import ServoModel
from nao_gpdm.streaming import (
    GeneratedStep,
    GenerateError,
    GeneratePhase,
    Prediction,
    PredictorSettings,
    StreamPredictor,
)
from nao_gpdm.training import TrainingConfig, train

RATE_HZ = 25.0
TRAIN_FRAMES = 85
BLEND_STEPS = 25  # blend_s = 1.0 at 25 Hz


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
def model(walk: TrainingData) -> GPDM:
    return train(walk)  # the paper's B-GPDM, RBF-HT A, I=50, L=10 (0.5 s)


@pytest.fixture(scope="module")
def second_order(walk: TrainingData) -> GPDM:
    return GPDM(dynamics_order=2).fit(walk.sequences[0], walk.joint_names)


def _stream(model: GPDM, **settings: object) -> StreamPredictor:
    return StreamPredictor(model, PredictorSettings(rate_hz=RATE_HZ, **settings))


def _steps(stream: StreamPredictor, n: int) -> list[GeneratedStep]:
    steps = [stream.generate_next() for _ in range(n)]
    assert all(step is not None for step in steps)
    return steps  # type: ignore[return-value]


def _eased(k: int, n: int = BLEND_STEPS) -> float:
    return 1.0 if k >= n else 0.5 - 0.5 * math.cos(math.pi * k / n)


# -- an independent reference: the GP predictive equations written out ----------------


def _kernel(kernel, A: np.ndarray, B: np.ndarray) -> np.ndarray:
    squared = ((A[:, None, :] - B[None, :, :]) ** 2).sum(axis=-1)
    K = kernel.variance * np.exp(-0.5 * squared / kernel.lengthscale**2)
    if kernel.has_linear:
        K += kernel.linear * A @ B.T
    return K


def _reference_rollout(
    posterior: GPDMPosterior, recent: np.ndarray, n: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``n`` mean steps from ``recent`` (oldest first): latents, their sigma_X^2, the poses
    and per-joint pose variances, by np.linalg.solve on freshly built Gram matrices."""
    dyn, rec = posterior.dynamics_kernel, posterior.reconstruction_kernel
    inputs, outputs = posterior.dynamics_inputs, posterior.dynamics_outputs
    K_x = _kernel(dyn, inputs, inputs) + dyn.noise * np.eye(len(inputs))
    X, Y = posterior.latent, posterior.centred_poses
    K_y = _kernel(rec, X, X) + rec.noise * np.eye(len(X))
    path = [np.asarray(row, dtype=float) for row in recent]
    latents, latent_var, poses, pose_var = [], [], [], []
    for _ in range(n):
        # [x_t, x_{t-1}] for the second order; one point repeated is a start at rest.
        lags = [path[max(len(path) - 1 - j, 0)] for j in range(posterior.dynamics_order)]
        state = np.concatenate(lags)[None]
        k = _kernel(dyn, inputs, state)[:, 0]
        solved = np.linalg.solve(K_x, k)
        latent = outputs.T @ solved
        prior = dyn.variance + dyn.noise + dyn.linear * float(state[0] @ state[0])
        latent_var.append(max(prior - k @ solved, posterior.noise_floor))
        path.append(latent)
        latents.append(latent)
        k_y = _kernel(rec, X, latent[None])[:, 0]
        solved_y = np.linalg.solve(K_y, k_y)
        poses.append(posterior.mean + Y.T @ solved_y)
        variance = max(rec.variance + rec.noise - k_y @ solved_y, posterior.noise_floor)
        pose_var.append(variance / posterior.weights**2)
    return np.array(latents), np.array(latent_var), np.array(poses), np.array(pose_var)


def _assert_matches_reference(
    steps: list[GeneratedStep], reference, clamp_names=None, atol: float = 1e-8
) -> None:
    latents, latent_var, poses, pose_var = reference
    if clamp_names is not None:
        lower, upper, _ = limits_arrays(clamp_names)
        poses = np.clip(poses, lower, upper)
    np.testing.assert_allclose([s.latent for s in steps], latents, rtol=0, atol=atol)
    np.testing.assert_allclose([s.rollout_pose for s in steps], poses, rtol=0, atol=atol)
    np.testing.assert_allclose([s.pose_variance for s in steps], pose_var, rtol=1e-6, atol=1e-12)
    # sigma_X^2 is ~1e-5 of a prior variance ~1: cancellation leaves ~1e-10 of either.
    np.testing.assert_allclose([s.latent_variance for s in steps], latent_var, rtol=0, atol=1e-9)


# -- generate mode: where it starts ---------------------------------------------------


def test_generated_commands_are_the_rollout_by_the_gp_formulas(model: GPDM) -> None:
    # Unclamped: no limits, so the command is the rollout's pose itself.
    stream = _stream(model, mode="generate", start_frame=20, clamp=False)
    np.testing.assert_array_equal(stream.latent_, model.latent_[20])
    steps = _steps(stream, 60)
    _assert_matches_reference(steps, _reference_rollout(model.posterior_, model.latent_[20:21], 60))
    assert all(s.phase is GeneratePhase.GENERATING and not s.final for s in steps)
    np.testing.assert_array_equal([s.pose for s in steps], [s.rollout_pose for s in steps])
    # Clamped, the same rollout clipped to the NAO limits.
    clamped = _steps(_stream(model, mode="generate", start_frame=20), 60)
    _assert_matches_reference(
        clamped, _reference_rollout(model.posterior_, model.latent_[20:21], 60), model.joint_names_
    )


def test_a_second_order_model_starts_from_the_frame_and_the_one_before(
    second_order: GPDM,
) -> None:
    posterior = second_order.posterior_
    X = posterior.latent
    assert posterior.dynamics_order == 2
    cases = {
        "frame 20": ({"start_frame": 20}, X[19:21]),
        "phase 0.5": ({"start_phase": 0.5}, X[41:43]),  # int(0.5 * 85) = 42
        # The first frame has no frame before it, and a latent point alone: at rest.
        "first frame": ({}, X[0:1]),
        "latent": ({"start_latent": tuple(X[30])}, X[30:31]),
    }
    for name, (settings, recent) in cases.items():
        stream = _stream(second_order, mode="generate", clamp=False, **settings)
        np.testing.assert_array_equal(stream.start_state_, recent, err_msg=name)
        # Rounding grows along a second-order rollout: 1.6e-8 apart after 35 steps.
        reference = _reference_rollout(posterior, recent, 40)
        _assert_matches_reference(_steps(stream, 40), reference, atol=1e-6)
    # The node's rollout is the model's own (GPDM.rollout from the same two points).
    stream = _stream(second_order, mode="generate", start_frame=20, clamp=False)
    expected = second_order.rollout(X[19:21], 40)[1:]
    np.testing.assert_allclose([s.latent for s in _steps(stream, 40)], expected, atol=1e-12)


def test_start_phase_and_frame_pick_the_training_latent(model: GPDM) -> None:
    X = model.latent_
    assert np.array_equal(_stream(model, mode="generate").start_state_, X[0:1])
    assert np.array_equal(_stream(model, mode="generate", start_phase=0.5).start_state_, X[42:43])
    assert np.array_equal(_stream(model, mode="generate", start_frame=84).start_state_, X[84:85])
    # The filter and continue modes have no configured start.
    assert _stream(model).start_state_ is None and not _stream(model).generating


@pytest.mark.parametrize(
    ("settings", "field", "message"),
    [
        ({"start_latent": (1.0, 2.0, 3.0), "start_frame": 3}, "start_latent", "give one"),
        ({"start_frame": 3, "start_phase": 0.5}, "start_frame", "and start_phase are given"),
        ({"start_phase": 1.0}, "start_phase", "must be below 1"),
        ({"start_phase": -0.1}, "start_phase", "must be >= 0"),
        ({"start_frame": -2}, "start_frame", "must be >= -1"),
        ({"blend_s": -1.0}, "blend_s", "must be >= 0"),
        ({"max_velocity_fraction": 0.0}, "max_velocity_fraction", "must be > 0"),
        ({"max_velocity_fraction": 1.5}, "max_velocity_fraction", "at most 1"),
        ({"live_pose_wait_s": -1.0}, "live_pose_wait_s", "must be >= 0"),
        ({"mode": "resume"}, "mode", "filter, generate, continue"),
    ],
)
def test_bad_generate_settings_name_the_parameter(settings: dict, field: str, message: str) -> None:
    with pytest.raises(NodeParameterError, match=message) as raised:
        PredictorSettings(**settings)
    assert raised.value.field == field


def test_a_start_the_model_does_not_have_names_the_parameter(model: GPDM) -> None:
    with pytest.raises(NodeParameterError, match="start_frame must be below 85") as raised:
        _stream(model, mode="generate", start_frame=85)
    assert raised.value.field == "start_frame"
    with pytest.raises(NodeParameterError, match="start_latent must be 3 finite numbers"):
        _stream(model, mode="generate", start_latent=(1.0, 2.0))


# -- blending in and out ----------------------------------------------------------------


def test_a_start_fades_the_live_offset_out_along_a_raised_cosine(model: GPDM) -> None:
    names = model.joint_names_
    stream = _stream(model, mode="generate", start_frame=10, clamp=False)
    start_pose = model.latent_to_pose(model.latent_[10])
    offset = np.linspace(-0.2, 0.2, len(names))
    # Extra names, another order: the live JointState is mapped by name.
    live_names = ["HeadYaw", *reversed(names)]
    stream.start(live_names, [0.3, *reversed(start_pose + offset)])
    steps = _steps(stream, 40)
    for k, step in enumerate(steps, start=1):
        expected = step.rollout_pose + (1.0 - _eased(k)) * offset
        np.testing.assert_allclose(step.pose, expected, rtol=0, atol=1e-12, err_msg=f"step {k}")
    phases = [s.phase for s in steps]
    assert phases == [GeneratePhase.BLENDING] * BLEND_STEPS + [GeneratePhase.GENERATING] * 15
    # The rollout under the blend is the one without it.
    plain = _steps(_stream(model, mode="generate", start_frame=10, clamp=False), 40)
    np.testing.assert_allclose([s.rollout_pose for s in steps], [s.rollout_pose for s in plain])


def test_a_start_far_from_the_motion_stays_within_the_velocity_limits(model: GPDM) -> None:
    names = model.joint_names_
    lower, upper, max_velocity = limits_arrays(names)
    max_step = max_velocity / RATE_HZ
    stream = _stream(model, mode="generate")
    # The NAO at its zero pose (clamped into the limits), all 26 joints published.
    body_lower, body_upper, _ = limits_arrays(BODY_JOINT_NAMES)
    live_body = np.clip(np.zeros(len(BODY_JOINT_NAMES)), body_lower, body_upper)
    live = np.clip(np.zeros(len(names)), lower, upper)
    stream.start(BODY_JOINT_NAMES, live_body)
    commands = np.array([live, *(s.pose for s in _steps(stream, 150))])
    start_gap = np.abs(commands[1] - model.latent_to_pose(model.latent_[0])).max()
    assert start_gap > 1.0  # far: a command straight to the motion would be a jump
    assert np.all(np.abs(np.diff(commands, axis=0)) <= max_step + 1e-12)
    assert np.all((commands >= lower) & (commands <= upper))
    # Half a half-fraction of the limits: the limiter slows only a too-fast motion.
    slow = _stream(model, mode="generate", max_velocity_fraction=0.25)
    slow.start(BODY_JOINT_NAMES, live_body)
    slow_commands = np.array([live, *(s.pose for s in _steps(slow, 150))])
    assert np.all(np.abs(np.diff(slow_commands, axis=0)) <= 0.25 * max_step + 1e-12)
    # Once faded in, the commands are the rollout's poses (the gait's own steps are
    # within the limits but for a knee hitting its limit now and then, 1e-3 rad).
    tail = _steps(stream, 100)
    gaps = np.abs([s.pose - s.rollout_pose for s in tail])
    assert gaps.max() < 0.01 and np.median(gaps) == 0.0


def test_stop_eases_into_holding_the_last_command(model: GPDM) -> None:
    stream = _stream(model, mode="generate", clamp=False)
    before = _steps(stream, 40)
    hold = before[-1].pose
    assert stream.stop() and stream.phase_ is GeneratePhase.STOPPING
    easing = _steps(stream, BLEND_STEPS)
    for k, step in enumerate(easing, start=1):
        expected = hold + (1.0 - _eased(k)) * (step.rollout_pose - hold)
        np.testing.assert_allclose(step.pose, expected, rtol=0, atol=1e-12, err_msg=f"step {k}")
        assert step.phase is GeneratePhase.STOPPING
    assert [s.final for s in easing] == [False] * (BLEND_STEPS - 1) + [True]
    np.testing.assert_array_equal(easing[-1].pose, hold)
    assert stream.generate_next() is None and not stream.generating
    assert stream.stop() is False  # nothing left to stop
    # No velocity jump either end: the first change continues the motion's; the last is
    # (1 - w) of the gap left, 0.4 % at 25 steps (1e-3 rad here, 2 % of a gait step).
    moving = np.abs(np.diff([s.pose for s in before], axis=0)).max(axis=1)
    changes = np.abs(np.diff([before[-1].pose, *(s.pose for s in easing)], axis=0)).max(axis=1)
    assert changes[0] <= 1.05 * moving.max()
    gap = np.abs(easing[-2].rollout_pose - hold).max()
    assert changes[-1] <= (1.0 - _eased(BLEND_STEPS - 1)) * gap + 1e-12
    assert changes[-1] < 0.05 * np.median(moving)
    # blend_s = 0: the next command is the held one, and final.
    at_once = _stream(model, mode="generate", blend_s=0.0)
    last = _steps(at_once, 5)[-1].pose
    at_once.stop()
    (final,) = _steps(at_once, 1)
    assert final.final and np.array_equal(final.pose, last)
    assert at_once.generate_next() is None


def test_generate_steps_end_the_motion_and_a_start_begins_it_again(model: GPDM) -> None:
    stream = _stream(model, mode="generate", generate_steps=10)
    first = _steps(stream, 10)
    assert stream.generate_next() is None and stream.generated == 10
    stream.start()  # again from the configured start, without a live pose
    again = _steps(stream, 10)
    np.testing.assert_array_equal([s.pose for s in again], [s.pose for s in first])


def test_the_pose_variance_grows_off_the_training_latents(model: GPDM) -> None:
    on = _steps(_stream(model, mode="generate", start_frame=30), 1)[0]
    # Started 0.4 of the latent's extent beyond it (inside the box generation keeps to),
    # the first step is still off the latents (the rollout heads back): its variance is
    # near the prior's, k(x, x) / w^2, and 144x the variance on the latents (measured).
    edge = model.latent_.max(axis=0) + 0.4 * np.ptp(model.latent_, axis=0)
    off = _steps(_stream(model, mode="generate", start_latent=tuple(edge)), 1)[0]
    rec = model.posterior_.reconstruction_kernel
    prior = (rec.variance + rec.noise) / model.posterior_.weights**2
    assert np.all(off.pose_variance <= prior)
    assert np.all(off.pose_variance > 50 * on.pose_variance)


def test_a_rollout_that_leaves_the_training_latents_eases_out(
    model: GPDM, monkeypatch: pytest.MonkeyPatch
) -> None:
    import nao_gpdm.streaming as streaming

    # The box shrunk to the middle half of the latent's extent: the walk's rollout,
    # started inside, leaves it within a cycle, as a diverging one leaves the real box.
    monkeypatch.setattr(streaming, "LATENT_BOUND_FACTOR", -0.25)
    X = model.latent_
    low, high = X.min(axis=0) + 0.25 * np.ptp(X, axis=0), X.max(axis=0) - 0.25 * np.ptp(X, axis=0)
    inside = np.flatnonzero(np.all((X >= low) & (X <= high), axis=1))
    assert inside.size, "no training latent in the middle half"
    stream = _stream(model, mode="generate", clamp=False, start_frame=int(inside[0]))
    steps = [stream.generate_next() for _ in range(200)]
    out = next(
        i for i, s in enumerate(steps) if s is not None and s.phase is GeneratePhase.STOPPING
    )
    assert stream.left_latents_ and steps[out - 1].phase is GeneratePhase.GENERATING
    easing = steps[out : out + BLEND_STEPS]
    assert [s.final for s in easing] == [False] * (BLEND_STEPS - 1) + [True]
    assert all(s is None for s in steps[out + BLEND_STEPS :])
    # Frozen at the last step inside, easing from the last command into holding it.
    hold, frozen = steps[out - 1].pose, steps[out - 1].rollout_pose
    for k, step in enumerate(easing, start=1):
        np.testing.assert_array_equal(step.latent, steps[out - 1].latent)
        expected = hold + (1.0 - _eased(k)) * (frozen - hold)
        np.testing.assert_allclose(step.pose, expected, rtol=0, atol=1e-12)
    # A start outside the box: nothing is commanded without a pose to ease from ...
    far = tuple(model.latent_.max(axis=0) + 5.0 * np.ptp(model.latent_, axis=0))
    monkeypatch.setattr(streaming, "LATENT_BOUND_FACTOR", 0.5)
    lost = _stream(model, mode="generate", start_latent=far)
    assert lost.generate_next() is None and lost.left_latents_ and not lost.generating
    # ... and with one, the commands ease into holding it.
    live = model.latent_to_pose(model.latent_[0])
    lost.start(model.joint_names_, live)
    held = _steps(lost, BLEND_STEPS)
    assert held[-1].final and lost.left_latents_
    np.testing.assert_allclose(held[-1].pose, np.clip(live, *limits_arrays(model.joint_names_)[:2]))


# -- continue mode: take over from the filtered latent ------------------------------------


def _drive_with_training_motion(
    stream: StreamPredictor, servo: ServoModel, poses: np.ndarray, seconds: float, input_hz: float
) -> list[Prediction]:
    """The servo plays ``poses`` (a trajectory at the model rate) while the stream filters
    its measured joints at ``input_hz``; the predictions, one per input."""
    names = servo.joint_names
    servo.set_trajectory(names, np.arange(len(poses)) / RATE_HZ, poses)
    predictions = []
    for k in range(int(seconds * input_hz)):
        state = servo.step(1.0 / input_hz)
        result = stream.process(names, state.measured, int((1 + k / input_hz) * 1e9))
        assert isinstance(result, Prediction), result
        predictions.append(result)
    return predictions


@pytest.mark.parametrize("continue_from", ["training", "filtered"])
def test_continue_mode_takes_over_without_a_jump_and_keeps_the_gait(
    model: GPDM, walk: TrainingData, continue_from: str
) -> None:
    names = model.joint_names_
    data = walk.sequences[0]
    _, _, max_velocity = limits_arrays(names)
    stream = _stream(model, mode="continue", continue_from=continue_from)
    assert stream.generate_next() is None  # filtering until told to take over
    servo = ServoModel(names, initial_positions=data[0])
    # The robot walks for 2.5 s (sim rate, 100 Hz) under another driver.
    last = _drive_with_training_motion(stream, servo, data, 2.5, input_hz=100.0)[-1]
    robot_at_take_over = servo.positions_.copy()
    stream.take_over(last, age_s=0.01)
    measured, commands = [], []
    for _ in range(int(40 * RATE_HZ)):
        step = stream.generate_next()
        assert step is not None
        commands.append(step.pose)
        servo.set_command(names, step.pose)
        for _ in range(4):
            state = servo.step(0.01)
        measured.append(state.measured)
    commands, measured = np.array(commands), np.array(measured)
    # The first command is the filter's next pose, but for the fade's first sliver of
    # the offset from where the rollout starts (the next latent, or the training frame
    # nearest it).
    X = model.latent_
    nearest = X[np.argmin(np.sum((X - last.step.next_latent) ** 2, axis=1))]
    start = last.step.next_latent if continue_from == "filtered" else nearest
    offset = np.abs(last.next_pose - model.latent_to_pose(start))
    assert np.all(np.abs(commands[0] - last.next_pose) <= _eased(1) * offset + 1e-9)
    # No jump: the take-over moves the joints no more than the gait's own steps do.
    gait_step = np.abs(np.diff(data, axis=0)).max(axis=0)
    assert np.all(np.abs(commands[0] - robot_at_take_over) <= gait_step + 0.05)
    assert np.all(np.abs(np.diff(commands, axis=0)) <= max_velocity / RATE_HZ + 1e-12)
    # The robot keeps walking: the gait's period and amplitude, on every joint.
    report = rollout_report(measured, data)
    assert report["settles"], report
    tail = measured[len(measured) // 2 :]
    period_ratio = dominant_period(tail) / dominant_period(data)
    amplitude = np.ptp(tail, axis=0) / np.ptp(data, axis=0)
    print(f"period ratio {period_ratio:.3f}, amplitude ratios {np.round(amplitude, 3)}")
    assert abs(period_ratio - 1.0) <= 0.05
    assert np.all(amplitude >= 0.8), dict(zip(names, amplitude))
    # Stopped, it eases out and filters again.
    assert stream.stop()
    assert _steps(stream, BLEND_STEPS)[-1].final and not stream.generating
    resumed = stream.process(names, servo.step(0.01).measured, int(100e9))
    assert isinstance(resumed, Prediction)


def test_taking_over_from_the_nearest_training_frame_stays_on_the_cycle(
    model: GPDM, walk: TrainingData
) -> None:
    """Every 0.1 s of a 3.5 s walk, take over: from the nearest training frame the
    rollout never leaves the training latent's box (the guard's), so it never stops."""
    data = walk.sequences[0]
    stream = _stream(model, mode="continue")
    servo = ServoModel(model.joint_names_, initial_positions=data[0])
    predictions = _drive_with_training_motion(stream, servo, data, 3.5, input_hz=100.0)
    left = {"training": 0, "filtered": 0}
    for continue_from in left:
        taker = _stream(model, mode="continue", continue_from=continue_from)
        for prediction in predictions[50::10]:
            taker.take_over(prediction)
            for _ in range(100):  # the excursions measured came within 30 steps
                if taker.generate_next() is None:
                    break
            left[continue_from] += taker.left_latents_
    print(f"take-overs that left the training latents (of {len(predictions[50::10])}): {left}")
    assert left["training"] == 0


def test_take_over_refuses_without_a_recent_input(model: GPDM, walk: TrainingData) -> None:
    stream = _stream(model, mode="continue")
    with pytest.raises(GenerateError, match="no input has been filtered yet"):
        stream.take_over(None)
    servo = ServoModel(model.joint_names_, initial_positions=walk.sequences[0][0])
    last = _drive_with_training_motion(stream, servo, walk.sequences[0], 0.2, input_hz=25.0)[-1]
    with pytest.raises(GenerateError, match=r"arrived 0.80 s ago, more than reset_gap_s \(0.5"):
        stream.take_over(last, age_s=0.8)
    assert not stream.generating
    with pytest.raises(GenerateError, match="in continue mode use take_over"):
        stream.start()
    with pytest.raises(GenerateError, match="continue mode's, not generate's"):
        _stream(model, mode="generate").take_over(last)


# -- benchmarks/generate.py's decay time ---------------------------------------------------


@pytest.fixture(scope="module")
def generate_bench():
    import importlib.util
    import sys

    path = Path(__file__).resolve().parents[1] / "benchmarks" / "generate.py"
    spec = importlib.util.spec_from_file_location("generate_bench", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    try:
        spec.loader.exec_module(module)
        yield module
    finally:
        sys.modules.pop(spec.name, None)


def test_the_benchmarks_decay_time_of_known_cycles(generate_bench) -> None:
    rate = 25.0
    t = np.arange(0, 60, 1 / rate)
    cycle = np.column_stack([np.sin(2 * np.pi * t), 0.5 * np.cos(2 * np.pi * t)])  # 1 s period
    data = cycle[:100]
    decay = generate_bench.seconds_until_decay
    assert decay(cycle, data, rate) is None  # still moving at the end
    stops = np.where(t[:, None] < 20.0, cycle, cycle[500])  # holds still from 20 s
    assert decay(stops, data, rate) == pytest.approx(20.0)
    # Exponential decay, tau = 5 s: a window's amplitude falls below 0.1 at tau ln 10
    # (11.5 s), within the window (1 s) holding its peak.
    fading = cycle * np.exp(-t / 5.0)[:, None]
    assert abs(decay(fading, data, rate) - 5.0 * math.log(10.0)) <= 1.0
    # Diverged (NaN from 30 s): it died when it ran off.
    diverged = np.where(t[:, None] < 30.0, cycle, np.nan)
    assert decay(diverged, data, rate) == pytest.approx(30.0)
