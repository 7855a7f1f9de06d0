"""The one road from recordings to training arrays (nao_gpdm.datasets).

The bags are written with the project's own writer, with a gap in them where a
test needs one: ``fit`` and ``train`` must read the same (first) segment of the
same bag, joints that do not move must be dropped by one rule, and each bad
input must fail with its own error type before any fitting.
"""

from __future__ import annotations

import logging
import pickle
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("mcap")
pytest.importorskip("rosbags")

from nao_gpdm import cli  # noqa: E402
from nao_gpdm.bag.convert import joint_state_cdr, write_motion_bag  # noqa: E402
from nao_gpdm.bag.msgdefs import message_definition  # noqa: E402
from nao_gpdm.bag.writer import BagWriter  # noqa: E402
from nao_gpdm.datasets import (  # noqa: E402
    MAX_BAD_FRACTION,
    MAX_NAN_FRACTION,
    STATIC_JOINT_STD,
    BadMessagesError,
    BagNotFoundError,
    JointNotInBagError,
    NaNRecordingError,
    NotABagError,
    TooFewFramesError,
    TopicNotFoundError,
    TrainingInputError,
    expand_inputs,
    load_motion,
    load_training_data,
    moving_joints,
    parse_joint_spec,
    recorded_joint_names,
    save_motion,
    select_joints,
)
from nao_gpdm.exceptions import DataError, ParameterError  # noqa: E402
from nao_gpdm.gpdm import GPDM  # noqa: E402
from nao_gpdm.joints import DEFAULT_JOINT_NAMES  # noqa: E402
from nao_gpdm.model_io import load_model  # noqa: E402
from nao_gpdm.motion import Motion  # noqa: E402
from nao_gpdm.synth import synthesize  # noqa: E402
from nao_gpdm.training import TrainingConfig, TrainingConfigError  # noqa: E402
from nao_gpdm.webots import read_webots_motion  # noqa: E402

EPOCH_NS = 1_700_000_000 * 10**9
STEP_NS = 10_000_000  # 100 Hz
FIRST, SECOND = 80, 150  # frames of the two segments; the second is the longer one
GAP_NS = 500_000_000  # far beyond the reader's max_gap_s (0.1 s)
FAST = {"n_frames": 50, "n_outer": 1, "n_inner": 2}


@contextmanager
def joint_state_writer(path: Path, topic: str = "/joint_states") -> Iterator[BagWriter]:
    """A bag writer with one JointState topic added (unflushed: the tests write offline)."""
    with BagWriter(path, flush_interval_s=None) as writer:
        writer.add_topic(
            topic,
            "sensor_msgs/msg/JointState",
            definition=message_definition("sensor_msgs/msg/JointState", source="typestore"),
        )
        yield writer


def write_joint_states(path: Path, names, rows: np.ndarray, stamps_ns, topic="/joint_states"):
    """A JointState bag of raw rows (NaN allowed) at the given stamps."""
    with joint_state_writer(path, topic) as writer:
        for row, stamp in zip(rows, stamps_ns):
            writer.write(topic, joint_state_cdr(names, row, int(stamp)), int(stamp))
    return path


def gap_stamps(first: int, second: int) -> np.ndarray:
    """100 Hz stamps with one gap of GAP_NS after ``first`` messages."""
    stamps = EPOCH_NS + np.arange(first + second, dtype=np.int64) * STEP_NS
    stamps[first:] += GAP_NS
    return stamps


@pytest.fixture(scope="module")
def walk() -> Motion:
    return synthesize("walk_forward", FIRST + SECOND, seed=2)


@pytest.fixture(scope="module")
def gap_bag(tmp_path_factory, walk) -> Path:
    path = tmp_path_factory.mktemp("gap") / "walk_gap"
    return write_joint_states(path, walk.joint_names, walk.positions, gap_stamps(FIRST, SECOND))


# -- the segment rule --------------------------------------------------------------------------


