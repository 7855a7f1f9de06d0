"""Reductions against independent references: scikit-learn, numpy eigvalsh, finite differences."""

from __future__ import annotations

import json

import numpy as np
import pytest
from sklearn.base import clone
from sklearn.decomposition import PCA as SkPCA
from sklearn.decomposition import KernelPCA as SkKernelPCA
from sklearn.metrics import pairwise_distances
from sklearn.preprocessing import StandardScaler

from nao_gpdm.reduction import (
    PCA,
    REDUCTION_NAMES,
    AutoEncoder,
    KernelPCA,
    NotFittedError,
    Reduction,
    Standardizer,
    autoencoder_loss,
    make_reduction,
)

N, M = 200, 23
EPS = np.finfo(float).eps


def _curve(t: np.ndarray, seed: int) -> np.ndarray:
    """A noisy closed nonlinear curve in 23-D, like one gait cycle per 2 pi."""
    basis = np.random.default_rng(0).normal(size=(4, M))
    features = np.c_[np.sin(t), np.cos(t), np.sin(2 * t) ** 2, np.cos(3 * t) * np.sin(t)]
    noise = 0.05 * np.random.default_rng(seed).normal(size=(t.size, M))
    return features @ basis + noise + np.linspace(-1, 1, M)


@pytest.fixture(scope="module")
def train() -> np.ndarray:
    return _curve(np.linspace(0, 4 * np.pi, N), seed=1)


@pytest.fixture(scope="module")
def held_out() -> np.ndarray:
    return _curve(np.random.default_rng(5).uniform(0, 2 * np.pi, 40), seed=2)


def _sklearn_standardized(Y: np.ndarray) -> np.ndarray:
    return StandardScaler().fit_transform(Y)


def _centred_gram_eigenvalues(gram: np.ndarray) -> np.ndarray:
    n = gram.shape[0]
    J = np.eye(n) - np.full((n, n), 1.0 / n)
    return np.sort(np.linalg.eigvalsh(J @ gram @ J))[::-1]


def _assert_equal_up_to_column_signs(actual: np.ndarray, expected: np.ndarray, atol: float):
    assert actual.shape == expected.shape
    for j in range(actual.shape[1]):
        sign = np.sign(actual[:, j] @ expected[:, j])
        assert sign != 0
        np.testing.assert_allclose(actual[:, j], sign * expected[:, j], rtol=0, atol=atol)


def _sklearn_kernel_args(name: str, Yn: np.ndarray) -> dict:
    if name == "linear":
        return {"kernel": "linear"}
    if name == "polynomial":
        return {"kernel": "poly", "gamma": 1.0 / M, "coef0": 0.0, "degree": 3}
    if name == "tanh":
        return {"kernel": "sigmoid", "gamma": 1.0 / M, "coef0": -1.0}
    distances = pairwise_distances(Yn)
    sigma = np.median(distances[np.triu_indices(len(Yn), k=1)])
    return {"kernel": "rbf", "gamma": 1.0 / (2.0 * sigma**2)}


# --- Standardizer ----------------------------------------------------------------------


def test_standardizer_matches_sklearn_and_leaves_still_joints_unscaled(train):
    Y = train.copy()
    Y[:, 4] = 0.3  # a joint that does not move
    Y[:, 7] = -0.1 + 1e-10 * np.sin(np.arange(N))  # moves less than 1e-8 rad
    standardizer = Standardizer().fit(Y)
    Z = standardizer.transform(Y)
    moving = np.setdiff1d(np.arange(M), [4, 7])
    np.testing.assert_allclose(Z[:, moving], _sklearn_standardized(Y[:, moving]), atol=1e-12)
    np.testing.assert_allclose(Z[:, [4, 7]], Y[:, [4, 7]] - Y[:, [4, 7]].mean(axis=0), atol=1e-14)
    assert np.all(standardizer.scale_[[4, 7]] == 1.0)
    np.testing.assert_allclose(standardizer.mean_, Y.mean(axis=0), atol=1e-14)
    np.testing.assert_allclose(standardizer.inverse_transform(Z), Y, atol=1e-12)
    centred_only = Standardizer(scale=False).fit(Y)
    np.testing.assert_allclose(centred_only.transform(Y), Y - Y.mean(axis=0), atol=1e-14)


