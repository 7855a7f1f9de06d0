"""GPDM objective, gradients, Algorithm 3 and prediction, against independent references."""

from __future__ import annotations

import numpy as np
import pytest

from nao_gpdm.exceptions import NotFittedError
from nao_gpdm.gpdm import GPDM, GPDMObjective
from nao_gpdm.latent_kernels import DynamicsKernel, ReconstructionKernel
from nao_gpdm.posterior import dynamics_pairs


def _toy_poses(n: int = 40, m: int = 6, seed: int = 1) -> np.ndarray:
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 4 * np.pi, n)
    base = np.c_[np.sin(t), np.cos(t), np.sin(2 * t), np.cos(3 * t), t / 10, np.sin(t) ** 2]
    return base[:, :m] + 0.05 * rng.normal(size=(n, m))


def _objective(lengths, weight, seed=2, order=1):
    rng = np.random.default_rng(seed)
    poses = _toy_poses(sum(lengths))
    poses = poses - poses.mean(axis=0)
    obj = GPDMObjective(
        poses,
        lengths,
        3,
        ReconstructionKernel(beta2=1.3, beta3=0.2),
        DynamicsKernel(alpha1=0.8, alpha2=1.5, alpha3=0.3, alpha4=0.1),
        weight,
        kappa=3.0,
        dynamics_order=order,
    )
    obj.weights = rng.uniform(0.5, 2.0, size=poses.shape[1])
    latent = rng.normal(size=(poses.shape[0], 3))
    return obj, latent


def _direct_objective(obj: GPDMObjective, latent: np.ndarray) -> float:
    """METHOD.md §3's L written out with explicit kernels, slogdet and inv."""
    rec, dyn = obj.reconstruction_kernel.as_dict(), obj.dynamics_kernel.as_dict()

    def sqdist(a, b):
        return np.array([[np.sum((x - y) ** 2) for y in b] for x in a])

    n, m = obj.poses.shape
    d = latent.shape[1]
    K_y = rec["beta1"] * np.exp(-sqdist(latent, latent) / (2 * rec["beta2"] ** 2)) + rec[
        "beta3"
    ] * np.eye(n)
    yw = obj.poses * obj.weights
    x_in = np.vstack(
        [latent[s : s + k - 1] for s, k in zip(obj.first_index, np.diff([*obj.first_index, n]))]
    )
    x_out = np.vstack(
        [latent[s + 1 : s + k] for s, k in zip(obj.first_index, np.diff([*obj.first_index, n]))]
    )
    K_x = (
        dyn["alpha1"] * np.exp(-sqdist(x_in, x_in) / (2 * dyn["alpha2"] ** 2))
        + dyn["alpha3"] * x_in @ x_in.T
        + dyn["alpha4"] * np.eye(len(x_in))
    )
    w = obj.weights
    value = m / 2 * np.linalg.slogdet(K_y)[1] + 0.5 * np.trace(np.linalg.inv(K_y) @ yw @ yw.T)
    value -= n * np.sum(np.log(w))
    value += obj.dynamics_weight * (
        d / 2 * np.linalg.slogdet(K_x)[1] + 0.5 * np.trace(np.linalg.inv(K_x) @ x_out @ x_out.T)
    )
    value += 0.5 * np.sum(latent[obj.first_index] ** 2)
    value += np.log(1 / rec["beta2"] ** 2) + np.log(rec["beta1"]) + np.log(1 / rec["beta3"])
    value += (
        np.log(1 / dyn["alpha2"] ** 2)
        + np.log(dyn["alpha1"])
        + np.log(dyn["alpha3"])
        + np.log(1 / dyn["alpha4"])
    )
    value += np.sum(w**2) / (2 * obj.kappa**2)
    return float(value)


# The last case has more frames than LatentKernel.GRAM_BLOCK: its Gram matrices are
# built in several blocks, and every call after the first reuses the matrices.
CASES = [([40], 1.0), ([40], 2.0), ([15, 25], 1.0), ([12, 10, 18], 2.0), ([70, 90], 2.0)]