def test_a_bag_with_a_gap_reads_as_its_first_segment(gap_bag, walk, caplog):
    with caplog.at_level(logging.WARNING, logger="nao_gpdm.datasets"):
        motion = load_motion(gap_bag)
    assert motion.n_frames == FIRST  # not the longer second segment
    assert motion.source == f"{gap_bag}:/joint_states[0:{FIRST}]"
    np.testing.assert_allclose(motion.positions, walk.positions[:FIRST], rtol=0, atol=1e-12)
    assert "2 gap-free segments; using the first" in caplog.text

    data = load_training_data(gap_bag, TrainingConfig(**FAST, joint_names=()))
    (source,) = data.sources
    assert (source.segment, source.available_frames) == (motion.source, FIRST)
    assert source.problems == {"gap": 1}
    columns = [walk.joint_names.index(n) for n in data.joint_names]
    np.testing.assert_allclose(data.sequences[0], walk.positions[:50, columns], atol=1e-12)
    np.testing.assert_allclose(data.held_out[0], walk.positions[50:FIRST, columns], atol=1e-12)


def test_the_window_must_fit_in_the_first_segment(gap_bag):
    # The second segment alone would hold 100 frames; the rule does not fall back to it.
    with pytest.raises(TooFewFramesError, match=f"{FIRST} frames"):
        load_training_data(gap_bag, TrainingConfig(**{**FAST, "n_frames": 100}))


def test_fit_and_train_read_the_same_frames_of_a_bag(gap_bag, tmp_path, capsys):
    common = ["--train-frames", "50", "-I", "1", "-L", "2"]
    fitted, trained = tmp_path / "fit.npz", tmp_path / "train.npz"
    assert cli.main(["fit", str(gap_bag), "--out", str(fitted), *common]) == 0
    assert cli.main(["train", str(gap_bag), "-o", str(trained), "--quiet", *common]) == 0
    capsys.readouterr()
    by_fit, by_train = load_model(fitted), load_model(trained)
    assert by_fit.metadata_["frames"] == by_train.metadata_["frames"]
    (frames,) = by_fit.metadata_["frames"]
    assert frames["segment"] == f"{gap_bag}:/joint_states[0:{FIRST}]"
    assert (frames["start"], frames["stop"], frames["available_frames"]) == (0, 50, FIRST)
    assert by_fit.joint_names_ == by_train.joint_names_
    assert by_fit.metadata_["rate_hz"] == by_train.metadata_["rate_hz"] == 100.0
    # The same frames and settings give the same model.
    np.testing.assert_allclose(by_fit.latent_, by_train.latent_, rtol=0, atol=1e-12)


# -- joints ------------------------------------------------------------------------------------


def test_joint_specs():
    assert parse_joint_spec("default") == DEFAULT_JOINT_NAMES
    assert parse_joint_spec("all") == ()
    assert parse_joint_spec(" HeadYaw, HeadPitch ,") == ("HeadYaw", "HeadPitch")
    with pytest.raises(ParameterError, match="--joints: ' , ' names no joint") as info:
        parse_joint_spec(" , ")
    assert info.value.field == "--joints"


def test_select_joints_keeps_the_default_joints_present(walk):
    arms = tuple(n for n in walk.joint_names if n.startswith(("L", "R")) and "Hip" not in n)
    assert set(select_joints(walk, "default")) == set(DEFAULT_JOINT_NAMES)
    subset = select_joints(arms, "default")
    assert subset == tuple(n for n in DEFAULT_JOINT_NAMES if n in arms)
    # One hip yaw-pitch name stands for the pair (one motor).
    assert "LHipYawPitch" in select_joints(("RHipYawPitch", "HeadYaw"), "default")
    assert select_joints(walk, "all") == walk.joint_names
    assert select_joints(walk, "HeadYaw") == ("HeadYaw",)


def test_recorded_joint_names(gap_bag, walk, tmp_path):
    assert recorded_joint_names(gap_bag) == walk.joint_names
    path = save_motion(walk.slice(0, 10), tmp_path / "w.csv")
    assert recorded_joint_names(path) == walk.joint_names