# --- kernel PCA against scikit-learn -----------------------------------------------------


@pytest.mark.parametrize("name", ["linear", "polynomial", "rbf", "tanh"])
def test_kernel_pca_matches_sklearn(name, train, held_out):
    ours = KernelPCA(n_components=3, kernel=name)
    latent = ours.fit_transform(train)
    Yn = _sklearn_standardized(train)
    reference = SkKernelPCA(n_components=3, eigen_solver="dense", **_sklearn_kernel_args(name, Yn))
    expected = reference.fit_transform(Yn)
    _assert_equal_up_to_column_signs(latent, expected, atol=1e-8)
    expected_new = reference.transform(StandardScaler().fit(train).transform(held_out))
    _assert_equal_up_to_column_signs(ours.transform(held_out), expected_new, atol=1e-8)
    np.testing.assert_allclose(ours.eigenvalues_[:3], reference.eigenvalues_, rtol=1e-10)


def test_kernel_pca_without_standardizing_matches_sklearn_on_centred_angles(train, held_out):
    ours = KernelPCA(n_components=3, kernel="rbf", kernel_params={"sigma": 5.0}, standardize=False)
    latent = ours.fit_transform(train)
    mean = train.mean(axis=0)
    reference = SkKernelPCA(3, kernel="rbf", gamma=1 / (2 * 5.0**2), eigen_solver="dense")
    _assert_equal_up_to_column_signs(latent, reference.fit_transform(train - mean), atol=1e-8)
    _assert_equal_up_to_column_signs(
        ours.transform(held_out), reference.transform(held_out - mean), atol=1e-8
    )


@pytest.mark.parametrize("name", ["linear", "polynomial", "tanh", "rbf", "rbf_ht_a", "rbf_ht_b"])
def test_out_of_sample_transform_of_training_data_equals_fit_transform(name, train):
    reduction = make_reduction(name)
    latent = reduction.fit_transform(train)
    np.testing.assert_allclose(reduction.transform(train), latent, rtol=0, atol=1e-10)
    # The sign convention: each eigenvector's largest-magnitude entry is positive.
    vectors = reduction.eigenvectors_
    assert np.all(vectors[np.argmax(np.abs(vectors), axis=0), np.arange(3)] > 0)


# --- PCA -------------------------------------------------------------------------------


def test_pca_matches_sklearn_and_linear_kernel_pca(train, held_out):
    pca = PCA(n_components=3).fit(train)
    Yn = _sklearn_standardized(train)
    reference = SkPCA(n_components=3).fit(Yn)
    # Unbiased (N - 1) covariance, like sklearn's explained_variance_.
    all_variances = SkPCA().fit(Yn).explained_variance_
    np.testing.assert_allclose(pca.eigenvalues_, all_variances, rtol=1e-10, atol=1e-13)
    _assert_equal_up_to_column_signs(pca.components_.T, reference.components_.T, atol=1e-10)
    latent = pca.transform(train)
    _assert_equal_up_to_column_signs(latent, reference.transform(Yn), atol=1e-10)
    linear = KernelPCA(n_components=3, kernel="linear")
    _assert_equal_up_to_column_signs(latent, linear.fit_transform(train), atol=1e-9)
    _assert_equal_up_to_column_signs(pca.transform(held_out), linear.transform(held_out), 1e-9)
    np.testing.assert_allclose(linear.eigenvalues_[:M], (N - 1) * all_variances, rtol=1e-9)
    # Inverse: the rank-3 reconstruction sklearn gives, mapped back to joint angles.
    scaler = StandardScaler().fit(train)
    expected = scaler.inverse_transform(reference.inverse_transform(reference.transform(Yn)))
    np.testing.assert_allclose(pca.inverse_transform(latent), expected, atol=1e-10)
    full = PCA(n_components=M).fit(train)
    np.testing.assert_allclose(full.inverse_transform(full.transform(train)), train, atol=1e-10)
    components = pca.components_
    assert np.all(components[np.arange(3), np.argmax(np.abs(components), axis=1)] > 0)