@pytest.mark.parametrize(
    "kernel",
    [ReconstructionKernel(beta2=1.3, beta3=0.2), DynamicsKernel(alpha2=1.5, alpha3=0.3)],
    ids=["reconstruction", "dynamics"],
)
def test_gram_is_the_lower_triangle_of_the_kernel_formula(kernel):
    rng = np.random.default_rng(4)
    X = rng.normal(size=(2 * kernel.GRAM_BLOCK + 7, 3))
    values = kernel.as_dict()
    sq = np.sum((X[:, None] - X[None]) ** 2, axis=-1)
    rbf = np.exp(-sq / (2 * kernel.lengthscale**2))
    full = kernel.variance * rbf + kernel.noise * np.eye(len(X))
    if "alpha3" in values:
        full += values["alpha3"] * X @ X.T
    lower = np.tril_indices(len(X))
    terms = kernel.gram(X)
    np.testing.assert_allclose(terms.K[lower], full[lower], rtol=1e-13, atol=1e-14)
    np.testing.assert_allclose(terms.rbf[lower], rbf[lower], rtol=1e-13, atol=1e-14)
    # above the diagonal: nothing computed (0), or the symmetric value beside the diagonal
    upper = np.triu_indices(len(X), 1)
    for got, want in ((terms.K, full), (terms.rbf, rbf)):
        assert np.all((got[upper] == 0) | np.isclose(got[upper], want[upper], rtol=1e-13))
        assert np.count_nonzero(got[upper]) < 0.5 * len(upper[0])
    # reused arrays (as the objective passes them) hold the new points' matrix, to the bit
    Z = rng.normal(size=X.shape)
    reused = kernel.gram(Z, out=terms)
    assert reused.K is terms.K
    np.testing.assert_array_equal(reused.K, kernel.gram(Z).K)
    np.testing.assert_array_equal(reused.rbf, kernel.gram(Z).rbf)


@pytest.mark.parametrize(("lengths", "weight"), CASES)
def test_objective_equals_direct_formula(lengths, weight):
    obj, latent = _objective(lengths, weight)
    value, _ = obj(obj.pack(latent))
    assert value == pytest.approx(_direct_objective(obj, latent), rel=1e-10, abs=1e-8)


@pytest.mark.parametrize(("lengths", "weight"), CASES)
def test_gradient_matches_central_differences(lengths, weight):
    obj, latent = _objective(lengths, weight)
    vector = obj.pack(latent)
    _, grad = obj(vector)
    h = 1e-5
    numeric = np.empty_like(vector)
    for i in range(len(vector)):
        step = np.zeros_like(vector)
        step[i] = h
        numeric[i] = (obj(vector + step)[0] - obj(vector - step)[0]) / (2 * h)
    # Every hyper-parameter and latent coordinate, relative to the gradient's scale.
    rel = np.abs(grad - numeric) / np.maximum(np.abs(numeric), np.max(np.abs(numeric)) * 1e-3)
    assert np.max(rel) < 1e-5
    n_hyper = obj.reconstruction_kernel.n_free + obj.dynamics_kernel.n_free
    assert n_hyper == 6 and np.all(np.abs(numeric[-n_hyper:]) > 0)


def test_weight_update_is_the_exact_minimiser():
    obj, latent = _objective([40], 2.0)
    vector = obj.pack(latent)
    obj.weights = obj.optimal_weights(latent)
    best = obj(vector)[0]
    w_star = obj.weights.copy()
    for m in range(len(w_star)):
        for factor in (0.99, 1.01):
            obj.weights = w_star.copy()
            obj.weights[m] *= factor
            assert obj(vector)[0] > best
        # dL/dw_m = 0 at the minimiser (central differences in w_m).
        h = 1e-6 * w_star[m]
        obj.weights = w_star.copy()
        obj.weights[m] += h
        up = obj(vector)[0]
        obj.weights[m] -= 2 * h
        down = obj(vector)[0]
        assert abs(up - down) / (2 * h) < 1e-4 * abs(best)


def test_outer_iterations_never_increase_the_objective_and_fit_is_deterministic():
    poses = _toy_poses(60)
    seen = []
    model = GPDM(reduction="pca", n_outer=8, n_inner=5, callback=seen.append).fit(poses)
    history = model.objective_history_
    assert len(history) == 8 and [p.iteration for p in seen] == list(range(1, 9))
    assert np.all(np.diff(history) <= 1e-9 * np.abs(history[:-1]))
    assert history[-1] < history[0]
    assert model.objective() == pytest.approx(history[-1], rel=1e-9)
    again = GPDM(reduction="pca", n_outer=8, n_inner=5).fit(poses)
    np.testing.assert_array_equal(model.latent_, again.latent_)