def test_static_joints_are_dropped_by_one_threshold(tmp_path, walk):
    positions = walk.positions.copy()
    still, barely, moves = (
        walk.joint_names.index(n) for n in ("HeadYaw", "HeadPitch", "LElbowRoll")
    )
    positions[:, still] = 0.25
    # Alternating +-d has standard deviation d: just below and just above the threshold.
    sign = np.where(np.arange(len(positions)) % 2 == 0, 1.0, -1.0)
    positions[:, barely] = 0.1 + 0.5 * STATIC_JOINT_STD * sign
    positions[:, moves] = 0.1 + 4.0 * STATIC_JOINT_STD * sign
    mask = moving_joints(positions)
    assert (mask[still], mask[barely], mask[moves]) == (False, False, True)

    bag = write_motion_bag(Motion(walk.joint_names, positions, walk.times), tmp_path / "b")
    data = load_training_data(bag, TrainingConfig(**FAST))
    assert data.dropped_joints == ("HeadYaw", "HeadPitch")
    assert data.joint_names == tuple(n for n in DEFAULT_JOINT_NAMES if n not in data.dropped_joints)
    assert data.sequences[0].shape == (50, len(DEFAULT_JOINT_NAMES) - 2)


ENCODER_COUNT = 2 * np.pi / 4096  # 12-bit encoders (METHOD.md section 1)


def _one_count_shift(model: GPDM, test: np.ndarray, joint: int) -> float:
    """Largest change of the other joints' one-step prediction when ``joint`` is one count off."""
    others = np.arange(test.shape[1]) != joint
    shifted = test.copy()
    shifted[:, joint] += ENCODER_COUNT
    change = model.predict_ahead(shifted, 1) - model.predict_ahead(test, 1)
    return float(np.abs(change[:, others]).max())


@pytest.mark.parametrize("joint_noise_floor", [None, 0.01])
def test_a_still_joint_kept_against_the_rule_weighs_like_noise_free_data(joint_noise_floor):
    # Why the road drops still joints against METHOD.md section 2 (the datasets
    # docstring): kept, the weight is finite (the W prior's kappa sqrt(N)), but without
    # a joint noise floor one count of that joint at run time moves the prediction of
    # the others far more than one count of a moving joint does; the floor caps it.
    n_train = 100
    motion = synthesize("walk_forward", 2 * n_train, seed=0)
    positions = motion.positions.copy()
    still = motion.joint_names.index("HeadYaw")
    positions[:, still] = 0.125
    train, test = positions[:n_train], positions[n_train:]
    assert not moving_joints(train)[still]  # the road would drop it
    model = GPDM(n_outer=2, n_inner=3, joint_noise_floor=joint_noise_floor)
    model.fit([train], motion.joint_names)  # kept: the fit is given every column
    weights = np.asarray(model.weights_)
    moving = np.delete(weights, still)
    assert np.all(np.isfinite(weights))
    knee = motion.joint_names.index("LKneePitch")
    moving_shift = _one_count_shift(model, test, knee)
    still_shift = _one_count_shift(model, test, still)
    if joint_noise_floor is None:
        # Measured: w = 1e4 against at most 254; shift 0.018 rad against 6.2e-5 (285x).
        assert weights[still] == pytest.approx(model.kappa * np.sqrt(n_train))
        assert weights[still] > 10 * moving.max()
        assert still_shift > 50 * moving_shift
        assert still_shift > 5 * ENCODER_COUNT
    else:
        # Measured: the still joint's weight is the cap, as the moving joints' are;
        # shift 3.2e-6 rad against 1.0e-4.
        assert weights[still] <= moving.max() * (1 + 1e-12)
        assert still_shift < moving_shift


# -- motion files ------------------------------------------------------------------------------


