"""The cycle check (nao_gpdm.cycle) and the trainer's refits that keep the cycle."""

from __future__ import annotations

import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from nao_gpdm import training
from nao_gpdm.cycle import (
    MIN_AMPLITUDE_RATIO,
    PERIOD_TOLERANCE,
    data_cycle_amplitude,
    judge_cycle,
)
from nao_gpdm.datasets import prepare_training_data
from nao_gpdm.joints import DEFAULT_JOINT_NAMES
from nao_gpdm.synth import synthesize
from nao_gpdm.training import CYCLE_REFIT_NOISES, TrainingConfig, train
from nao_gpdm.training_report import evaluate_training, format_report

REPO_ROOT = Path(__file__).resolve().parents[1]
RATE_HZ = 25.0
PERIOD_FRAMES = 25  # 1 s


def _cycle(t: np.ndarray, period: float = 1.0) -> np.ndarray:
    return np.column_stack([np.sin(2 * np.pi * t / period), 0.5 * np.cos(2 * np.pi * t / period)])


class _Rollout:
    """A stand-in for a fitted GPDM whose mean rollout is a given trajectory: the latent
    is the pose itself, so the verdict sees exactly ``trajectory``."""

    def __init__(self, training_poses: np.ndarray, trajectory) -> None:
        self.latent_ = training_poses
        self.posterior_ = SimpleNamespace(dynamics_order=1, n_joints=training_poses.shape[1])
        self._trajectory = trajectory

    def latent_filter(self, horizon: int) -> SimpleNamespace:
        return SimpleNamespace(generate=self._generate)

    def _generate(self, start: np.ndarray, n_steps: int) -> tuple[np.ndarray, np.ndarray]:
        path = self._trajectory(np.arange(n_steps + 1) / RATE_HZ)
        return path, path.copy()