def test_several_sequences_never_pair_across_a_boundary():
    poses = _toy_poses(60)
    model = GPDM(reduction="pca", n_outer=2, n_inner=3).fit([poses[:25], poses[25:]])
    assert list(model.sequence_lengths_) == [25, 35]
    in_index, _ = dynamics_pairs(model.sequence_lengths_)
    assert 24 not in in_index and len(in_index) == 58
    assert len(model.posterior_.dynamics_inputs) == 58


@pytest.fixture(scope="module")
def fitted() -> tuple[GPDM, np.ndarray]:
    poses = _toy_poses(50)
    return GPDM(reduction="rbf", n_outer=5, n_inner=10).fit(poses), poses


def test_predictions_equal_direct_gp_formulas(fitted):
    model, _ = fitted
    rec, dyn = model.reconstruction_kernel_, model.dynamics_kernel_
    x = np.array([[0.3, -0.2, 0.5], [-1.0, 0.4, 0.0]])
    X, X_in, X_out = model.latent_, model.latent_[:-1], model.latent_[1:]

    def rbf(a, b, var, ls):
        return var * np.exp(-((a[:, None, :] - b[None]) ** 2).sum(-1) / (2 * ls**2))

    K_x = (
        rbf(X_in, X_in, dyn.variance, dyn.lengthscale)
        + dyn.linear * X_in @ X_in.T
        + dyn.noise * np.eye(len(X_in))
    )
    k_x = rbf(X_in, x, dyn.variance, dyn.lengthscale) + dyn.linear * X_in @ x.T
    mean, var = model.predict_next_latent(x)
    np.testing.assert_allclose(mean, k_x.T @ np.linalg.solve(K_x, X_out), rtol=1e-8, atol=1e-10)
    kxx = dyn.variance + dyn.linear * np.sum(x**2, 1) + dyn.noise
    np.testing.assert_allclose(var, kxx - np.sum(k_x * np.linalg.solve(K_x, k_x), 0), rtol=1e-6)

    K_y = rbf(X, X, rec.variance, rec.lengthscale) + rec.noise * np.eye(len(X))
    k_y = rbf(X, x, rec.variance, rec.lengthscale)
    pose, pose_var = model.latent_to_pose(x, return_var=True)
    np.testing.assert_allclose(
        pose, model.mean_ + k_y.T @ np.linalg.solve(K_y, model.centred_poses_), atol=1e-10
    )
    s = rec.variance + rec.noise - np.sum(k_y * np.linalg.solve(K_y, k_y), 0)
    np.testing.assert_allclose(pose_var, s[:, None] / model.weights_**2, rtol=1e-6)


def test_rollout_iterates_the_dynamics_mean(fitted):
    model, _ = fitted
    path = model.rollout(model.latent_[0], 5)
    assert path.shape == (6, 3)
    for t in range(5):
        np.testing.assert_allclose(path[t + 1], model.predict_next_latent(path[t])[0])


@pytest.mark.parametrize("with_prior", [False, True])
def test_inference_objective_gradient(fitted, with_prior):
    model, poses = fitted
    prior = (model.latent_[3] + 0.1, 0.05) if with_prior else None
    posterior = model.posterior_
    f = posterior.inference_objective(posterior.target(poses[4] + 0.01), prior)
    x = model.latent_[4] + np.array([0.05, -0.03, 0.02])
    _, grad = f(x)
    numeric = np.array([(f(x + e)[0] - f(x - e)[0]) / 2e-6 for e in np.eye(3) * 1e-6])
    np.testing.assert_allclose(grad, numeric, rtol=1e-5, atol=1e-6 * np.abs(numeric).max())