@pytest.mark.parametrize("suffix", [".npz", ".csv"])
def test_motion_files_round_trip_and_keep_their_rate(tmp_path, suffix):
    motion = synthesize("hand_wave", 90, rate_hz=50.0, seed=4)
    path = save_motion(motion, tmp_path / f"wave{suffix}")
    back = load_motion(path, rate_hz=100.0)  # rate_hz resamples bags, not motion files
    assert back.joint_names == motion.joint_names
    np.testing.assert_array_equal(back.positions, motion.positions)
    np.testing.assert_array_equal(back.times, motion.times)
    data = load_training_data(path, TrainingConfig(**FAST))
    assert data.rate_hz == pytest.approx(50.0)
    assert data.sources[0].available_frames == 90


def test_inputs_at_different_rates_are_refused(tmp_path):
    slow = save_motion(synthesize("hand_wave", 90, rate_hz=50.0), tmp_path / "slow.npz")
    fast = save_motion(synthesize("hand_wave", 90, rate_hz=100.0), tmp_path / "fast.npz")
    with pytest.raises(TrainingInputError, match="different frame rates"):
        load_training_data([slow, fast], TrainingConfig(**FAST))


def test_save_motion_refuses_other_suffixes(tmp_path, walk):
    with pytest.raises(ValueError, match="use .npz or .csv"):
        save_motion(walk, tmp_path / "walk.txt")


# -- typed errors ------------------------------------------------------------------------------


def test_every_input_error_is_a_data_error():
    for cls in (
        BagNotFoundError,
        NotABagError,
        TopicNotFoundError,
        TooFewFramesError,
        JointNotInBagError,
        NaNRecordingError,
        BadMessagesError,
    ):
        assert issubclass(cls, TrainingInputError)
    assert issubclass(TrainingInputError, DataError) and issubclass(DataError, ValueError)
    assert issubclass(TrainingConfigError, ParameterError)


def test_missing_inputs(tmp_path):
    with pytest.raises(BagNotFoundError, match="no such bag"):
        expand_inputs(tmp_path / "nope")
    with pytest.raises(BagNotFoundError, match="no input given"):
        expand_inputs([])
    with pytest.raises(BagNotFoundError, match="no such file"):
        load_motion(tmp_path / "nope.npz")


def test_not_a_bag_nor_a_motion_file(tmp_path):
    (tmp_path / "empty").mkdir()
    with pytest.raises(NotABagError, match="holds no bag"):
        expand_inputs(tmp_path / "empty")
    with pytest.raises(NotABagError, match="not a bag"):
        load_motion(tmp_path / "empty")
    text = tmp_path / "notes.txt"
    text.write_text("hello")
    with pytest.raises(NotABagError, match="unknown motion file type"):
        load_motion(text)
    model_like = tmp_path / "model.npz"
    np.savez(model_like, weights=np.ones(3))
    with pytest.raises(NotABagError, match="not a motion file"):
        load_motion(model_like)
    bad_csv = tmp_path / "bad.csv"
    bad_csv.write_text("t,HeadYaw\n0,1\n")
    with pytest.raises(NotABagError, match="header 'time"):
        load_training_data(bad_csv, TrainingConfig(**FAST))


def test_topic_not_found_or_not_joint_states(tmp_path, walk):
    bag = write_motion_bag(walk.slice(0, 60), tmp_path / "b", topic="/nao/joints")
    with pytest.raises(TopicNotFoundError, match="no topic /joint_states; the bag has /nao/joints"):
        load_motion(bag)
    with pytest.raises(TopicNotFoundError, match="no topic /joint_states"):
        recorded_joint_names(bag)
    assert load_motion(bag, topic="/nao/joints").n_frames == 60


def test_a_joint_that_is_not_recorded(tmp_path, walk):
    keep = [n for n in walk.joint_names if n != "RKneePitch"]
    bag = write_motion_bag(Motion(tuple(keep), walk.select(keep), walk.times), tmp_path / "b")
    with pytest.raises(JointNotInBagError) as info:
        load_training_data(bag, TrainingConfig(**FAST))
    assert info.value.missing == ("RKneePitch",)
    assert info.value.available == tuple(keep)
    copy = pickle.loads(pickle.dumps(info.value))  # crosses a worker process intact
    assert (str(copy), copy.missing, copy.available) == (
        str(info.value),
        info.value.missing,
        info.value.available,
    )
    # The same check for a motion file.
    path = save_motion(Motion(tuple(keep), walk.select(keep), walk.times), tmp_path / "m.npz")
    with pytest.raises(JointNotInBagError, match="RKneePitch not in the recording"):
        load_training_data(path, TrainingConfig(**FAST))