# --- contribution rates and negative eigenvalues ---------------------------------------------


def test_contribution_rates_against_an_independent_computation(train):
    pca = PCA().fit(train)
    variances = np.sort(np.linalg.eigvalsh(np.cov(_sklearn_standardized(train), rowvar=False)))
    variances = np.clip(variances[::-1], 0, None)
    np.testing.assert_allclose(
        pca.contribution_rates(M), np.cumsum(variances) / variances.sum(), rtol=1e-10
    )
    assert pca.contribution_rates(M)[-1] == pytest.approx(1.0, abs=1e-12)
    assert len(pca.contribution_rates(40)) == M  # no more rates than eigenvalues

    for name in ("linear", "rbf", "tanh", "rbf_ht_a"):
        kpca = make_reduction(name).fit(train)
        eigenvalues = _centred_gram_eigenvalues(kpca.kernel_(_sklearn_standardized(train)))
        positive = eigenvalues[eigenvalues > 1e-9 * eigenvalues[0]]
        expected = np.cumsum(positive) / positive.sum()
        rates = kpca.contribution_rates(max_dim=N)
        np.testing.assert_allclose(rates[:6], expected[:6], rtol=1e-9)
        np.testing.assert_allclose(kpca.contribution_report()["rates"], expected[:6], rtol=1e-9)
        assert np.all(np.diff(rates) >= 0)
        assert rates[len(positive) - 1] == pytest.approx(1.0, abs=1e-9)
        assert rates[-1] == pytest.approx(1.0, abs=1e-12)
    assert make_reduction("linear").fit(train).contribution_rates(M)[-1] == pytest.approx(1.0)


@pytest.mark.parametrize("name", ["tanh", "rbf_ht_a", "rbf_ht_b", "rbf"])
def test_negative_eigenvalues_are_reported(name, train):
    kpca = make_reduction(name).fit(train)
    eigenvalues = _centred_gram_eigenvalues(kpca.kernel_(_sklearn_standardized(train)))
    threshold = N * EPS * np.abs(eigenvalues).max()
    # The comparison is only meaningful if no eigenvalue sits near the rounding threshold.
    assert not np.any(
        (np.abs(eigenvalues) > threshold / 100) & (np.abs(eigenvalues) < 100 * threshold)
    )
    negative = eigenvalues[eigenvalues < -threshold]
    report = kpca.contribution_report()
    assert report["n_negative"] == negative.size == kpca.negative_eigenvalues_.size
    if name == "rbf":
        assert negative.size == 0 and report["most_negative"] == 0.0
        return
    assert negative.size > 0
    np.testing.assert_allclose(np.sort(kpca.negative_eigenvalues_), np.sort(negative), rtol=1e-8)
    assert report["most_negative"] == pytest.approx(negative.min(), rel=1e-8)
    positive_sum = eigenvalues[eigenvalues > threshold].sum()
    assert report["negative_to_positive"] == pytest.approx(-negative.sum() / positive_sum, 1e-8)
    assert report["n_positive"] == np.sum(eigenvalues > threshold)
    json.dumps(report)