def test_cycle_amplitude_of_known_recordings() -> None:
    t = np.arange(400) / 25.0
    steady = _cycle(t) * [1.0, 2.0]  # 25 frames a cycle
    assert data_cycle_amplitude(steady, 25.0) == pytest.approx(1.0, abs=0.01)
    # Every other cycle at half the amplitude: a one-cycle window spans half the range
    # or (straddling both) three quarters; the median of those windows is what one
    # repeated cycle can reach.
    gain = np.where((t // 1.0) % 2 == 0, 1.0, 0.5)[:, None]
    varying = steady * gain
    windows = [
        np.mean(np.ptp(varying[s : s + 25], axis=0) / np.ptp(varying, axis=0))
        for s in range(len(varying) - 24)
    ]
    assert data_cycle_amplitude(varying, 25.0) == pytest.approx(np.median(windows))
    assert 0.5 <= data_cycle_amplitude(varying, 25.0) < 0.9
    # No period (or one longer than the recording): nothing to compare, 1.
    assert data_cycle_amplitude(steady, math.nan) == 1.0
    assert data_cycle_amplitude(steady[:20], 25.0) == 1.0


def test_a_rollout_that_repeats_the_cycle_keeps_it() -> None:
    data = _cycle(np.arange(200) / RATE_HZ)
    verdict = judge_cycle(_Rollout(data, _cycle), data, RATE_HZ)
    assert verdict.periodic and verdict.data_period == pytest.approx(PERIOD_FRAMES, rel=0.01)
    assert verdict.keeps_cycle, verdict.summary()
    assert verdict.report["period_ratio"] == pytest.approx(1.0, abs=0.01)
    assert verdict.cycle_amplitude_ratio == pytest.approx(1.0, abs=0.02)
    assert "keeps the cycle" in verdict.summary()


@pytest.mark.parametrize(
    "trajectory, why",
    [
        (lambda t: _cycle(t) * np.exp(-t / 5.0)[:, None], "dies"),
        (lambda t: np.zeros((len(t), 2)) + [0.3, 0.1], "holds a pose"),
        (lambda t: _cycle(t, 1.0 + 2 * PERIOD_TOLERANCE), "too slow"),
        (lambda t: (MIN_AMPLITUDE_RATIO - 0.1) * _cycle(t), "too small"),
        (lambda t: _cycle(t) + t[:, None], "runs off"),
    ],
)
def test_a_rollout_that_loses_the_cycle_does_not_keep_it(trajectory, why) -> None:
    data = _cycle(np.arange(200) / RATE_HZ)
    verdict = judge_cycle(_Rollout(data, trajectory), data, RATE_HZ)
    assert not verdict.keeps_cycle, why
    assert "does not keep" in verdict.summary() or "runs off" in verdict.summary()


def test_data_without_a_period_has_no_cycle_to_keep() -> None:
    data = np.column_stack([np.linspace(0.0, 1.0, 200), np.linspace(0.0, 0.5, 200) ** 2])
    verdict = judge_cycle(_Rollout(data, _cycle), data, RATE_HZ)
    assert not verdict.periodic and not verdict.keeps_cycle
    assert verdict.summary() == "the training frames show no period"


# -- the trainer's refits -------------------------------------------------------------------


@pytest.fixture(scope="module")
def walk_data():
    poses = synthesize("walk_forward", 160, 100.0, seed=0)
    config = TrainingConfig(n_frames=120, n_outer=2, n_inner=2, correction="none")
    return prepare_training_data([poses], config, DEFAULT_JOINT_NAMES)


def _judged_by_noise(keeping: set[float], seen: list[float | None], periodic: bool = True):
    """A judge_cycle that keeps the cycle of the fits whose dynamics started at a noise
    in ``keeping`` (None: the default fit), recording the order it saw them in."""

    def judge(model, poses, rate_hz):
        kernel = model.dynamics_kernel
        noise = None if kernel is None else kernel.as_dict()["alpha4"]
        seen.append(noise)
        return SimpleNamespace(
            periodic=periodic, keeps_cycle=noise in keeping, summary=lambda: "judged"
        )

    return judge


def test_a_fit_that_keeps_its_cycle_is_not_refitted(walk_data, monkeypatch) -> None:
    seen: list = []
    monkeypatch.setattr(training, "judge_cycle", _judged_by_noise({None}, seen))
    model = train(walk_data)
    assert seen == [None] and model.dynamics_kernel is None
    assert evaluate_training(model, walk_data)["training"]["cycle_refit_noise"] is None


def test_refits_in_order_until_one_keeps_the_cycle(walk_data, monkeypatch) -> None:
    seen: list = []
    kept = CYCLE_REFIT_NOISES[1]
    monkeypatch.setattr(training, "judge_cycle", _judged_by_noise({kept}, seen))
    folds: list = []
    real_fit_correction = training.fit_correction

    def fit_correction(sequences, make_model, joint_names, n_folds):
        def fold_model():
            model = make_model()
            folds.append(model.dynamics_kernel.as_dict()["alpha4"])
            return model

        return real_fit_correction(sequences, fold_model, joint_names, n_folds=n_folds)

    monkeypatch.setattr(training, "fit_correction", fit_correction)
    model = train(walk_data, TrainingConfig(n_frames=120, n_outer=2, n_inner=2))
    assert seen == [None, *CYCLE_REFIT_NOISES[:2]]
    assert model.dynamics_kernel.as_dict()["alpha4"] == kept
    # every fold of the correction fits the kept configuration
    assert folds == [kept] * training.CORRECTION_FOLDS
    assert model.correction_ is not None
    # and the training report says which refit it is
    report = evaluate_training(model, walk_data)
    assert report["training"]["cycle_refit_noise"] == kept
    assert f"the cycle check's refit, dynamics noise {kept:g}" in format_report("walk", report)


def test_no_refit_keeps_the_cycle_keeps_the_first_fit(walk_data, monkeypatch) -> None:
    seen: list = []
    monkeypatch.setattr(training, "judge_cycle", _judged_by_noise(set(), seen))
    model = train(walk_data)
    assert seen == [None, *CYCLE_REFIT_NOISES]
    assert model.dynamics_kernel is None


@pytest.mark.parametrize("config_change", [{"cycle_check": False}, {}])
def test_no_check_without_a_period_or_when_off(walk_data, monkeypatch, config_change) -> None:
    seen: list = []
    monkeypatch.setattr(training, "judge_cycle", _judged_by_noise(set(), seen, periodic=False))
    config = TrainingConfig(n_frames=120, n_outer=2, n_inner=2, correction="none", **config_change)
    model = train(walk_data, config)
    assert seen == ([] if config_change else [None])
    assert model.dynamics_kernel is None


def test_the_paper_configuration_has_no_cycle_check() -> None:
    assert TrainingConfig().cycle_check and not TrainingConfig.paper().cycle_check
    with pytest.raises(training.TrainingConfigError, match="cycle_check"):
        TrainingConfig(cycle_check="yes")


def test_the_shipped_lateral_walk_is_refitted_until_its_rollout_keeps_the_cycle() -> None:
    """The real case: the default fit's rollout dies in the side step's pauses."""
    from nao_gpdm.datasets import load_training_data

    config = TrainingConfig(correction="none")
    data = load_training_data([REPO_ROOT / "bags" / "lateral_walk"], config)
    model = train(data)
    verdict = judge_cycle(model, data.sequences[0], data.rate_hz)
    assert verdict.keeps_cycle, verdict.summary()
    assert model.dynamics_kernel is not None  # a refit: the default fit did not keep it
    assert model.dynamics_kernel.as_dict()["alpha4"] in CYCLE_REFIT_NOISES