def test_inferred_latent_restores_the_observed_pose(fitted):
    model, poses = fitted
    restored = model.reconstruct()
    for t in (0, 10, 30):
        x = model.infer_latent(poses[t])
        # As close as the fitted latent itself restores it (within the model's noise).
        err = np.sqrt(np.mean((model.latent_to_pose(x) - poses[t]) ** 2))
        assert err <= np.sqrt(np.mean((restored[t] - poses[t]) ** 2)) * 1.05 + 1e-6
    # Filtered with the dynamics prior, the poses are restored about as well as
    # by the fitted latent trajectory (toy noise is 0.05).
    filtered = model.transform(poses[:10])
    assert filtered.shape == (10, 3)
    err = np.sqrt(np.mean((model.latent_to_pose(filtered) - poses[:10]) ** 2))
    assert err < 1.5 * np.sqrt(np.mean((restored[:10] - poses[:10]) ** 2))


def test_bad_input_and_parameters_give_clear_errors(fitted):
    model, poses = fitted
    with pytest.raises(NotFittedError):
        GPDM().predict_next_latent(np.zeros(3))
    bad = poses.copy()
    bad[3, 2] = np.nan
    with pytest.raises(ValueError, match="frame 3, joint 2"):
        GPDM(n_outer=1).fit(bad)
    with pytest.raises(ValueError, match="optimizer"):
        GPDM(optimizer="SCG").fit(poses)
    with pytest.raises(ValueError, match="n_outer"):
        GPDM(n_outer=-1).fit(poses)
    with pytest.raises(ValueError, match="frames"):
        GPDM().fit(poses[:2])
    with pytest.raises(ValueError, match="different numbers of joints"):
        GPDM().fit([poses, poses[:, :3]])
    with pytest.raises(ValueError, match="joints"):
        model.infer_latent(poses[0, :3])
    with pytest.raises(ValueError, match="NaN"):
        model.infer_latent(np.full(poses.shape[1], np.nan))
    with pytest.raises(ValueError, match="coordinates"):
        model.latent_to_pose(np.zeros(2))
    with pytest.raises(ValueError, match="k must be"):
        model.predict_ahead(poses, 0)


@pytest.mark.parametrize("balanced", [True, False])
def test_balanced_weight_is_joints_over_latent_dimensions(balanced):
    """B-GPDM (eq. 18) weights the dynamics term by lambda = M/d, M the joints fitted."""
    poses = _toy_poses(40)[:, :5]
    model = GPDM(n_components=2, reduction="pca", balanced=balanced, n_outer=1, n_inner=2)
    model.fit(poses)
    expected = 5 / 2 if balanced else 1.0
    assert model.dynamics_weight_ == expected
    # ... and it is the weight the objective uses: L changes by (lambda - 1) times the
    # dynamics term when the same state is scored as the other model.
    other = GPDMObjective(
        model.centred_poses_,
        model.sequence_lengths_,
        2,
        model.reconstruction_kernel_,
        model.dynamics_kernel_,
        1.0 if balanced else 5 / 2,
        model.kappa,
    )
    other.weights = np.array(model.weights_)
    assert other(other.pack(model.latent_))[0] != pytest.approx(model.objective())


# --- second-order dynamics (METHOD.md §5) -----------------------------------------------------


def _direct_second_order(obj: GPDMObjective, latent: np.ndarray, lengths) -> float:
    """L with x_t = f(x_{t-1}, x_{t-2}): the dynamics GP's inputs are [x_{t-1}, x_{t-2}]
    for t >= 3 of each sequence, and the first two frames of each get N(0, I)."""
    rec, dyn = obj.reconstruction_kernel.as_dict(), obj.dynamics_kernel.as_dict()
    sq = lambda a, b: ((a[:, None, :] - b[None, :, :]) ** 2).sum(-1)  # noqa: E731
    n, m = obj.poses.shape
    d = latent.shape[1]
    K_y = np.exp(-sq(latent, latent) / (2 * rec["beta2"] ** 2)) + rec["beta3"] * np.eye(n)
    yw = obj.poses * obj.weights
    x_in, x_out, first = [], [], []
    start = 0
    for length in lengths:
        seq = latent[start : start + length]
        first += [seq[0], seq[1]]
        for t in range(2, length):
            x_in.append(np.concatenate([seq[t - 1], seq[t - 2]]))
            x_out.append(seq[t])
        start += length
    x_in, x_out, first = np.array(x_in), np.array(x_out), np.array(first)
    K_x = (
        dyn["alpha1"] * np.exp(-sq(x_in, x_in) / (2 * dyn["alpha2"] ** 2))
        + dyn["alpha3"] * x_in @ x_in.T
        + dyn["alpha4"] * np.eye(len(x_in))
    )
    w = obj.weights
    value = m / 2 * np.linalg.slogdet(K_y)[1] + 0.5 * np.trace(np.linalg.solve(K_y, yw @ yw.T))
    value -= n * np.sum(np.log(w))
    value += obj.dynamics_weight * (
        d / 2 * np.linalg.slogdet(K_x)[1] + 0.5 * np.trace(np.linalg.solve(K_x, x_out @ x_out.T))
    )
    value += 0.5 * np.sum(first**2)
    value += np.log(1 / rec["beta2"] ** 2) + np.log(1 / rec["beta3"])
    value += np.log(1 / dyn["alpha2"] ** 2) + np.log(dyn["alpha1"]) + np.log(dyn["alpha3"])
    value += np.log(1 / dyn["alpha4"]) + np.sum(w**2) / (2 * obj.kappa**2)
    return float(value)