def test_leading_component_without_positive_eigenvalue_is_an_error(train):
    line = np.outer(np.linspace(-1, 1, 50), np.arange(1, M + 1))  # rank-1 motion
    with pytest.raises(ValueError, match="component 2 of 3"):
        KernelPCA(n_components=3, kernel="linear").fit(line)
    with pytest.raises(ValueError, match="eigenvalue"):
        PCA(n_components=3).fit(line)
    assert KernelPCA(n_components=1, kernel="linear").fit(line).eigenvalues_[0] > 0


# --- auto-encoder ----------------------------------------------------------------------


def test_autoencoder_gradient_matches_central_differences():
    rng = np.random.default_rng(11)
    Y, d = rng.normal(size=(30, 5)), 3
    theta = rng.normal(size=2 * 5 * d + d + 5)
    _, gradient = autoencoder_loss(theta, Y, d)
    h = 1e-6
    numeric = np.empty_like(theta)
    for i in range(theta.size):
        step = np.zeros_like(theta)
        step[i] = h
        numeric[i] = (
            autoencoder_loss(theta + step, Y, d)[0] - autoencoder_loss(theta - step, Y, d)[0]
        ) / (2 * h)
    assert np.linalg.norm(gradient - numeric) / np.linalg.norm(numeric) < 1e-6


def test_autoencoder_is_deterministic_and_beats_the_mean(train, held_out):
    first = AutoEncoder(n_components=3, max_iter=300, seed=0).fit(train)
    second = AutoEncoder(n_components=3, max_iter=300, seed=0).fit(train)
    other = AutoEncoder(n_components=3, max_iter=300, seed=1).fit(train)
    np.testing.assert_array_equal(first.transform(held_out), second.transform(held_out))
    assert not np.allclose(first.transform(held_out), other.transform(held_out))

    Yn = _sklearn_standardized(train)
    code = np.tanh(Yn @ first.encoder_weights_ + first.encoder_bias_)
    np.testing.assert_allclose(first.transform(train), code, atol=1e-12)
    decoded = code @ first.decoder_weights_ + first.decoder_bias_
    mse = np.mean((decoded - Yn) ** 2)
    assert first.reconstruction_error_ == pytest.approx(mse, rel=1e-10)
    mean_predictor_mse = np.mean((Yn - Yn.mean(axis=0)) ** 2)
    assert mse < 0.2 * mean_predictor_mse
    restored = first.inverse_transform(first.transform(train))
    scaler = StandardScaler().fit(train)
    np.testing.assert_allclose(restored, scaler.inverse_transform(decoded), atol=1e-10)


# --- parameters, serialisation, factory ----------------------------------------------------


@pytest.mark.parametrize("name", REDUCTION_NAMES)
def test_to_dict_round_trip_gives_identical_transform(name, train, held_out):
    params = {"max_iter": 50} if name == "autoencoder" else {}
    reduction = make_reduction(name, n_components=3, **params).fit(train)
    data = reduction.to_dict()
    assert set(data) == {"params", "arrays"}
    assert all(type(a) is np.ndarray for a in data["arrays"].values())
    stored = {"params": json.loads(json.dumps(data["params"])), "arrays": dict(data["arrays"])}
    for restored in (Reduction.from_dict(stored), type(reduction).from_dict(stored)):
        assert type(restored) is type(reduction)
        assert restored.get_params() == reduction.get_params()
        np.testing.assert_array_equal(restored.transform(held_out), reduction.transform(held_out))
        if hasattr(reduction, "inverse_transform"):
            latent = reduction.transform(held_out)
            np.testing.assert_array_equal(
                restored.inverse_transform(latent), reduction.inverse_transform(latent)
            )
    other = PCA if name != "pca" else AutoEncoder
    with pytest.raises(ValueError, match="not a"):
        other.from_dict(stored)


def test_from_dict_rejects_incomplete_descriptions(train):
    data = make_reduction("rbf").fit(train).to_dict()
    del data["arrays"]["eigenvectors"]
    with pytest.raises(ValueError, match="eigenvectors"):
        Reduction.from_dict(data)
    with pytest.raises(ValueError, match="unknown reduction type"):
        Reduction.from_dict({"params": {"type": "isomap", "init": {}, "state": {}}, "arrays": {}})