def test_nan_messages_over_the_limit_are_refused_only_when_strict(tmp_path, walk):
    positions = walk.positions.copy()
    ankle = walk.joint_names.index("LAnklePitch")
    n_bad = int(MAX_NAN_FRACTION * len(positions)) + 1
    positions[1 : 1 + 7 * n_bad : 7, ankle] = np.nan
    stamps = EPOCH_NS + np.arange(len(positions), dtype=np.int64) * STEP_NS
    bag = write_joint_states(tmp_path / "nan", walk.joint_names, positions, stamps)
    with pytest.raises(NaNRecordingError, match=f"{n_bad} of {len(positions)} messages"):
        load_motion(bag, strict=True)
    # Without strict they are dropped and bridged: one segment of every frame.
    motion = load_motion(bag)
    assert motion.n_frames == len(positions)
    good = np.isfinite(positions[:, ankle])
    np.testing.assert_allclose(motion.positions[good], walk.positions[good], atol=1e-12)
    data = load_training_data(bag, TrainingConfig(**FAST))
    assert data.sources[0].problems == {"nan": n_bad}
    # Only the modelled joints count.
    data = load_training_data(
        bag, TrainingConfig(**FAST, joint_names=("HeadYaw", "HeadPitch")), strict=True
    )
    assert data.sources[0].problems == {}


def test_nothing_moves(tmp_path):
    names = list(DEFAULT_JOINT_NAMES)
    rows = np.full((60, len(names)), 0.3)
    stamps = EPOCH_NS + np.arange(60, dtype=np.int64) * STEP_NS
    bag = write_joint_states(tmp_path / "still", names, rows, stamps)
    with pytest.raises(TrainingInputError, match="moves"):
        load_training_data(bag, TrainingConfig(**FAST))


# -- a bag with bad messages interleaved (issue #12) -----------------------------------------

N_GOOD = 600
#: Kinds that exist only as bytes: they never decode.
BYTE_KINDS = ("random_bytes", "cut_cdr")