@pytest.mark.parametrize(("lengths", "weight"), [([30], 1.0), ([12, 10, 15], 2.0)])
def test_second_order_objective_and_gradient(lengths, weight):
    obj, latent = _objective(lengths, weight, order=2)
    vector = obj.pack(latent)
    value, grad = obj(vector)
    assert value == pytest.approx(_direct_second_order(obj, latent, lengths), rel=1e-10)
    h = 1e-5
    numeric = np.array(
        [(obj(vector + e)[0] - obj(vector - e)[0]) / (2 * h) for e in np.eye(len(vector)) * h]
    )
    rel = np.abs(grad - numeric) / np.maximum(np.abs(numeric), np.max(np.abs(numeric)) * 1e-3)
    assert np.max(rel) < 1e-5


def test_second_order_model_predicts_from_two_latents():
    poses = _toy_poses(60)
    model = GPDM(reduction="pca", n_outer=3, n_inner=5, dynamics_order=2).fit(poses)
    posterior = model.posterior_
    assert posterior.dynamics_inputs.shape == (58, 6)
    np.testing.assert_array_equal(
        posterior.dynamics_inputs[0], np.concatenate([model.latent_[1], model.latent_[0]])
    )
    # The rollout from two points is the dynamics mean of the sliding state [x_t, x_{t-1}].
    start = model.latent_[10:12]
    path = model.rollout(start, 5)
    previous = start[0]
    for t in range(5):
        state = np.concatenate([path[t], previous])
        np.testing.assert_allclose(path[t + 1], model.predict_next_latent(state)[0], atol=1e-9)
        previous = path[t]
    # The online filter's Newton solver against the scipy reference, order 2.
    from nao_gpdm.evaluation import causal_predictions

    fast, ahead_fast = causal_predictions(model, poses[20:], 5, "newton")
    slow, ahead_slow = causal_predictions(model, poses[20:], 5, "scipy")
    # measured: 1.3e-6 at most, L-BFGS-B's own tolerance on this small model
    np.testing.assert_allclose(fast, slow, atol=5e-6)
    np.testing.assert_allclose(ahead_fast, ahead_slow, atol=5e-6)
    with pytest.raises(ValueError, match="dynamics_order"):
        GPDM(dynamics_order=3).fit(poses)
    with pytest.raises(ValueError, match="coordinates"):
        model.predict_next_latent(np.zeros(3))