def test_parameters_are_stored_unchanged_and_clonable():
    kernel_params = {"sigma": 2.0}
    reduction = KernelPCA(n_components=2, kernel="rbf", kernel_params=kernel_params)
    assert reduction.kernel_params is kernel_params
    assert reduction.get_params() == {
        "n_components": 2,
        "kernel": "rbf",
        "kernel_params": {"sigma": 2.0},
        "standardize": True,
    }
    clone(reduction)  # sklearn checks every parameter survives __init__ unchanged
    clone(PCA(n_components=4, standardize=False))
    clone(AutoEncoder(max_iter=10, seed=3))
    assert AutoEncoder().set_params(seed=5).seed == 5


def test_numpy_scalar_parameters_still_serialise_to_json(train):
    reduction = KernelPCA(n_components=np.int64(2), kernel_params={"sigma": np.float64(3.0)})
    params = reduction.fit(train).to_dict()["params"]
    assert json.loads(json.dumps(params))["init"]["kernel_params"] == {"sigma": 3.0}


def test_make_reduction_builds_each_name(train):
    assert isinstance(make_reduction("pca"), PCA)
    assert isinstance(make_reduction("autoencoder", max_iter=5), AutoEncoder)
    for name in ("linear", "polynomial", "tanh", "rbf", "rbf_ht_a", "rbf_ht_b"):
        reduction = make_reduction(name, n_components=2)
        assert isinstance(reduction, KernelPCA) and reduction.kernel == name
    fitted = make_reduction("rbf", sigma=2.0).fit(train)
    assert fitted.kernel_.sigma == 2.0
    default = make_reduction("rbf").fit(train)
    distances = pairwise_distances(_sklearn_standardized(train))
    assert default.kernel_.sigma == pytest.approx(np.median(distances[np.triu_indices(N, 1)]))
    assert make_reduction("rbf_ht_b").fit(train).kernel_.params["sigma"] == 3.46


# --- bad input ------------------------------------------------------------------------


@pytest.mark.parametrize("name", REDUCTION_NAMES)
def test_bad_input_is_a_value_error_naming_it(name, train):
    params = {"max_iter": 5} if name == "autoencoder" else {}
    for bad_value in (np.nan, np.inf):
        bad = train.copy()
        bad[17, 3] = bad_value
        with pytest.raises(ValueError, match="NaN or inf"):
            make_reduction(name, **params).fit(bad)
    with pytest.raises(ValueError, match="frames"):
        make_reduction(name, **params).fit(train[:3])
    with pytest.raises(ValueError, match="2-D"):
        make_reduction(name, **params).fit(train[0])
    with pytest.raises(NotFittedError, match="fit"):
        make_reduction(name, **params).transform(train)
    with pytest.raises(ValueError, match="n_components"):
        make_reduction(name, n_components=0, **params).fit(train)
    with pytest.raises(ValueError, match="n_components"):
        make_reduction(name, n_components=2.5, **params).fit(train)
    with pytest.raises(ValueError, match="standardize"):
        make_reduction(name, standardize="yes", **params).fit(train)
    fitted = make_reduction(name, **params).fit(train)
    with pytest.raises(ValueError, match="22 joints"):
        fitted.transform(train[:, :22])
    with pytest.raises(ValueError, match="NaN or inf"):
        fitted.transform(np.where(train > 2, np.nan, train))


