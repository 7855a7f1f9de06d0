"""Baselines and the prediction-error protocol, against systems with known answers."""

from __future__ import annotations

import numpy as np
import pytest

from nao_gpdm.baselines import (
    LastPoseBaseline,
    LinearARBaseline,
    evaluate_kstep,
    evaluate_onestep,
)

N_JOINTS = 10


def linear_system(n: int, start: np.ndarray, seed: int = 0) -> tuple[np.ndarray, dict]:
    """Poses ``y = mean + C z`` of a 3-D affine system ``z' = A z + b`` (a decaying spiral)."""
    angle, radius, rate = 0.2, 0.99, 0.95
    transition = np.array(
        [
            [radius * np.cos(angle), -radius * np.sin(angle), 0.0],
            [radius * np.sin(angle), radius * np.cos(angle), 0.0],
            [0.0, 0.0, rate],
        ]
    )
    offset = np.array([0.0, 0.0, 0.1])
    rng = np.random.default_rng(seed)
    mixing = rng.normal(size=(3, N_JOINTS))
    mean = rng.normal(size=N_JOINTS)
    latent = [np.asarray(start, dtype=float)]
    for _ in range(n - 1):
        latent.append(transition @ latent[-1] + offset)
    system = {"A": transition, "b": offset, "C": mixing, "mean": mean}
    return mean + np.array(latent) @ mixing, system


def simulate(system: dict, poses: np.ndarray, k: int) -> np.ndarray:
    """True k-step-ahead poses from each pose, by inverting the (full column rank) mixing."""
    latent = np.linalg.lstsq(system["C"].T, (poses - system["mean"]).T, rcond=None)[0].T
    for _ in range(k):
        latent = latent @ system["A"].T + system["b"]
    return system["mean"] + latent @ system["C"]


def test_ar_baseline_is_exact_on_a_noiseless_linear_system() -> None:
    train, system = linear_system(300, np.array([3.0, 0.0, -1.0]))
    test, _ = linear_system(120, np.array([-1.0, 2.0, 4.0]))
    model = LinearARBaseline(n_components=3).fit(train)
    np.testing.assert_allclose(model.predict_next(test), simulate(system, test, 1), atol=1e-8)
    np.testing.assert_allclose(model.predict_ahead(test, 6), simulate(system, test, 6), atol=1e-8)
    assert evaluate_onestep(model.predict_next, test) < 1e-8
    assert evaluate_kstep(model.predict_ahead, test, 10) < 1e-8
    # The last-pose baseline is far from exact on the same data: the check has teeth.
    last = LastPoseBaseline().fit(train)
    assert evaluate_onestep(last.predict_next, test) > 1e-2


def test_ar_baseline_respects_sequence_boundaries() -> None:
    # Two pieces of the same system from different starts: gluing them adds one pair
    # (end of the first -> start of the second) that breaks the dynamics.
    first, system = linear_system(150, np.array([3.0, 0.0, -1.0]))
    second, _ = linear_system(150, np.array([-2.0, 1.5, 5.0]))
    separate = LinearARBaseline().fit([first, second])
    glued = LinearARBaseline().fit(np.vstack([first, second]))
    for poses in (first, second):
        truth = simulate(system, poses, 1)
        np.testing.assert_allclose(separate.predict_next(poses), truth, atol=1e-8)
        assert np.max(np.abs(glued.predict_next(poses) - truth)) > 1e-3


def test_ar_baseline_matches_scikit_learn_pca_and_regression() -> None:
    from sklearn.decomposition import PCA
    from sklearn.linear_model import LinearRegression

    rng = np.random.default_rng(7)
    clean, _ = linear_system(400, np.array([2.0, -1.0, 0.5]), seed=3)
    train = clean + rng.normal(scale=0.05, size=clean.shape)
    held_out = train[-50:] + rng.normal(scale=0.05, size=(50, N_JOINTS))
    ours = LinearARBaseline(n_components=3).fit(train)

    pca = PCA(n_components=3, svd_solver="full").fit(train)
    latent = pca.transform(train)
    regression = LinearRegression().fit(latent[:-1], latent[1:])
    latent_next = regression.predict(pca.transform(held_out))
    expected = pca.inverse_transform(latent_next)
    np.testing.assert_allclose(ours.predict_next(held_out), expected, atol=1e-9)
    np.testing.assert_allclose(ours.components_ @ ours.components_.T, np.eye(3), atol=1e-12)