def interleaved_bag(path: Path, walk_long: Motion, every: int = 5) -> Path:
    """N_GOOD good 100 Hz messages, one bad after every ``every`` (each kind in turn,
    bytes kinds included), stamped between its neighbours and received 0.3 ms after."""
    from test_streaming_robustness import BAD_KINDS, bad_message

    kinds = (*BAD_KINDS, *BYTE_KINDS)
    rng = np.random.default_rng(6)
    names = list(walk_long.joint_names)
    with joint_state_writer(path) as writer:
        for k in range(N_GOOD):
            stamp = EPOCH_NS + k * STEP_NS
            pose = walk_long.positions[k]
            writer.write("/joint_states", joint_state_cdr(names, pose, stamp), stamp + 300_000)
            if k % every != every - 1:
                continue
            kind = kinds[(k // every) % len(kinds)]
            bad_stamp = stamp + STEP_NS // 2
            if kind == "random_bytes":
                data = rng.integers(0, 256, size=int(rng.integers(1, 300)), dtype=np.uint8)
                payload = data.tobytes()
            elif kind == "cut_cdr":
                whole = joint_state_cdr(names, pose, bad_stamp)
                payload = whole[: len(whole) // 2]
            else:
                bad_names, positions, bad_stamp = bad_message(kind, pose, bad_stamp, names)
                payload = joint_state_cdr(bad_names, positions, bad_stamp)
            writer.write("/joint_states", payload, stamp + STEP_NS // 2 + 300_000)
    return path


@pytest.fixture(scope="module")
def walk_long() -> Motion:
    return synthesize("walk_forward", N_GOOD, seed=5)


@pytest.fixture(scope="module")
def bad_bag(tmp_path_factory, walk_long) -> Path:
    return interleaved_bag(tmp_path_factory.mktemp("bad") / "interleaved", walk_long)


def test_bad_messages_are_dropped_and_the_good_ones_stay_one_segment(bad_bag, walk_long):
    motion = load_motion(bad_bag)
    # One segment of every good frame (they lie on the grid: no interpolation needed).
    assert motion.n_frames == N_GOOD
    assert motion.source == f"{bad_bag}:/joint_states[0:{N_GOOD + N_GOOD // 5 - 1}]"
    np.testing.assert_allclose(motion.positions, walk_long.positions, rtol=0, atol=1e-12)
    data = load_training_data(bad_bag, TrainingConfig(**FAST, joint_names=()))
    problems = data.sources[0].problems
    # 13 kinds, 120 bad messages: each counted once, under the reader's name for it.
    assert sum(problems.values()) == N_GOOD // 5
    assert set(problems) == {
        "length_mismatch",  # mismatch
        "nan",  # all_nan, one_inf
        "out_of_range",  # huge
        "empty",
        "duplicate_joint",  # repeated_names
        "missing_joint",  # foreign_names, many_joints
        "zero_stamp",
        "outlier_stamp",  # far_past, far_future
        "decode_error",  # random_bytes, cut_cdr
    }
    assert problems["outlier_stamp"] == 2 * problems["zero_stamp"]


def test_fit_and_train_read_the_same_frames_of_a_bag_with_bad_messages(
    bad_bag, walk_long, tmp_path, capsys
):
    common = ["--train-frames", "300", "-I", "1", "-L", "2"]
    fitted, trained = tmp_path / "fit.npz", tmp_path / "train.npz"
    assert cli.main(["fit", str(bad_bag), "--out", str(fitted), *common]) == 0
    assert cli.main(["train", str(bad_bag), "-o", str(trained), "--quiet", *common]) == 0
    capsys.readouterr()
    by_fit, by_train = load_model(fitted), load_model(trained)
    assert by_fit.metadata_["frames"] == by_train.metadata_["frames"]
    (frames,) = by_fit.metadata_["frames"]
    assert (frames["start"], frames["stop"], frames["available_frames"]) == (0, 300, N_GOOD)
    assert by_fit.joint_names_ == by_train.joint_names_
    np.testing.assert_allclose(by_fit.latent_, by_train.latent_, rtol=0, atol=1e-12)
    # The frames are the good messages' own.
    columns = [walk_long.joint_names.index(n) for n in by_train.joint_names_]
    np.testing.assert_allclose(
        by_train.posterior_.centred_poses + by_train.posterior_.mean,
        walk_long.positions[:300, columns],
        rtol=0,
        atol=1e-9,
    )


def test_strict_refuses_a_bag_with_bad_messages_and_names_them(bad_bag, tmp_path, capsys):
    with pytest.raises(BadMessagesError) as info:
        load_training_data(bad_bag, TrainingConfig(**FAST), strict=True)
    # NaN/inf alone are 2 of 13 kinds: 18 of 720 messages, over 1 %.
    assert isinstance(info.value, NaNRecordingError)
    assert "of 720 messages" in str(info.value)
    common = ["--train-frames", "300", "-I", "1", "-L", "2", "--strict"]
    assert cli.main(["train", str(bad_bag), "-o", str(tmp_path / "m.npz"), *common]) == 2
    assert "NaN/inf" in capsys.readouterr().err
    assert not (tmp_path / "m.npz").exists()


def test_strict_counts_every_bad_kind_not_only_nan(tmp_path, walk_long):
    # Outlier stamps only (2 %): refused with strict as BadMessagesError, read without.
    names = list(walk_long.joint_names)
    bag = tmp_path / "outliers"
    with joint_state_writer(bag) as writer:
        for k in range(200):
            stamp = EPOCH_NS + k * STEP_NS
            pose = walk_long.positions[k]
            writer.write("/joint_states", joint_state_cdr(names, pose, stamp), stamp)
            if k in (50, 120, 150, 170):
                far = stamp - 10**15
                writer.write("/joint_states", joint_state_cdr(names, pose, far), stamp + 1)
    assert 4 > MAX_BAD_FRACTION * 204
    with pytest.raises(BadMessagesError, match="4 outlier_stamp") as info:
        load_training_data(bag, TrainingConfig(**FAST), strict=True)
    assert not isinstance(info.value, NaNRecordingError)
    assert "Without --strict" in str(info.value)
    data = load_training_data(bag, TrainingConfig(**FAST))
    assert data.sources[0].problems == {"outlier_stamp": 4}
    assert data.sources[0].available_frames == 200


def test_a_jump_of_the_stamps_starts_a_new_segment_and_loses_nothing(tmp_path, walk_long):
    # A bag recorded from a player looping without restamp: 150 messages twice.
    names = list(walk_long.joint_names)
    bag = tmp_path / "looped"
    with joint_state_writer(bag) as writer:
        for k in range(300):
            stamp = EPOCH_NS + (k % 150) * STEP_NS
            received = EPOCH_NS + 10**12 + k * STEP_NS
            pose = walk_long.positions[k % 150]
            writer.write("/joint_states", joint_state_cdr(names, pose, stamp), received)
    from nao_gpdm.bag.dataset import load_joint_states

    data = load_joint_states(bag, joint_names=names)
    assert [s.n_frames for s in data.segments] == [150, 150]
    assert [(p.kind.value, p.index, p.dropped) for p in data.problems] == [("time_jump", 150, 0)]
    assert data.used_count == 300
    np.testing.assert_allclose(data.segments[1].positions, walk_long.positions[:150], atol=1e-12)


def test_an_unstamped_bag_is_timed_by_its_log_times(tmp_path, walk_long):
    names = list(walk_long.joint_names)
    log_times = EPOCH_NS + np.cumsum(np.full(120, STEP_NS))
    bag = tmp_path / "unstamped"
    with joint_state_writer(bag) as writer:
        for k, log_time in enumerate(log_times):
            writer.write(
                "/joint_states", joint_state_cdr(names, walk_long.positions[k], 0), int(log_time)
            )
    motion = load_motion(bag)
    assert motion.n_frames == 120
    np.testing.assert_allclose(motion.positions, walk_long.positions[:120], atol=1e-12)


def test_training_takes_the_first_inputs_own_rate_and_resamples_the_others_to_it(
    tmp_path: Path,
) -> None:
    slow_motion = synthesize("walk_forward", 150, rate_hz=20.0, seed=1)
    fast_motion = synthesize("walk_forward", 400, rate_hz=50.0, seed=2)
    slow = write_motion_bag(slow_motion, tmp_path / "slow")
    fast = write_motion_bag(fast_motion, tmp_path / "fast")
    data = load_training_data([slow, fast], TrainingConfig(n_frames=100, joint_names=()))
    assert data.rate_hz == 20.0
    names = data.joint_names
    np.testing.assert_allclose(data.sequences[0], slow_motion.select(names)[:100], atol=1e-12)
    # The 50 Hz bag on the first one's 20 Hz grid: its angles interpolated at k / 20 s.
    times = np.arange(100) / 20.0
    expected = np.column_stack(
        [np.interp(times, fast_motion.times, column) for column in fast_motion.select(names).T]
    )
    np.testing.assert_allclose(data.sequences[1], expected, atol=1e-9)
    # A rate that is given is the grid, whatever the recording's.
    given = load_training_data([slow], TrainingConfig(rate_hz=50.0, n_frames=100, joint_names=()))
    assert given.rate_hz == 50.0


def test_a_webots_motions_own_rate_is_its_keyframes(shared_data: Path) -> None:
    path = shared_data / "webots_nao" / "Forwards50.motion"
    own = load_motion(path, rate_hz=0)
    assert own.rate_hz == pytest.approx(25.0)
    assert own.n_frames == len(read_webots_motion(path).times)