def test_joint_noise_floor_caps_the_weights_at_the_box_minimiser():
    """w_m <= sqrt(beta3) / floor, and the W update is L's minimiser over that box."""
    rng = np.random.default_rng(7)
    poses = _toy_poses(60)
    poses = np.hstack([poses, 1e-3 * rng.normal(size=(60, 2))])  # two jittering joints
    free = GPDM(reduction="pca", n_outer=3, n_inner=5).fit(poses)
    floor = 0.05
    capped = GPDM(reduction="pca", n_outer=3, n_inner=5, joint_noise_floor=floor).fit(poses)
    assert free.weights_[-2:].min() > free.weights_[:6].max()  # jitter weighs most
    # (the last W update used the noise beta3 of that moment; the fit moved it since)
    assert capped.weights_[-2:].max() < 0.5 * free.weights_[-2:].min()
    obj = GPDMObjective(
        capped.centred_poses_,
        capped.sequence_lengths_,
        3,
        capped.reconstruction_kernel_,
        capped.dynamics_kernel_,
        capped.dynamics_weight_,
        capped.kappa,
        joint_noise_floor=floor,
    )
    vector = obj.pack(capped.latent_)
    obj.weights = obj.optimal_weights(capped.latent_)
    cap = np.sqrt(capped.reconstruction_kernel_.noise) / floor
    assert np.all(obj.weights <= cap * (1 + 1e-12))
    assert np.sum(np.isclose(obj.weights, cap)) >= 2  # the jittering joints at least
    best = obj(vector)[0]
    for m in range(len(obj.weights)):
        for factor in (0.99, 1.01):
            trial = obj.weights.copy()
            trial[m] *= factor
            if trial[m] > cap:
                continue  # outside the box
            saved, obj.weights = obj.weights, trial
            assert obj(vector)[0] > best
            obj.weights = saved
    with pytest.raises(ValueError, match="joint_noise_floor"):
        GPDM(joint_noise_floor=0.0).fit(poses)


@pytest.mark.parametrize("weight", [1.0, 3.0])
def test_objective_pinned_to_a_hand_computed_case(weight):
    """L of METHOD.md §3 on three frames, one joint, one latent dimension, by hand.

    The latent points 3, 60, -60 lie so far apart (widths 1) that every RBF term off
    the diagonal underflows to 0: K_Y = (1 + beta3) I, and K_X over the inputs (3, 60)
    is [[a1 + 9 a3 + a4, 180 a3], [180 a3, a1 + 3600 a3 + a4]] (the linear part
    couples them), inverted here as a 2 x 2 matrix. The first frame's prior
    1/2 x_1^2 = 4.5 carries weight 1 whatever the balance weight (``weight``).
    """
    a1, a3, a4, b3, w, kappa = 0.5, 0.01, 0.1, 0.25, 2.0, 10.0
    obj = GPDMObjective(
        np.array([[1.0], [-2.0], [1.0]]),
        [3],
        1,
        ReconstructionKernel(beta1=1.0, beta2=1.0, beta3=b3),
        DynamicsKernel(alpha1=a1, alpha2=1.0, alpha3=a3, alpha4=a4),
        weight,
        kappa=kappa,
    )
    obj.weights = np.array([w])
    value, _ = obj(obj.pack(np.array([[3.0], [60.0], [-60.0]])))

    # reconstruction: M/2 ln|K_Y| + 1/2 w^2 y^T y / (1 + beta3) - N ln w
    reconstruction = 1.5 * np.log(1.25) + 0.5 * 4.0 * 6.0 / 1.25 - 3.0 * np.log(2.0)
    k11, k12, k22 = 0.69, 1.8, 36.6  # a1 + 9 a3 + a4, 180 a3, a1 + 3600 a3 + a4
    det = k11 * k22 - k12**2  # 22.014
    # x_out = (60, -60): x_out^T K_X^-1 x_out with K_X^-1 = [[k22, -k12], [-k12, k11]] / det
    quad = (k22 * 3600.0 + 2.0 * k12 * 3600.0 + k11 * 3600.0) / det
    dynamics = weight * (0.5 * np.log(det) + 0.5 * quad)
    first_frame = 0.5 * 3.0**2
    # Wang's priors: ln(1/beta2^2) + ln beta1 + ln(1/beta3), ln(1/alpha2^2) + ln a1 + ln a3 + ln(1/a4)
    priors = np.log(1.0 / b3) + np.log(a1) + np.log(a3) + np.log(1.0 / a4)
    w_prior = w**2 / (2.0 * kappa**2)
    expected = reconstruction + dynamics + first_frame + priors + w_prior
    assert value == pytest.approx(expected, rel=1e-12)
    # The same number as a literal, so a change in the formulas above shows too.
    pinned = {1.0: 3355.7295002, 3.0: 10045.6568289}[weight]
    assert value == pytest.approx(pinned, abs=1e-6)


# -- L-BFGS-B with bounded log-noise --------------------------------------------------------