@pytest.mark.parametrize("k", [1, 3, 7])
def test_last_pose_rmse_on_a_sine_is_analytic(k: int) -> None:
    # y_{t+k} - y_t = 2 a cos(w t + w k / 2 + phi) sin(w k / 2); averaged over whole
    # periods cos^2 -> 1/2, so RMSE = sqrt(2 mean(a^2)) |sin(w k / 2)|.
    period = 20
    pairs = 10 * period
    n = pairs + k
    w = 2 * np.pi / period
    amplitude = np.linspace(0.2, 1.0, N_JOINTS)
    phase = np.linspace(0.0, 3.0, N_JOINTS)
    poses = amplitude * np.sin(w * np.arange(n)[:, None] + phase)
    expected = np.sqrt(2 * np.mean(amplitude**2)) * abs(np.sin(w * k / 2))
    model = LastPoseBaseline().fit(poses)
    assert evaluate_kstep(model.predict_ahead, poses, k) == pytest.approx(expected, rel=1e-12)
    if k == 1:
        assert evaluate_onestep(model.predict_next, poses) == pytest.approx(expected, rel=1e-12)


def test_evaluation_aligns_row_t_with_frame_t_plus_k() -> None:
    velocity = np.linspace(-0.5, 0.5, 4)
    ramp = np.arange(30)[:, None] * velocity + 1.0
    k = 4

    def extrapolate(poses: np.ndarray, steps: int) -> np.ndarray:
        return poses + steps * velocity

    assert evaluate_kstep(extrapolate, ramp, k) == pytest.approx(0.0, abs=1e-12)
    assert evaluate_onestep(lambda poses: poses + velocity, ramp) == pytest.approx(0.0, abs=1e-12)
    # Predicting one step too few is off by one velocity step on every frame.
    off_by_one = evaluate_kstep(lambda poses, steps: poses + (steps - 1) * velocity, ramp, k)
    assert off_by_one == pytest.approx(np.sqrt(np.mean(velocity**2)), rel=1e-12)


def test_evaluation_pools_sequences_without_crossing_them() -> None:
    rng = np.random.default_rng(5)
    first, second, short = (
        rng.normal(size=(40, 3)),
        rng.normal(size=(25, 3)),
        rng.normal(size=(2, 3)),
    )
    k = 3
    model = LastPoseBaseline().fit([first, second])
    errors = np.concatenate([first[k:] - first[:-k], second[k:] - second[:-k]])
    expected = np.sqrt(np.mean(errors**2))
    assert evaluate_kstep(model.predict_ahead, [first, second, short], k) == pytest.approx(expected)
    assert evaluate_kstep(model.predict_ahead, np.vstack([first, second]), k) != pytest.approx(
        expected
    )


def test_evaluation_rejects_bad_predictors_and_input() -> None:
    poses = np.random.default_rng(0).normal(size=(20, 3))
    with pytest.raises(ValueError, match="shape"):
        evaluate_onestep(lambda p: p[:-1], poses)
    with pytest.raises(ValueError, match="NaN"):
        evaluate_onestep(lambda p: np.full_like(p, np.nan), poses)
    with pytest.raises(ValueError, match="longer than k"):
        evaluate_kstep(lambda p, k: p, poses, 20)
    with pytest.raises(ValueError, match="positive integer"):
        evaluate_kstep(lambda p, k: p, poses, 0)


def test_baselines_reject_bad_input() -> None:
    poses = np.random.default_rng(1).normal(size=(50, 4))
    with pytest.raises(RuntimeError, match="not fitted"):
        LinearARBaseline().predict_next(poses)
    model = LinearARBaseline().fit(poses)
    with pytest.raises(ValueError, match="N x 4"):
        model.predict_next(poses[:, :3])
    bad = poses.copy()
    bad[2, 2] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        model.predict_next(bad)
    with pytest.raises(ValueError, match="NaN"):
        LinearARBaseline().fit(bad)
    with pytest.raises(ValueError, match="n_components"):
        LinearARBaseline(n_components=5).fit(poses)
    with pytest.raises(ValueError, match="pairs"):
        LinearARBaseline(n_components=3).fit([poses[:2], poses[2:4]])
    with pytest.raises(ValueError, match="positive integer"):
        LastPoseBaseline().fit(poses).predict_ahead(poses, -1)


def test_single_pose_and_parameters_follow_estimator_conventions() -> None:
    train, _ = linear_system(200, np.array([3.0, 0.0, -1.0]))
    model = LinearARBaseline(n_components=3)
    assert model.fit(train) is model and model.n_components == 3
    np.testing.assert_allclose(model.predict_next(train[10]), model.predict_next(train)[10])
    assert model.predict_next(train[10]).shape == (N_JOINTS,)
    assert model.transform(train).shape == (200, 3)
    last = LastPoseBaseline().fit(train)
    np.testing.assert_array_equal(last.predict_ahead(train, 5), train)
    assert last.predict_ahead(train, 5) is not train
