"""Training from bags (nao_gpdm.training, .datasets, .training_report, ``nao-gpdm train``/``fit``).

Bags are written from synthetic motions of 150 frames; models fit 100 of them
with a few iterations, so the file runs in well under a minute. What the
trainer reads is compared with the motion that went into the bag, and the
report's numbers with direct formulas over the model's own predictions.
"""

from __future__ import annotations

import json
import math
import struct
import zlib
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("mcap")
pytest.importorskip("rosbags")

from nao_gpdm import cli, datasets, training  # noqa: E402
from nao_gpdm.bag.convert import joint_state_cdr, write_motion_bag  # noqa: E402
from nao_gpdm.bag.msgdefs import message_definition  # noqa: E402
from nao_gpdm.bag.writer import BagWriter  # noqa: E402
from nao_gpdm.datasets import (  # noqa: E402
    BagNotFoundError,
    JointNotInBagError,
    NaNRecordingError,
    NotABagError,
    TooFewFramesError,
    TopicNotFoundError,
    TrainingInputError,
    load_training_data,
)
from nao_gpdm.gpdm import GPDM  # noqa: E402
from nao_gpdm.joints import DEFAULT_JOINT_NAMES  # noqa: E402
from nao_gpdm.model_io import load_model  # noqa: E402
from nao_gpdm.motion import Motion  # noqa: E402
from nao_gpdm.synth import synthesize  # noqa: E402
from nao_gpdm.training import TrainingConfig, TrainingConfigError, train  # noqa: E402
from nao_gpdm.training_report import write_training_report  # noqa: E402

N_FRAMES, TRAIN_FRAMES = 150, 100
FAST = {"n_frames": TRAIN_FRAMES, "n_outer": 2, "n_inner": 3}
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
EPOCH_NS = 1_700_000_000 * 10**9


def walk_motion() -> Motion:
    """The synthetic walk with HeadYaw held still, so one joint must be dropped."""
    motion = synthesize("walk_forward", N_FRAMES, seed=0)
    positions = motion.positions.copy()
    positions[:, motion.joint_names.index("HeadYaw")] = 0.125
    return Motion(motion.joint_names, positions, motion.times, motion.source)