def test_bad_names_and_parameters():
    with pytest.raises(ValueError, match="isomap"):
        make_reduction("isomap")
    with pytest.raises(ValueError, match="sigma"):
        make_reduction("rbf", sigma=-1.0)
    with pytest.raises(ValueError, match="degree"):
        make_reduction("polynomial", degree=1.5)
    with pytest.raises(ValueError, match="kernel_size"):
        make_reduction("pca", kernel_size=3)
    with pytest.raises(ValueError, match="laplace"):
        KernelPCA(kernel="laplace").fit(np.eye(5))
    with pytest.raises(ValueError, match="n_components=24"):
        PCA(n_components=24).fit(np.random.default_rng(0).normal(size=(50, M)))
    with pytest.raises(ValueError, match="max_iter"):
        AutoEncoder(max_iter=0).fit(np.random.default_rng(0).normal(size=(50, M)))


# --- real data -----------------------------------------------------------------------


def _read_webots_motion(path) -> np.ndarray:
    lines = path.read_text().strip().splitlines()
    rows = [line.split(",")[2:] for line in lines[1:]]
    return np.array([[float(v) for v in row if v != ""] for row in rows])


def test_real_walk_data_matches_sklearn(shared_data):
    # Webots walk keyframes: 12 leg joints, two of them (the hip yaw-pitch pair) never move.
    Y = _read_webots_motion(shared_data / "webots_nao" / "Forwards50.motion")
    still = Y.std(axis=0) < 1e-8
    assert still.any()
    pca = PCA(n_components=3).fit(Y)
    Yn = np.where(still, Y - Y.mean(axis=0), 0.0)
    Yn[:, ~still] = _sklearn_standardized(Y[:, ~still])
    reference = SkPCA(n_components=3).fit(Yn)
    _assert_equal_up_to_column_signs(pca.transform(Y), reference.transform(Yn), atol=1e-10)
    rates = pca.contribution_rates()
    assert np.all(np.diff(rates) >= 0) and rates[-1] <= 1.0
    kpca = KernelPCA(n_components=3, kernel="rbf")
    sk = SkKernelPCA(3, eigen_solver="dense", **_sklearn_kernel_args("rbf", Yn))
    _assert_equal_up_to_column_signs(kpca.fit_transform(Y), sk.fit_transform(Yn), atol=1e-8)


def test_a_scale_floor_keeps_a_jittering_joint_small() -> None:
    """METHOD.md §2: a joint that holds still within encoder counts is not scaled up."""
    from nao_gpdm.reduction import Standardizer

    rng = np.random.default_rng(3)
    moving = np.sin(np.linspace(0, 6 * np.pi, 300))[:, None] * 0.4
    jitter = rng.integers(-1, 2, size=(300, 1)) * (2 * np.pi / 4096)  # +-1 count
    poses = np.hstack([moving, jitter])
    plain = Standardizer().fit(poses)
    floored = Standardizer(scale_floor=0.01).fit(poses)
    np.testing.assert_allclose(plain.scale_, poses.std(axis=0))
    np.testing.assert_allclose(floored.scale_, [poses[:, 0].std(), 0.01])
    assert plain.transform(poses)[:, 1].std() == pytest.approx(1.0)
    assert floored.transform(poses)[:, 1].std() == pytest.approx(poses[:, 1].std() / 0.01)
    with pytest.raises(ValueError, match="scale_floor"):
        Standardizer(scale_floor=-1.0).fit(poses)


def test_standardize_as_a_number_is_the_scale_floor() -> None:
    """PCA with standardize=s equals PCA of the poses divided by max(std, s) by hand."""
    rng = np.random.default_rng(4)
    poses = np.hstack([rng.normal(size=(200, 3)), 1e-3 * rng.normal(size=(200, 2))])
    scale = np.maximum(poses.std(axis=0), 0.05)
    by_hand = make_reduction("pca", n_components=2, standardize=False).fit_transform(
        (poses - poses.mean(axis=0)) / scale
    )
    floored = make_reduction("pca", n_components=2, standardize=0.05).fit_transform(poses)
    np.testing.assert_allclose(floored, by_hand, atol=1e-10)
    with pytest.raises(ValueError, match="standardize"):
        make_reduction("pca", n_components=2, standardize=-0.1).fit(poses)
