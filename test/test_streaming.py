"""The predictor's ROS-free core: JointState-like inputs in, predictions or rejections out.

Predictions are checked against a separate :class:`LatentFilter` fed the same poses in
the model's joint order (mapped here by hand, not by the core's mapper) and clipped to
the joint limits of :func:`limits_arrays`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from nao_gpdm.exceptions import ModelMismatchError, ParameterError
from nao_gpdm.gpdm import GPDM
from nao_gpdm.joints import DEFAULT_JOINT_NAMES, limits_arrays
from nao_gpdm.model_io import load_model, save_model
from nao_gpdm.online import LatentFilter
from nao_gpdm.streaming import (
    Prediction,
    PredictorSettings,
    Rejection,
    RejectReason,
    StreamPredictor,
)

NAMES = list(DEFAULT_JOINT_NAMES)
STEP_S = 0.01
STEP_NS = 10_000_000
T0 = 1_700_000_000_000_000_000
HORIZON = 5


@pytest.fixture(scope="module")
def model(tiny_model_path: Path) -> GPDM:
    return load_model(tiny_model_path)  # what the node runs on


@pytest.fixture(scope="module")
def held_out(tiny_walk: np.ndarray) -> np.ndarray:
    return tiny_walk[200:260]


def _settings(**options: object) -> PredictorSettings:
    options.setdefault("horizon", HORIZON)
    options.setdefault("rate_hz", 1 / STEP_S)
    return PredictorSettings(**options)


def _stream(model: GPDM, **options: object) -> StreamPredictor:
    return StreamPredictor(model, _settings(**options))


def _prediction(result: Prediction | Rejection) -> Prediction:
    assert isinstance(result, Prediction), result
    return result


def _rejection(result: Prediction | Rejection) -> Rejection:
    assert isinstance(result, Rejection), result
    return result


def _assert_same(a: Prediction, b: Prediction) -> None:
    np.testing.assert_allclose(a.step.latent, b.step.latent, rtol=0, atol=1e-12)
    np.testing.assert_allclose(a.next_pose, b.next_pose, rtol=0, atol=1e-12)
    np.testing.assert_allclose(a.horizon, b.horizon, rtol=0, atol=1e-12)


def test_predictions_are_the_filter_steps_clamped_to_the_joint_limits(
    model: GPDM, held_out: np.ndarray
) -> None:
    lower, upper, _ = limits_arrays(NAMES)
    stream = _stream(model)
    reference = LatentFilter(model, horizon=HORIZON)
    poses = held_out[:30].copy()
    # Push the knees past their upper limit on the last frames, so the clamp has work.
    knee = NAMES.index("LKneePitch")
    poses[-5:, knee] = upper[knee] + 0.2
    clamped_any = False
    for i, pose in enumerate(poses):
        stamp = T0 + i * STEP_NS
        result = _prediction(stream.process(NAMES, pose.tolist(), stamp))
        step = reference.step(pose)
        assert result.stamp_ns == stamp
        assert result.next_stamp_ns == stamp + STEP_NS
        assert result.missing == ()
        np.testing.assert_allclose(result.step.latent, step.latent, rtol=0, atol=1e-12)
        np.testing.assert_allclose(result.step.next_latent, step.next_latent, rtol=0, atol=1e-12)
        np.testing.assert_allclose(result.step.next_pose, step.next_pose, rtol=0, atol=1e-12)
        np.testing.assert_allclose(
            result.next_pose, np.clip(step.next_pose, lower, upper), rtol=0, atol=1e-12
        )
        assert result.horizon.shape == (HORIZON, len(NAMES))
        np.testing.assert_allclose(
            result.horizon, np.clip(step.horizon, lower, upper), rtol=0, atol=1e-12
        )
        assert np.all(result.horizon >= lower) and np.all(result.horizon <= upper)
        clamped_any |= bool(np.any(step.next_pose > upper))
    assert clamped_any, "the test never exercised the clamp"
    # Without clamping the raw filter output passes through.
    unclamped = _stream(model, clamp=False)
    last = None
    for i, pose in enumerate(poses):
        last = _prediction(unclamped.process(NAMES, pose, T0 + i * STEP_NS))
    assert last is not None and last.next_pose[knee] > upper[knee]


def test_reordered_and_extra_names_give_the_canonical_prediction(
    model: GPDM, held_out: np.ndarray
) -> None:
    canonical, shuffled = _stream(model), _stream(model)
    rng = np.random.default_rng(3)
    extra = ["RHipYawPitch", "LHand", "RHand", "SomethingElse"]
    for i, pose in enumerate(held_out[:15]):
        order = rng.permutation(len(NAMES) + len(extra))
        names = np.array(NAMES + extra)[order].tolist()
        values = np.concatenate([pose, rng.uniform(-1, 1, len(extra))])[order]
        stamp = T0 + i * STEP_NS
        a = _prediction(canonical.process(NAMES, pose, stamp))
        b = _prediction(shuffled.process(names, values.tolist(), stamp))
        _assert_same(a, b)
        assert b.missing == ()


def test_a_missing_joint_is_predicted_from_the_rest(model: GPDM, held_out: np.ndarray) -> None:
    stream = _stream(model)
    reference = LatentFilter(model, horizon=HORIZON)
    lower, upper, _ = limits_arrays(NAMES)
    gone = NAMES.index("HeadYaw")
    names = NAMES[:gone] + NAMES[gone + 1 :]
    firsts = []
    for i, pose in enumerate(held_out[:6]):
        result = _prediction(stream.process(names, np.delete(pose, gone), T0 + i * STEP_NS))
        assert result.missing == ("HeadYaw",)
        firsts.append(stream.new_missing(result.missing))
        with_nan = pose.copy()
        with_nan[gone] = np.nan
        step = reference.step(with_nan)
        assert np.all(np.isfinite(result.next_pose))  # HeadYaw restored from the latent
        np.testing.assert_allclose(result.step.latent, step.latent, rtol=0, atol=1e-12)
        np.testing.assert_allclose(
            result.next_pose, np.clip(step.next_pose, lower, upper), rtol=0, atol=1e-12
        )
    assert firsts == [True] + [False] * 5
    # Another set of missing joints is new once; no missing joints is never "new".
    assert stream.new_missing(("HeadYaw", "HeadPitch")) is True
    assert stream.new_missing(("HeadYaw", "HeadPitch")) is False
    assert stream.new_missing(()) is False


def test_too_many_missing_or_nan_joints_are_rejected_with_their_names(
    model: GPDM, held_out: np.ndarray
) -> None:
    stream = _stream(model)
    pose = held_out[0]
    few = NAMES[:5]
    rejected = _rejection(stream.process(few, pose[:5], T0))
    assert rejected.reason is RejectReason.TOO_FEW_JOINTS
    assert rejected.first_of_kind
    for name in NAMES[5:]:
        assert name in rejected.detail
    assert "HeadYaw" not in rejected.detail

    nan_pose = pose.copy()
    nan_pose[2:16] = np.nan  # 14 of 23 gone, more than half
    nan_pose[16] = np.inf
    rejected = _rejection(stream.process(NAMES, nan_pose, T0 + STEP_NS))
    assert rejected.reason is RejectReason.TOO_FEW_JOINTS
    assert not rejected.first_of_kind
    assert "15 of 23" in rejected.detail
    for name in NAMES[2:17]:
        assert name in rejected.detail
    # A rejected message leaves the filter untouched: the next good one is a first frame.
    fresh = LatentFilter(model, horizon=HORIZON).step(pose)
    result = _prediction(stream.process(NAMES, pose, T0 + 2 * STEP_NS))
    np.testing.assert_allclose(result.step.latent, fresh.latent, rtol=0, atol=1e-12)


def test_malformed_duplicate_and_out_of_order_messages(model: GPDM, held_out: np.ndarray) -> None:
    stream = _stream(model)
    reference = LatentFilter(model, horizon=HORIZON)
    pose = held_out[0]
    results: list[Prediction | Rejection] = []

    def send(names: list[str], positions: object, stamp: int) -> Prediction | Rejection:
        results.append(stream.process(names, positions, stamp))
        return results[-1]

    good = _prediction(send(NAMES, pose, T0))
    reference.step(pose)
    assert good.stamp_ns == T0

    short = _rejection(send(NAMES, pose[:20], T0 + STEP_NS))
    assert short.reason is RejectReason.MALFORMED and short.first_of_kind
    assert "23 names but 20 positions" in short.detail
    again = _rejection(send(NAMES + ["LHand"], pose, T0 + STEP_NS))
    assert again.reason is RejectReason.MALFORMED and not again.first_of_kind
    repeated = _rejection(send(NAMES + ["HeadYaw"], np.append(pose, 0.0), T0 + STEP_NS))
    assert repeated.reason is RejectReason.MALFORMED and "HeadYaw" in repeated.detail

    duplicate = _rejection(send(NAMES, held_out[1], T0))
    assert duplicate.reason is RejectReason.DUPLICATE_STAMP and duplicate.first_of_kind
    assert str(T0) in duplicate.detail
    assert _rejection(send(NAMES, held_out[1], T0)).first_of_kind is False

    earlier = _rejection(send(NAMES, held_out[1], T0 - 3 * STEP_NS))
    assert earlier.reason is RejectReason.OUT_OF_ORDER and earlier.first_of_kind
    assert "30.000 ms before" in earlier.detail
    assert not _rejection(send(NAMES, held_out[1], T0 - STEP_NS)).first_of_kind

    # None of the rejections touched the filter: the stream goes on as the reference.
    later = _prediction(send(NAMES, held_out[1], T0 + STEP_NS))
    step = reference.step(held_out[1])
    np.testing.assert_allclose(later.step.latent, step.latent, rtol=0, atol=1e-12)
    assert later.next_stamp_ns == T0 + 2 * STEP_NS

    status = stream.status()
    assert status["inputs"] == len(results) == 9
    assert status["outputs"] == 2
    assert status["dropped"] == 7 == status["inputs"] - status["outputs"]
    assert status["dropped_malformed"] == 3
    assert status["dropped_duplicate_stamp"] == 2
    assert status["dropped_out_of_order"] == 2
    assert status["dropped_too_few_joints"] == 0
    assert status["dropped_failed"] == 0
    assert status["filter_resets"] == 0
    assert status["compute_p99_ms"] >= status["compute_p50_ms"] > 0
    assert np.isfinite(status["pose_std_rad"]) and status["pose_std_rad"] > 0


def test_a_long_stamp_gap_restarts_the_filter(model: GPDM, held_out: np.ndarray) -> None:
    stream = _stream(model, reset_gap_s=0.5)
    reference = LatentFilter(model, horizon=HORIZON)
    for i, pose in enumerate(held_out[:10]):
        stream.process(NAMES, pose, T0 + i * STEP_NS)
        reference.step(pose)
    last = T0 + 9 * STEP_NS
    # 0.4 s later: still the same stream, the prior 40 model steps on.
    kept = _prediction(stream.process(NAMES, held_out[10], last + 400_000_000))
    np.testing.assert_allclose(
        kept.step.latent, reference.step(held_out[10], steps=40).latent, rtol=0, atol=1e-12
    )
    assert stream.resets == 0
    # 0.6 s later: a new start, as a fresh filter without a prior.
    restarted = _prediction(stream.process(NAMES, held_out[40], last + 1_000_000_000))
    fresh = LatentFilter(model, horizon=HORIZON).step(held_out[40])
    np.testing.assert_allclose(restarted.step.latent, fresh.latent, rtol=0, atol=1e-12)
    np.testing.assert_allclose(restarted.step.next_pose, fresh.next_pose, rtol=0, atol=1e-12)
    assert stream.resets == 1 and stream.status()["filter_resets"] == 1
    with_prior = reference.step(held_out[40])  # the prior moves this one elsewhere
    assert not np.allclose(with_prior.latent, fresh.latent, rtol=0, atol=1e-9)


def test_skipped_inputs_are_counted_and_the_next_one_restarts_the_filter(
    model: GPDM, held_out: np.ndarray
) -> None:
    stream = _stream(model)
    for i, pose in enumerate(held_out[:10]):
        stream.process(NAMES, pose, T0 + i * STEP_NS, received_ns=T0 + i * STEP_NS)
    stream.skip_inputs(0)  # nothing skipped: nothing changes
    assert stream.status()["coalesced"] == 0 and stream.resets == 0
    # 30 skipped (0.3 s, under reset_gap_s); then 300 (3 s) that arrived at once: the
    # leap ahead is not an outlier, and each newest is predicted as a fresh start.
    for skipped, k in ((30, 40), (300, 341)):
        stream.skip_inputs(skipped)
        newest = _prediction(
            stream.process(NAMES, held_out[k % 60], T0 + k * STEP_NS, received_ns=T0 + 10 * STEP_NS)
        )
        fresh = LatentFilter(model, horizon=HORIZON).step(held_out[k % 60])
        np.testing.assert_allclose(newest.step.latent, fresh.latent, rtol=0, atol=1e-12)
    status = stream.status()
    assert status["coalesced"] == 330 and status["filter_resets"] == 2
    assert status["inputs"] == 12 == status["outputs"] and status["dropped"] == 0
    # And the stream goes on from there.
    _prediction(stream.process(NAMES, held_out[42], T0 + 342 * STEP_NS))


def test_counters_add_up_over_a_mixed_stream(model: GPDM, held_out: np.ndarray) -> None:
    stream = _stream(model)
    rng = np.random.default_rng(7)
    stamp = T0
    for pose in held_out:
        kind = rng.integers(5)
        stamp += STEP_NS
        if kind == 0:
            stream.process(NAMES, pose[:-1], stamp)
        elif kind == 1:
            stream.process(NAMES, np.full(len(NAMES), np.nan), stamp)
        elif kind == 2:
            stream.process(NAMES, pose, stamp - 5 * STEP_NS)
        else:
            stream.process(NAMES, pose, stamp)
    status = stream.status()
    assert status["inputs"] == len(held_out)
    assert status["inputs"] == status["outputs"] + status["dropped"]
    by_reason = sum(status[f"dropped_{reason.value}"] for reason in RejectReason)
    assert by_reason == status["dropped"] > 0
    assert status["outputs"] > 0


def test_generate_is_the_models_rollout_clamped(model: GPDM) -> None:
    lower, upper, _ = limits_arrays(NAMES)
    stream = _stream(model)
    latent, poses = stream.generate(model.latent_[0], 20)
    expected_latent = model.rollout(model.latent_[0], 20)
    np.testing.assert_allclose(latent, expected_latent, rtol=0, atol=1e-12)
    expected = np.clip(model.latent_to_pose(expected_latent), lower, upper)
    np.testing.assert_allclose(poses, expected, rtol=0, atol=1e-12)


def test_constructor_errors_say_what_to_fix(model: GPDM, tiny_walk: np.ndarray) -> None:
    nameless = GPDM(n_outer=1, n_inner=2).fit(tiny_walk[:60])
    with pytest.raises(ModelMismatchError, match="no joint names; fit it with joint_names"):
        StreamPredictor(nameless, _settings())
    foreign = GPDM(n_outer=1, n_inner=2).fit(tiny_walk[:60], [f"joint{i}" for i in range(23)])
    with pytest.raises(ModelMismatchError, match=r"joint0.*not NAO joints.*clamp off"):
        StreamPredictor(foreign, _settings())
    assert StreamPredictor(foreign, _settings(clamp=False)).joint_names[0] == "joint0"
    # The rate: given, or the model file's; a model without one needs it given.
    assert StreamPredictor(model, _settings(rate_hz=0.0)).step_ns == STEP_NS
    with pytest.raises(ParameterError, match="rate_hz is 0.*set rate_hz") as raised:
        StreamPredictor(foreign, _settings(rate_hz=0.0, clamp=False))
    assert raised.value.field == "rate_hz"
    with pytest.raises(ParameterError, match="start_latent must be 3 finite numbers"):
        StreamPredictor(model, _settings(mode="generate", start_latent=(1.0, 2.0)))


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("mode", "bogus", "mode must be one of filter, generate"),
        ("horizon", 0, "horizon must be >= 1, got 0"),
        ("rate_hz", -0.01, "rate_hz must be >= 0"),
        ("rate_hz", float("nan"), "rate_hz must be a finite real number"),
        ("rate_hz", float("inf"), "rate_hz must be a finite real number"),
        ("reset_gap_s", 0.0, "reset_gap_s must be positive"),
        ("reset_gap_s", -1.0, "reset_gap_s must be positive"),
        ("reset_gap_s", float("nan"), "reset_gap_s must be positive"),
        ("clamp", 1, "clamp must be true or false"),
        ("min_observed", -1, "min_observed must be >= 0"),
        ("start_latent", (0.0, float("nan")), "start_latent must be finite numbers"),
        ("generate_steps", -1, "generate_steps must be >= 0, got -1"),
        ("wait_for_subscribers", -1, "wait_for_subscribers must be >= 0, got -1"),
        ("input_reliability", "sometimes", "input_reliability must be one of reliable"),
        ("qos_depth", 0, "qos_depth must be >= 1, got 0"),
        ("coalesce_backlog", -1, "coalesce_backlog must be >= 0, got -1"),
        ("coalesce_backlog", 1000, r"coalesce_backlog must be 0 \(never\) or below qos_depth"),
        ("markers_period_s", -1.0, "markers_period_s must be >= 0"),
        ("diagnostics_period_s", -1.0, "diagnostics_period_s must be >= 0"),
    ],
)
def test_settings_name_the_parameter_to_fix(field: str, value: object, message: str) -> None:
    with pytest.raises(ParameterError, match=message) as raised:
        PredictorSettings(**{field: value})
    assert raised.value.field == field


def test_settings_are_frozen_plain_values() -> None:
    settings = PredictorSettings(rate_hz=np.float64(50.0), start_latent=[1, 2, 3])
    assert settings.rate_hz == 50.0 and type(settings.rate_hz) is float
    assert settings.start_latent == (1.0, 2.0, 3.0)
    with pytest.raises(AttributeError):
        settings.horizon = 3  # type: ignore[misc]


def test_min_observed_reaches_the_filter(model: GPDM, held_out: np.ndarray) -> None:
    assert _stream(model).filter.min_observed == 12  # the filter's default: half of 23
    stream = _stream(model, min_observed=20)
    assert stream.filter.min_observed == 20
    rejected = _rejection(stream.process(NAMES[:19], held_out[0][:19], T0))
    assert rejected.reason is RejectReason.TOO_FEW_JOINTS
    assert "at least 20 are needed" in rejected.detail


def test_generate_next_steps_the_rollout_and_stops(model: GPDM) -> None:
    lower, upper, _ = limits_arrays(NAMES)
    start = model.latent_[5]
    stream = _stream(model, mode="generate", start_latent=tuple(start), generate_steps=4)
    np.testing.assert_array_equal(stream.latent_, start)
    steps = [stream.generate_next() for _ in range(6)]
    assert steps[4:] == [None, None] and stream.generated == 4
    expected = model.rollout(start, 4)
    for i, step in enumerate(steps[:4]):
        latent, pose = step.latent, step.pose
        np.testing.assert_allclose(latent, expected[i + 1], rtol=0, atol=1e-12)
        expected_pose = np.clip(model.latent_to_pose(expected[i + 1][None, :])[0], lower, upper)
        np.testing.assert_allclose(pose, expected_pose, rtol=0, atol=1e-9)
    # The default start is the first training latent; 0 steps means forever.
    forever = _stream(model, mode="generate")
    np.testing.assert_array_equal(forever.latent_, model.latent_[0])
    assert all(forever.generate_next() is not None for _ in range(10))


def test_model_file_round_trip_keeps_the_joint_names(model: GPDM, tmp_path: Path) -> None:
    # The node loads models from files: the loaded model must drive the core as fitted.
    path = save_model(model, tmp_path / "again.npz", metadata={"rate_hz": 100.0})
    loaded = load_model(path)
    assert loaded.joint_names_ == tuple(NAMES)
    assert loaded.metadata_["rate_hz"] == 100.0