def test_log_noise_coordinates_find_the_noise_and_keep_the_gradient():
    from nao_gpdm.gpdm import LogNoiseCoordinates

    obj, latent = _objective([40], 2.0)
    vector = obj.pack(latent)
    coordinates = LogNoiseCoordinates(obj, len(vector))
    n_x = latent.size
    # beta1 is fixed: [beta2, beta3] then [alpha1..alpha4]; the noises are beta3 and alpha4
    np.testing.assert_array_equal(coordinates.at, [n_x + 1, n_x + 2 + 3])
    w = coordinates.to_log_noise(vector)
    np.testing.assert_allclose(
        np.exp(w[coordinates.at]),
        [obj.reconstruction_kernel.noise, obj.dynamics_kernel.noise],
        rtol=1e-12,
    )
    np.testing.assert_allclose(coordinates.to_offset(w), vector, rtol=1e-12, atol=1e-12)
    value, grad = coordinates(w)
    assert value == pytest.approx(obj(vector)[0], rel=1e-13)
    h = 1e-6
    for i in coordinates.at:
        step = np.zeros_like(w)
        step[i] = h
        numeric = (coordinates(w + step)[0] - coordinates(w - step)[0]) / (2 * h)
        assert grad[i] == pytest.approx(numeric, rel=1e-6)
    np.testing.assert_allclose(coordinates.offset_gradient(w, grad), obj(vector)[1], rtol=1e-9)


def test_the_bounded_optimizer_respects_the_floor_and_fits_at_least_as_well():
    poses = _toy_poses(60)
    fits = {
        opt: GPDM(reduction="pca", n_outer=6, n_inner=10, optimizer=opt).fit(poses)
        for opt in ("L-BFGS-B", "L-BFGS-B-bounded")
    }
    bounded = fits["L-BFGS-B-bounded"]
    assert bounded.optimizer_ == "L-BFGS-B-bounded"
    for kernel in (bounded.reconstruction_kernel_, bounded.dynamics_kernel_):
        assert kernel.noise >= kernel.noise_floor * (1 + 1e-6) * (1 - 1e-12)
    history = bounded.objective_history_
    assert np.all(np.diff(history) <= 1e-9 * np.abs(history[1:]))
    assert history[-1] <= fits["L-BFGS-B"].objective_history_[-1] + 1e-9 * abs(history[-1])


def test_restarts_keep_the_lowest_of_the_fits_from_each_perturbed_start():
    poses = _toy_poses(60)
    params = {"reduction": "pca", "n_outer": 4, "n_inner": 5, "seed": 3, "threads": 1}
    seen = []
    model = GPDM(**params, n_restarts=2, callback=seen.append).fit(poses)
    # The starts, rebuilt outside the estimator: the initial latent, then two perturbed
    # copies of it from one generator seeded by ``seed``.
    initial = GPDM(**params).initial_latent([poses])
    rng = np.random.default_rng(3)
    scale = 0.1 * initial.std(axis=0)
    starts = [initial] + [initial + scale * rng.standard_normal(initial.shape) for _ in range(2)]
    alone = [GPDM(**params).fit(poses, initial_latent=start) for start in starts]
    finals = [fit.objective_history_[-1] for fit in alone]
    np.testing.assert_allclose(model.fit_record_.start_objectives, finals, rtol=1e-12)
    assert len(set(finals)) == 3  # the perturbations lead to different optima
    best = alone[int(np.argmin(finals))]
    np.testing.assert_array_equal(model.latent_, best.latent_)
    np.testing.assert_array_equal(model.objective_history_, best.objective_history_)
    assert model.objective() == pytest.approx(min(finals), rel=1e-9)
    assert model.n_evaluations_ == sum(fit.n_evaluations_ for fit in alone)
    assert [p.iteration for p in seen] == list(range(1, 13))
    assert {p.n_iterations for p in seen} == {12}
    # No restarts: one start, the same fit as before restarts existed.
    plain = GPDM(**params).fit(poses)
    assert plain.fit_record_.start_objectives == (plain.objective_history_[-1],)
    np.testing.assert_array_equal(plain.latent_, alone[0].latent_)


@pytest.mark.parametrize("bad", [-1, 1.5, "2", True])
def test_a_bad_restart_count_is_refused(bad):
    with pytest.raises(ValueError, match="n_restarts"):
        GPDM(reduction="pca", n_restarts=bad).fit(_toy_poses(30))