@pytest.fixture(scope="module")
def bags(tmp_path_factory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("bags")
    write_motion_bag(walk_motion(), root / "set" / "walk")
    write_motion_bag(synthesize("hand_wave", N_FRAMES, seed=1), root / "set" / "wave")
    (root / "set" / "README.md").write_text("not a bag\n")
    return {"walk": root / "set" / "walk", "wave": root / "set" / "wave", "set": root / "set"}


def write_joint_state_bag(path: Path, names, positions: np.ndarray, topic="/joint_states"):
    """A JointState bag from raw rows (NaN allowed, unlike a Motion), 100 Hz stamps."""
    with BagWriter(path, flush_interval_s=None) as writer:
        writer.add_topic(
            topic,
            "sensor_msgs/msg/JointState",
            definition=message_definition("sensor_msgs/msg/JointState", source="typestore"),
        )
        for k, row in enumerate(positions):
            stamp = EPOCH_NS + k * 10_000_000
            writer.write(topic, joint_state_cdr(names, row, stamp), stamp)
    return path


def png_size(path: Path) -> tuple[int, int]:
    data = path.read_bytes()
    assert data[:8] == PNG_SIGNATURE, f"{path} is not a PNG"
    length, kind = struct.unpack(">I4s", data[8:16])
    assert kind == b"IHDR" and length == 13
    body = data[16 : 16 + 13]
    (crc,) = struct.unpack(">I", data[29:33])
    assert zlib.crc32(b"IHDR" + body) == crc, f"{path}: IHDR checksum"
    assert data.endswith(b"IEND\xaeB`\x82"), f"{path} is truncated"
    return struct.unpack(">II", body[:8])


def strict_json(path: Path):
    def no_constant(name):
        raise AssertionError(f"{path}: {name} is not JSON")

    return json.loads(path.read_text(), parse_constant=no_constant)


def rmse(a, b) -> float:
    return float(np.sqrt(np.mean((np.asarray(a) - np.asarray(b)) ** 2)))


# -- configuration ---------------------------------------------------------------------------


def test_defaults_are_the_papers_setup_with_the_products_departures():
    config = TrainingConfig()
    assert config.joint_names == DEFAULT_JOINT_NAMES and len(config.joint_names) == 23
    assert (config.start_frame, config.n_frames) == (0, 500)
    assert (config.reduction, dict(config.reduction_params)) == ("pca", {"standardize": False})
    assert (config.dynamics_order, config.dynamics_schedule) == (2, "anneal")
    assert (config.joint_noise_floor, config.correction) == (0.01, "stacked")
    # a kernel reduction gets the product's scale floor, not PCA's unscaled angles
    assert dict(TrainingConfig(reduction="rbf_ht_a").reduction_params) == {"standardize": 0.01}
    paper = TrainingConfig.paper()
    assert (paper.reduction, dict(paper.reduction_params), paper.dynamics_order) == (
        "rbf_ht_a",
        {},
        1,
    )
    assert (paper.joint_noise_floor, paper.dynamics_schedule, paper.correction) == (
        None,
        "free",
        "none",
    )
    assert paper == replace(
        config,
        reduction="rbf_ht_a",
        reduction_params={},
        dynamics_order=1,
        joint_noise_floor=None,
        dynamics_schedule="free",
        correction="none",
        optimizer="L-BFGS-B-bounded",
        n_restarts=2,
        cycle_check=False,
    )
    assert (config.optimizer, paper.optimizer) == ("L-BFGS-B", "L-BFGS-B-bounded")
    assert (config.n_restarts, paper.n_restarts) == (0, 2)
    assert (config.n_components, config.balanced) == (3, True)
    assert (config.topic, config.rate_hz) == ("/joint_states", 0.0)  # the recording's own
    model = TrainingConfig(n_outer=7, n_inner=4, balanced=False, seed=3).make_model()
    assert isinstance(model, GPDM)
    assert (model.n_outer, model.n_inner, model.balanced, model.seed) == (7, 4, False, 3)
    assert TrainingConfig(**config.to_dict()) == config
    json.dumps(config.to_dict())


@pytest.mark.parametrize(
    ("field", "value", "text"),
    [
        ("n_frames", 2, ">= 4"),
        ("n_frames", 100.0, "integer"),
        ("start_frame", -1, ">= 0"),
        ("rate_hz", -1.0, "positive"),
        ("rate_hz", float("nan"), "positive"),
        ("n_outer", 0, ">= 1"),
        ("n_inner", -1, ">= 0"),
        ("n_components", 0, ">= 1"),
        ("seed", -2, ">= 0"),
        ("n_restarts", -1, ">= 0"),
        ("n_restarts", 1.0, "integer"),
        ("balanced", "yes", "true"),
        ("optimizer", "SGD", "L-BFGS-B"),
        ("reduction", "umap", "rbf_ht_a"),
        ("reduction_params", {"sigmaa": 1.0}, "sigmaa"),
        ("reduction_params", {"sigma": -1.0}, "sigma"),
        ("joint_names", "HeadYaw", "list"),
        ("joint_names", ("HeadYaw", "HeadYaw"), "repeated: HeadYaw"),
        ("topic", "", "topic name"),
        ("dynamics_order", 3, "one of 1, 2"),
        ("dynamics_order", True, "one of 1, 2"),
        ("dynamics_schedule", "annealed", "one of free, fixed, anneal"),
    ],
)
def test_bad_config_names_the_field(field, value, text):
    with pytest.raises(TrainingConfigError) as info:
        TrainingConfig(**{field: value})
    assert info.value.field == field
    assert str(info.value).startswith(f"{field}: ")
    assert text in str(info.value)
    assert isinstance(info.value, ValueError)


def test_reduction_params_parse_as_yaml_scalars():
    parsed = training.parse_reduction_params(["sigma=3.5", "degree=2", "c=null", " xi = 1e-2"])
    assert parsed == {"sigma": 3.5, "degree": 2, "c": None, "xi": 0.01}
    assert type(parsed["degree"]) is int
    for bad in (["sigma"], ["=3"], ["a b=1"], ["sigma=[1, 2]"]):
        with pytest.raises(TrainingConfigError, match="reduction_params"):
            training.parse_reduction_params(bad)


# -- reading -----------------------------------------------------------------------------------


def test_training_data_are_the_recorded_frames(bags):
    config = TrainingConfig(**FAST)
    data = load_training_data(bags["walk"], config)
    motion = walk_motion()
    kept = [n for n in DEFAULT_JOINT_NAMES if n != "HeadYaw"]
    # The bag stores float64 positions at exact 10 ms stamps, so resampling at
    # 100 Hz gives back the motion's own values.
    expected = motion.select(kept)
    assert data.joint_names == tuple(kept)
    assert data.dropped_joints == ("HeadYaw",)
    assert len(data.sequences) == 1
    np.testing.assert_allclose(data.sequences[0], expected[:TRAIN_FRAMES], rtol=0, atol=1e-12)
    np.testing.assert_allclose(data.held_out[0], expected[TRAIN_FRAMES:], rtol=0, atol=1e-12)
    (source,) = data.sources
    assert (source.path, source.start, source.stop) == (str(bags["walk"]), 0, TRAIN_FRAMES)
    assert (source.available_frames, source.held_out_frames) == (N_FRAMES, N_FRAMES - TRAIN_FRAMES)

    shifted = load_training_data(bags["walk"], TrainingConfig(**{**FAST, "start_frame": 20}))
    np.testing.assert_allclose(shifted.sequences[0], expected[20:120], rtol=0, atol=1e-12)
    np.testing.assert_allclose(shifted.held_out[0], expected[120:], rtol=0, atol=1e-12)

    every = load_training_data(bags["walk"], TrainingConfig(**FAST, joint_names=()))
    assert set(every.joint_names) == set(motion.joint_names) - {"HeadYaw"}


def test_a_directory_stands_for_the_bags_in_it(bags, tmp_path):
    assert datasets.expand_inputs(bags["set"]) == [bags["set"] / "walk", bags["set"] / "wave"]
    data = load_training_data([bags["set"], bags["walk"]], TrainingConfig(**FAST))
    # The walk named twice is read once.
    assert [s.path for s in data.sources] == [str(bags["walk"]), str(bags["wave"])]
    assert len(data.sequences) == 2


@pytest.mark.parametrize("kind", ["missing", "empty_dir", "text_file"])
def test_no_bag_is_a_clear_error(tmp_path, kind):
    path = tmp_path / "input"
    if kind == "empty_dir":
        path.mkdir()
    elif kind == "text_file":
        path = tmp_path / "notes.txt"
        path.write_text("hello")
    expected = BagNotFoundError if kind == "missing" else NotABagError
    with pytest.raises(expected) as info:
        load_training_data(path, TrainingConfig(**FAST))
    assert str(path) in str(info.value)
    assert "no such" in str(info.value) if kind == "missing" else "not a bag" in str(info.value)


def test_wrong_topic_lists_the_topics_there(tmp_path):
    bag = write_motion_bag(synthesize("walk_forward", 20), tmp_path / "b", topic="/nao/joints")
    with pytest.raises(TopicNotFoundError) as info:
        load_training_data(bag, TrainingConfig(**FAST))
    message = str(info.value)
    assert "no topic /joint_states" in message
    assert "/nao/joints [sensor_msgs/msg/JointState]" in message
    assert "--topic" in message


def test_too_few_frames_says_how_many(bags):
    with pytest.raises(TooFewFramesError) as info:
        load_training_data(
            bags["walk"], TrainingConfig(**{**FAST, "n_frames": 140, "start_frame": 20})
        )
    message = str(info.value)
    assert f"{N_FRAMES} frames" in message and "= 160" in message
    assert str(bags["walk"]) in message


def test_missing_joint_is_named_with_the_bags_joints(tmp_path):
    motion = synthesize("walk_forward", 30)
    keep = [n for n in motion.joint_names if n != "LKneePitch"]
    bag = write_motion_bag(Motion(tuple(keep), motion.select(keep), motion.times), tmp_path / "b")
    with pytest.raises(JointNotInBagError) as info:
        load_training_data(bag, TrainingConfig(**FAST))
    assert info.value.missing == ("LKneePitch",)
    assert info.value.available == tuple(keep)
    message = str(info.value)
    assert "LKneePitch not in the recording" in message and "RKneePitch" in message


def test_nan_riddled_recording_is_refused_when_strict_naming_joints_and_messages(tmp_path):
    motion = synthesize("walk_forward", N_FRAMES)
    positions = motion.positions.copy()
    ankle = motion.joint_names.index("LAnklePitch")
    positions[::5, ankle] = np.nan  # 30 of 150 messages
    positions[7, motion.joint_names.index("HeadPitch")] = np.inf
    bag = write_joint_state_bag(tmp_path / "nan", motion.joint_names, positions)
    with pytest.raises(NaNRecordingError) as info:
        load_training_data(bag, TrainingConfig(**FAST), strict=True)
    message = str(info.value)
    assert "31 of 150 messages" in message
    assert "LAnklePitch in 30" in message and "HeadPitch in 1" in message
    assert "messages 0, 5, 7, 10," in message
    # A NaN in a joint that is not modelled does not count.
    data = load_training_data(
        bag, TrainingConfig(**FAST, joint_names=("LKneePitch", "RKneePitch")), strict=True
    )
    assert data.sequences[0].shape == (TRAIN_FRAMES, 2)
    # Without strict the 31 messages are dropped and the rest bridges them.
    data = load_training_data(bag, TrainingConfig(**FAST))
    assert data.sources[0].problems == {"nan": 31}
    assert data.sequences[0].shape == (TRAIN_FRAMES, len(data.joint_names))
    assert np.all(np.isfinite(data.sequences[0]))


def test_an_isolated_nan_message_is_bridged(tmp_path):
    motion = synthesize("walk_forward", N_FRAMES)
    positions = motion.positions.copy()
    positions[40, motion.joint_names.index("LAnklePitch")] = np.nan
    bag = write_joint_state_bag(tmp_path / "glitch", motion.joint_names, positions)
    data = load_training_data(bag, TrainingConfig(**FAST))
    expected = motion.select(data.joint_names)
    column = data.joint_names.index("LAnklePitch")
    # Frame 40 is the linear interpolation of its neighbours; every other frame is as recorded.
    assert data.sequences[0][40, column] == pytest.approx(
        0.5 * (expected[39, column] + expected[41, column]), abs=1e-12
    )
    others = np.delete(np.arange(TRAIN_FRAMES), 40)
    np.testing.assert_allclose(data.sequences[0][others], expected[others], atol=1e-12)
    assert data.sources[0].problems == {"nan": 1}


def test_a_recording_where_nothing_moves_is_refused(tmp_path):
    names = list(DEFAULT_JOINT_NAMES)
    bag = write_joint_state_bag(tmp_path / "still", names, np.full((N_FRAMES, len(names)), 0.1))
    with pytest.raises(TrainingInputError, match="moves"):
        load_training_data(bag, TrainingConfig(**FAST))


def test_input_errors_are_value_errors():
    for cls in (
        BagNotFoundError,
        NotABagError,
        TopicNotFoundError,
        TooFewFramesError,
        JointNotInBagError,
        NaNRecordingError,
    ):
        assert issubclass(cls, TrainingInputError) and issubclass(cls, ValueError)


# -- training and the report -------------------------------------------------------------------


@pytest.fixture(scope="module")
def trained(bags, tmp_path_factory):
    config = TrainingConfig(**FAST)
    data = load_training_data(bags["walk"], config)
    steps: list[training.TrainingProgress] = []
    model = train(data, config, progress=steps.append)
    out = tmp_path_factory.mktemp("model") / "walk.npz"
    report = write_training_report(model, data, out)
    return config, data, model, steps, report


def test_train_fits_the_configured_gpdm(trained):
    config, data, model, steps, _ = trained
    reference = GPDM(
        n_components=3,
        reduction="pca",
        reduction_params={"standardize": False},
        joint_noise_floor=0.01,
        dynamics_order=2,
        dynamics_schedule="anneal",
        n_outer=2,
        n_inner=3,
    ).fit(data.sequences[0], data.joint_names)
    np.testing.assert_array_equal(model.objective_history_, reference.objective_history_)
    np.testing.assert_array_equal(model.latent_, reference.latent_)
    assert model.joint_names_ == data.joint_names
    assert model.callback is None


def test_progress_reports_every_outer_iteration(trained):
    _, _, model, all_steps, _ = trained
    steps = [s for s in all_steps if s.stage == "fit"]
    assert [s.iteration for s in steps] == [1, 2]
    assert {s.n_iterations for s in steps} == {2}
    assert [s.objective for s in steps] == list(model.objective_history_)
    assert steps[-1].evaluations == model.n_evaluations_
    assert steps[-1].eta_s == 0.0
    assert 0 < steps[0].elapsed_s <= steps[1].elapsed_s
    assert "iteration 2/2: objective" in str(steps[1]) and "ETA" in str(steps[1])
    # then the stacked correction's folds, each its own fit, after the model's
    folds = all_steps[len(steps) :]
    assert [(s.stage, s.iteration) for s in folds] == [
        (f"correction fold {j}/{training.CORRECTION_FOLDS}", i)
        for j in range(1, training.CORRECTION_FOLDS + 1)
        for i in (1, 2)
    ]
    assert str(folds[0]).startswith("correction fold 1/")
    elapsed = [s.elapsed_s for s in all_steps]
    assert all(a <= b for a, b in zip(elapsed, elapsed[1:]))
    assert model.correction_ is not None


def test_eta_falls_as_iterations_of_equal_length_pass(bags, monkeypatch):
    import types

    import nao_gpdm.gpdm

    data = load_training_data(bags["walk"], TrainingConfig(**FAST))
    config = TrainingConfig(**{**FAST, "n_outer": 5, "n_inner": 1, "correction": "none"})
    clock = iter(range(10**6))
    # The fit reads its clock once at the start and once per outer iteration: with
    # each reading 1 s after the last, every iteration takes exactly 1 s.
    fake_time = types.SimpleNamespace(perf_counter=lambda: float(next(clock)))
    monkeypatch.setattr(nao_gpdm.gpdm, "time", fake_time)
    steps: list[training.TrainingProgress] = []
    model = train(data, config, progress=steps.append)
    monkeypatch.undo()
    assert [s.objective for s in steps] == list(model.objective_history_)
    # After k of 5 iterations of 1 s each, 5 - k seconds remain.
    assert [s.eta_s for s in steps] == [4.0, 3.0, 2.0, 1.0, 0.0]
    elapsed = [s.elapsed_s for s in steps]
    assert all(a <= b for a, b in zip(elapsed, elapsed[1:]))


def test_model_file_loads_predicts_and_records_its_training(trained, bags):
    config, data, model, _, report = trained
    loaded = load_model(report.model_path)
    meta = loaded.metadata_
    assert meta["rate_hz"] == 100.0
    assert meta["topic"] == "/joint_states"
    assert meta["sources"] == [str(bags["walk"])]
    assert meta["dropped_joints"] == ["HeadYaw"]
    assert meta["train_frames"] == TRAIN_FRAMES
    (frames,) = meta["frames"]
    assert (frames["start"], frames["stop"], frames["available_frames"]) == (0, 100, 150)
    assert meta["reduction"] == "pca" and meta["reduction_params"] == {"standardize": False}
    # the stacked correction travels with the model
    np.testing.assert_array_equal(loaded.correction_.weights_, model.correction_.weights_)
    assert meta["config"] == config.to_dict()
    assert meta["report"] == "walk_report"
    assert meta["metrics"]["training"]["frames"] == TRAIN_FRAMES
    assert loaded.joint_names_ == data.joint_names
    held = data.held_out[0]
    predicted = loaded.predict_next(held[:-1])
    np.testing.assert_array_equal(predicted, model.predict_next(held[:-1]))
    assert np.all(np.isfinite(predicted))


def test_report_numbers_match_direct_formulas(trained):
    _, data, model, _, report = trained
    metrics = strict_json(report.report_dir / "metrics.json")
    train_frames, held = data.sequences[0], data.held_out[0]
    assert metrics["training"]["frames"] == TRAIN_FRAMES
    assert metrics["training"]["joints"] == len(data.joint_names) == 22
    assert metrics["training"]["objective_history"] == list(model.objective_history_)
    assert metrics["joint_names"] == list(data.joint_names)
    assert metrics["dropped_joints"] == ["HeadYaw"]
    assert metrics["rate_hz"] == 100.0
    assert metrics["reconstruction"]["rmse"] == pytest.approx(
        rmse(model.reconstruct(), train_frames), rel=1e-9
    )
    prediction = metrics["prediction"]
    assert prediction["test_frames"] == len(held) == N_FRAMES - TRAIN_FRAMES
    assert prediction["onestep_rmse"] == pytest.approx(
        rmse(model.predict_next(held[:-1]), held[1:]), rel=1e-9
    )
    assert prediction["baseline_last_pose_rmse"] == pytest.approx(
        rmse(held[:-1], held[1:]), rel=1e-12
    )
    assert prediction["baseline_last_pose_kstep_rmse"] == pytest.approx(
        rmse(held[:-10], held[10:]), rel=1e-12
    )


def test_report_figures_are_pngs_of_the_documented_size(trained):
    *_, report = trained
    names = sorted(p.name for p in report.report_dir.iterdir())
    assert names == ["joints.png", "latent.png", "metrics.json", "objective.png", "prediction.png"]
    assert png_size(report.report_dir / "latent.png") == (800, 600)
    assert png_size(report.report_dir / "objective.png") == (640, 480)
    assert png_size(report.report_dir / "prediction.png") == (640, 480)
    # Six key joints (shoulder, knee, ankle pitches) in two columns: 3 rows of 220 px.
    assert png_size(report.report_dir / "joints.png") == (1000, 660)
    assert sorted(report.files) == sorted(report.report_dir.iterdir())


def test_several_bags_are_several_sequences_and_pool_the_prediction(bags, tmp_path):
    config = TrainingConfig(**FAST)
    data = load_training_data([bags["walk"], bags["wave"]], config)
    model = train(data, config)
    assert list(model.sequence_lengths_) == [TRAIN_FRAMES, TRAIN_FRAMES]
    report = write_training_report(model, data, tmp_path / "both.npz")
    metrics = strict_json(report.report_dir / "metrics.json")
    assert [s["path"] for s in metrics["sources"]] == [str(bags["walk"]), str(bags["wave"])]
    by_source = metrics["prediction_by_source"]
    assert [p["source"] for p in by_source] == [str(bags["walk"]), str(bags["wave"])]
    errors = [model.predict_next(h[:-1]) - h[1:] for h in data.held_out]
    # Pooled = one RMSE over every held-out prediction of both bags.
    pooled = math.sqrt(np.mean(np.concatenate(errors) ** 2))
    assert metrics["prediction"]["onestep_rmse"] == pytest.approx(pooled, rel=1e-9)
    for part, err in zip(by_source, errors):
        assert part["onestep_rmse"] == pytest.approx(math.sqrt(np.mean(err**2)), rel=1e-9)
    assert metrics["prediction"]["test_frames"] == 2 * (N_FRAMES - TRAIN_FRAMES)
    files = {p.name for p in report.report_dir.iterdir()}
    assert {"joints_1.png", "joints_2.png", "latent.png", "objective.png"} <= files
    assert load_model(report.model_path).metadata_["sources"] == [
        str(bags["walk"]),
        str(bags["wave"]),
    ]


def test_output_must_be_an_npz(trained, tmp_path):
    _, data, model, _, _ = trained
    with pytest.raises(TrainingConfigError, match=r"\.npz"):
        write_training_report(model, data, tmp_path / "model.pkl")


# -- commands ----------------------------------------------------------------------------------


def test_cli_train_prints_progress_and_writes_model_and_report(bags, tmp_path, capsys):
    out = tmp_path / "cli" / "walk.npz"
    argv = ["train", str(bags["walk"]), "-o", str(out), "--train-frames", "100", "-I", "2"]
    argv += ["-L", "3", "--reduction", "rbf", "--kernel-param", "sigma=2.5", "--seed", "4"]
    assert cli.main(argv) == 0
    printed = capsys.readouterr().out
    for line in ("iteration 1/2: objective", "iteration 2/2: objective", "ETA", "elapsed"):
        assert line in printed
    assert f"model written to {out}" in printed
    assert "held-out 50 frames: one-step RMSE" in printed
    model = load_model(out)
    assert model.reduction_.kernel_.sigma == 2.5
    assert model.metadata_["config"]["seed"] == 4
    assert model.metadata_["reduction_params"] == {"standardize": 0.01, "sigma": 2.5}
    assert (out.parent / "walk_report" / "metrics.json").is_file()


@pytest.mark.parametrize(
    ("extra", "text"),
    [
        (["--topic", "/nope"], "no topic /nope"),
        (["--train-frames", "200"], "150 frames"),
        (["--train-frames", "2"], "--train-frames: must be an integer >= 4"),
        (["--kernel-param", "sigmaa=1"], "--kernel-param: unknown parameter(s) ['sigmaa']"),
        (["--joints", "LKneePich"], "LKneePich not in the recording"),
    ],
)
def test_cli_train_bad_input_exits_2_with_the_reason(bags, tmp_path, capsys, extra, text):
    argv = ["train", str(bags["walk"]), "-o", str(tmp_path / "m.npz"), *extra]
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("nao-gpdm train: error: ")
    assert text in err
    assert not (tmp_path / "m.npz").exists()


def test_cli_train_missing_bag(tmp_path, capsys):
    assert cli.main(["train", str(tmp_path / "nope"), "-o", str(tmp_path / "m.npz")]) == 2
    assert f"{tmp_path / 'nope'}: no such bag" in capsys.readouterr().err


def test_cli_fit_still_works_through_the_core(bags, tmp_path, capsys):
    out, report_dir = tmp_path / "fit.npz", tmp_path / "rep"
    argv = ["fit", str(bags["walk"]), "--train-frames", "100", "-I", "2", "-L", "3"]
    argv += ["--out", str(out), "--report", str(report_dir), "--json"]
    assert cli.main(argv) == 0
    printed = capsys.readouterr().out
    report = json.loads(printed[printed.index("{") :])
    assert report["training"]["frames"] == 100
    assert report["dropped_joints"] == ["HeadYaw"]
    assert report["prediction"]["test_frames"] == 50
    assert sorted(p.name for p in report_dir.iterdir()) == [
        "walk_joints.png",
        "walk_latent.png",
        "walk_metrics.json",
        "walk_objective.png",
        "walk_prediction.png",
    ]
    assert load_model(out).metadata_["rate_hz"] == 100.0


def test_fit_keeps_a_motion_files_own_rate(tmp_path, capsys):
    from nao_gpdm.datasets import save_motion

    motion = synthesize("hand_wave", 80, rate_hz=50.0)
    path = save_motion(motion, tmp_path / "wave.npz")
    out = tmp_path / "m.npz"
    argv = ["fit", str(path), "--train-frames", "60", "-I", "1", "-L", "2", "--out", str(out)]
    assert cli.main(argv) == 0
    assert load_model(out).metadata_["rate_hz"] == pytest.approx(50.0)


def test_a_second_order_configuration_trains_a_second_order_model(tiny_walk):
    """dynamics_order reaches the model (and its file) through TrainingConfig."""
    config = TrainingConfig(n_frames=60, n_outer=1, n_inner=2, reduction="pca", dynamics_order=2)
    motion = Motion(DEFAULT_JOINT_NAMES, tiny_walk[:100], np.arange(100) / 100.0)
    data = datasets.prepare_training_data([motion], config)
    model = train(data, config)
    assert model.dynamics_order == 2
    assert model.posterior_.dynamics_inputs.shape[1] == 2 * model.n_components


def test_a_dynamics_schedule_reaches_the_model(tiny_walk):
    """dynamics_schedule goes from TrainingConfig to the fit: "fixed" holds the dynamics."""
    from nao_gpdm.gpdm import FIXED_DYNAMICS

    config = TrainingConfig(
        n_frames=60, n_outer=2, n_inner=3, reduction="pca", dynamics_schedule="fixed"
    )
    assert TrainingConfig(**config.to_dict()) == config
    motion = Motion(DEFAULT_JOINT_NAMES, tiny_walk[:100], np.arange(100) / 100.0)
    model = train(datasets.prepare_training_data([motion], config), config)
    assert model.dynamics_schedule == "fixed"
    assert model.dynamics_kernel_.as_dict() == FIXED_DYNAMICS


def test_the_command_lines_floors_and_the_papers_model():
    """`fit`'s floor options: the product's by default, none with --paper or 0; set, as given."""
    from argparse import ArgumentParser

    from nao_gpdm.commands.fit import add_model_arguments, config_from_args

    parser = ArgumentParser()
    add_model_arguments(parser)

    def config(*argv: str) -> TrainingConfig:
        return config_from_args(parser.parse_args(list(argv)))

    default = config()
    assert default == TrainingConfig()
    assert (dict(default.reduction_params), default.joint_noise_floor) == (
        {"standardize": False},
        0.01,
    )
    assert (default.dynamics_schedule, default.dynamics_order) == ("anneal", 2)
    kernel = config("--reduction", "rbf_ht_a")
    assert dict(kernel.reduction_params) == {"standardize": 0.01}
    assert kernel == TrainingConfig(reduction="rbf_ht_a")
    # --paper's defaults give way to what is said
    mixed = config("--paper", "--dynamics-order", "2", "--correction", "stacked")
    assert mixed == TrainingConfig.paper(dynamics_order=2, correction="stacked")
    assert config("--dynamics-schedule", "free").dynamics_schedule == "free"
    assert config("--restarts", "3").n_restarts == 3
    assert config("--paper", "--restarts", "0") == TrainingConfig.paper(n_restarts=0)
    floors = config("--kernel-param", "standardize=0.01", "--joint-noise-floor", "0.01")
    assert (dict(floors.reduction_params), floors.joint_noise_floor) == (
        {"standardize": 0.01},
        0.01,
    )
    paper = config("--paper", "--joint-noise-floor", "0.01")
    assert (dict(paper.reduction_params), paper.joint_noise_floor) == ({}, None)
    assert paper == TrainingConfig.paper()
    assert config("--joint-noise-floor", "0").joint_noise_floor is None
    own = config("--kernel-param", "standardize=true", "--joint-noise-floor", "0.002")
    assert (dict(own.reduction_params), own.joint_noise_floor) == ({"standardize": True}, 0.002)


def test_a_terminal_gets_every_fit_step_and_every_tenth_fold_step():
    seen: list[training.TrainingProgress] = []
    thinned = training.every_fold_step(seen.append, every=10)

    def step(stage: str, iteration: int, n: int = 25) -> training.TrainingProgress:
        return training.TrainingProgress(iteration, n, -1.0, 1.0, 0.0, iteration, stage=stage)

    for i in range(1, 26):
        thinned(step("fit", i))
        thinned(step("correction fold 1/5", i))
    fit = [s.iteration for s in seen if s.stage == "fit"]
    folds = [s.iteration for s in seen if s.stage != "fit"]
    assert fit == list(range(1, 26))
    assert folds == [10, 20, 25]  # every tenth and the fold's last
