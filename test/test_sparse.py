"""The sparse GPDM (nao_gpdm.sparse): gradients, the exact limit, memory, fits, files,
options, and the predictor over a sparse posterior."""

from __future__ import annotations

import json
import tracemalloc
from argparse import ArgumentParser

import numpy as np
import pytest

from nao_gpdm.baselines import LastPoseBaseline, evaluate_onestep
from nao_gpdm.exceptions import ParameterError
from nao_gpdm.gpdm import GPDM, GPDMObjective
from nao_gpdm.joints import DEFAULT_JOINT_NAMES
from nao_gpdm.latent_kernels import DynamicsKernel, ReconstructionKernel
from nao_gpdm.model_io import load_model, read_header, save_model
from nao_gpdm.posterior import GPDMPosterior, InferenceTarget, dynamics_pairs
from nao_gpdm.sparse import (
    SparseGPDMObjective,
    inducing_for,
    select_inducing,
    select_inducing_greedy,
)
from nao_gpdm.synth import synthesize
from nao_gpdm.training import TrainingConfig, TrainingConfigError

LENGTHS = [22, 18]


def _problem(order: int, seed: int = 0):
    """A random state of a two-sequence problem with kernels away from their defaults."""
    rng = np.random.default_rng(seed)
    n, n_joints, d = sum(LENGTHS), 5, 3
    latent = np.cumsum(rng.normal(size=(n, d)) * 0.3, axis=0)
    poses = rng.normal(size=(n, n_joints))
    weights = rng.uniform(0.5, 2.0, n_joints)

    def make(cls, **sparse):
        objective = cls(
            poses,
            LENGTHS,
            d,
            ReconstructionKernel(beta2=0.5, beta3=0.1),
            DynamicsKernel(alpha1=0.8, alpha2=0.6, alpha3=0.2, alpha4=0.05),
            n_joints / d,
            1e3,
            order,
            **sparse,
        )
        objective.weights = weights
        return objective

    return latent, make


@pytest.mark.parametrize("order", [1, 2])
def test_sparse_equals_exact_when_the_inducing_points_are_the_training_points(order):
    latent, make = _problem(order)
    exact = make(GPDMObjective)
    n_pairs = len(exact.out_index)
    sparse = make(
        SparseGPDMObjective,
        reconstruction_inducing=np.arange(len(latent)),
        dynamics_inducing=np.arange(n_pairs),
        jitter=0.0,
    )
    vector = exact.pack(latent)
    value, grad = exact(vector)
    sparse_value, sparse_grad = sparse(vector)
    assert abs(sparse_value - value) <= 1e-8 * abs(value)
    np.testing.assert_allclose(sparse_grad, grad, rtol=0, atol=1e-8 * np.max(np.abs(grad)))
    np.testing.assert_allclose(
        sparse.optimal_weights(latent), exact.optimal_weights(latent), rtol=1e-8
    )


@pytest.mark.parametrize(("order", "jitter"), [(1, 1e-6), (2, 1e-6), (1, 0.05)])
def test_the_sparse_gradient_matches_finite_differences(order, jitter):
    """Latent (including the frames the inducing inputs are tied to) and every free log
    hyper-parameter of both kernels; with the default jitter and with one large enough
    for its own share of the gradient to show."""
    latent, make = _problem(order, seed=1)
    rec_index, dyn_index = inducing_for(latent, LENGTHS, order, 8)
    sparse = make(
        SparseGPDMObjective,
        reconstruction_inducing=rec_index,
        dynamics_inducing=dyn_index,
        jitter=jitter,
    )
    vector = sparse.pack(latent)
    _, grad = sparse(vector)
    eps = 1e-6
    numeric = np.array(
        [
            (sparse(vector + eps * e)[0] - sparse(vector - eps * e)[0]) / (2 * eps)
            for e in np.eye(len(vector))
        ]
    )
    np.testing.assert_allclose(grad, numeric, rtol=1e-5, atol=1e-5 * np.max(np.abs(grad)))
    # the tied frames do get the inducing inputs' share
    assert np.all(grad[: latent.size].reshape(latent.shape)[rec_index] != 0.0)


def test_the_sparse_objective_bounds_the_exact_one_from_above():
    """The variational bound: at any state, L_sparse >= L_exact (Titsias 2009)."""
    for seed in range(3):
        latent, make = _problem(1, seed=seed)
        exact = make(GPDMObjective)
        rec_index, dyn_index = inducing_for(latent, LENGTHS, 1, 10)
        sparse = make(
            SparseGPDMObjective, reconstruction_inducing=rec_index, dynamics_inducing=dyn_index
        )
        vector = exact.pack(latent)
        assert sparse(vector)[0] > exact(vector)[0]


def test_the_sparse_objective_allocates_no_n_by_n_matrix():
    n, m = 3000, 50
    rng = np.random.default_rng(0)
    t = np.linspace(0, 30 * np.pi, n)
    latent = np.c_[np.sin(t), np.cos(t), 0.1 * t / t[-1]] + 0.01 * rng.normal(size=(n, 3))
    poses = np.c_[np.sin(t), np.cos(2 * t), np.sin(3 * t)] + 0.01 * rng.normal(size=(n, 3))
    rec_index, dyn_index = inducing_for(latent, [n], 1, m)
    objective = SparseGPDMObjective(
        poses,
        [n],
        3,
        ReconstructionKernel(),
        DynamicsKernel(),
        1.0,
        1e3,
        reconstruction_inducing=rec_index,
        dynamics_inducing=dyn_index,
    )
    vector = objective.pack(latent)
    tracemalloc.start()
    try:
        objective.weights = objective.optimal_weights(latent)
        value, grad = objective(vector)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert np.isfinite(value) and np.all(np.isfinite(grad))
    # one N x N float64 matrix is 72 MB; an exact evaluation holds at least two
    assert peak < 0.1 * n * n * 8, peak


def test_select_inducing_spreads_over_the_points_and_takes_all_when_asked():
    t = np.linspace(0, 8 * np.pi, 400)  # four loops: evenly spaced frames could alias
    points = np.c_[np.cos(t), np.sin(t)]
    index = select_inducing(points, 16)
    assert len(np.unique(index)) == 16
    angles = np.sort(np.mod(t[index], 2 * np.pi))
    assert np.max(np.diff(np.r_[angles, angles[0] + 2 * np.pi])) < 2 * np.pi / 8
    np.testing.assert_array_equal(select_inducing(points, 500), np.arange(400))


def _greedy_reference(kernel, points, n_inducing):
    """Greedy conditional variance by its definition: explicit Q = K_XZ K_ZZ^-1 K_ZX."""
    chosen: list[int] = []
    prior = kernel.diag(points) - kernel.noise
    for _ in range(n_inducing):
        residual = prior.copy()
        if chosen:
            Z = points[chosen]
            Kzx = kernel.cross(Z, points)
            residual -= np.einsum("ij,ij->j", Kzx, np.linalg.solve(kernel.cross(Z, Z), Kzx))
        residual[chosen] = -np.inf
        chosen.append(int(np.argmax(residual)))
    return np.sort(chosen)


@pytest.mark.parametrize(
    "kernel",
    [
        ReconstructionKernel(beta2=0.5, beta3=0.1),
        DynamicsKernel(alpha1=0.8, alpha2=0.6, alpha3=0.2, alpha4=0.05),
    ],
)
def test_select_inducing_greedy_takes_the_largest_conditional_variance_each_time(kernel):
    points = np.random.default_rng(4).normal(size=(60, 3))
    index = select_inducing_greedy(kernel, points, 12)
    np.testing.assert_array_equal(index, _greedy_reference(kernel, points, 12))
    np.testing.assert_array_equal(select_inducing_greedy(kernel, points, 60), np.arange(60))


def test_select_inducing_greedy_stops_at_the_kernels_rank():
    """Every point three times: a copy's conditional variance is 0, so 20 of 40 asked."""
    distinct = np.random.default_rng(5).normal(size=(20, 3))
    points = np.repeat(distinct, 3, axis=0)
    kernel = DynamicsKernel(alpha1=0.8, alpha2=0.6, alpha3=0.2, alpha4=0.05)
    index = select_inducing_greedy(kernel, points, 40)
    assert len(index) == 20
    np.testing.assert_array_equal(np.unique(index // 3), np.arange(20))


def test_choose_inducing_never_loosens_the_bound_and_tightens_the_dynamics_term(walk):
    """At one fitted state of the walk (an exact fit's): each GP's part of L with the
    frames :meth:`SparseGPDMObjective.choose_inducing` keeps is at most the part with
    the farthest-point frames it started from (a proposal is taken only where it is
    lower), still above the exact term (the bound), and for the dynamics GP, whose
    noise at its floor makes the trace term dominate, the greedy proposal is taken."""
    train, _ = walk
    exact_model = GPDM(reduction="pca", n_outer=4, n_inner=10).fit(train)
    exact, vector = exact_model.fitted_objective()
    latent = exact.unpack(vector)
    lengths = exact_model.posterior_.sequence_lengths
    rec_index, dyn_index = inducing_for(latent, lengths, 1, 30)

    def sparse(reselect):
        objective = SparseGPDMObjective(
            exact.poses,
            lengths,
            3,
            exact.reconstruction_kernel,
            exact.dynamics_kernel,
            exact.dynamics_weight,
            exact.kappa,
            reconstruction_inducing=rec_index,
            dynamics_inducing=dyn_index,
            reselect_inducing=reselect,
        )
        objective.begin_iteration(latent)  # re-chooses if reselect
        objective.weights = objective.optimal_weights(latent)
        return objective

    kept, chosen = sparse(False), sparse(True)
    np.testing.assert_array_equal(kept.reconstruction_inducing, rec_index)
    np.testing.assert_array_equal(kept.dynamics_inducing, dyn_index)
    assert chosen.n_inducing == (30, 30)
    np.testing.assert_array_equal(
        chosen.dynamics_inducing,
        select_inducing_greedy(exact.dynamics_kernel, latent[chosen.in_index[:, 0]], 30),
    )
    for part, frames in (
        ("_reconstruction_part", "reconstruction_inducing"),
        ("_dynamics_part", "dynamics_inducing"),
    ):
        before = getattr(kept, part)(latent, getattr(kept, frames))
        after = getattr(chosen, part)(latent, getattr(chosen, frames))
        assert after <= before, (part, after, before)
    exact_dynamics = exact._dynamics_term(latent)[0]
    after = chosen._dynamics_part(latent, chosen.dynamics_inducing)
    before = kept._dynamics_part(latent, kept.dynamics_inducing)
    assert exact_dynamics < after < before - 100.0, (exact_dynamics, after, before)
    # the parts are the objective's own terms (the reconstruction's at W's closed form)
    assert chosen._dynamics_term(latent)[0] == pytest.approx(after, rel=1e-10)
    frames = chosen.reconstruction_inducing
    chosen.weights = chosen._reconstruction_weights(latent, frames)[0]
    assert chosen._reconstruction_term(latent)[0] + chosen.weight_terms() == pytest.approx(
        chosen._reconstruction_part(latent, frames), rel=1e-10
    )


def _posterior(latent, poses, lengths, order, **sparse):
    rng = np.random.default_rng(3)
    return GPDMPosterior.from_fit(
        latent=latent,
        centred_poses=poses - poses.mean(axis=0),
        mean=poses.mean(axis=0),
        weights=rng.uniform(0.5, 2.0, poses.shape[1]),
        sequence_lengths=lengths,
        reconstruction_kernel=ReconstructionKernel(beta2=0.5, beta3=0.1),
        dynamics_kernel=DynamicsKernel(alpha1=0.8, alpha2=0.6, alpha3=0.2, alpha4=0.05),
        noise_floor=1e-6,
        dynamics_order=order,
        **sparse,
    )


def test_the_sparse_posterior_equals_the_exact_one_at_z_equals_x():
    latent, _ = _problem(1)
    poses = np.random.default_rng(2).normal(size=(len(latent), 5))
    exact = _posterior(latent, poses, LENGTHS, 1)
    n_pairs = len(dynamics_pairs(LENGTHS, 1)[1])
    sparse = _posterior(
        latent,
        poses,
        LENGTHS,
        1,
        reconstruction_inducing=np.arange(len(latent)),
        dynamics_inducing=np.arange(n_pairs),
        inducing_jitter=0.0,
    )
    assert (exact.approximation, sparse.approximation) == ("exact", "sparse")
    assert sparse.reconstruction_cholesky is None and sparse.dynamics_alpha is None
    x = latent[::7] + 0.1
    for a, b in zip(sparse.predict_next_latent(x), exact.predict_next_latent(x)):
        np.testing.assert_allclose(a, b, rtol=1e-8, atol=1e-10)
    for a, b in zip(sparse.latent_to_pose(x), exact.latent_to_pose(x)):
        np.testing.assert_allclose(a, b, rtol=1e-8, atol=1e-10)
    pose = poses[5] + 0.05
    prior = exact.dynamics_prior(latent[4])
    f_sparse = sparse.inference_objective(sparse.target(pose), prior)
    f_exact = exact.inference_objective(exact.target(pose), prior)
    for point in (latent[5], latent[5] + 0.2):
        (v_s, g_s), (v_e, g_e) = f_sparse(point), f_exact(point)
        assert abs(v_s - v_e) <= 1e-8 * abs(v_e)
        np.testing.assert_allclose(g_s, g_e, rtol=1e-7, atol=1e-9)
    with pytest.raises(ValueError, match="both GPs"):
        _posterior(latent, poses, LENGTHS, 1, reconstruction_inducing=np.arange(5))
    with pytest.raises(ValueError, match="distinct"):
        _posterior(
            latent,
            poses,
            LENGTHS,
            1,
            reconstruction_inducing=np.array([1, 1]),
            dynamics_inducing=np.arange(3),
        )


def test_the_sparse_inference_gradient_matches_finite_differences():
    latent, _ = _problem(2)
    poses = np.random.default_rng(4).normal(size=(len(latent), 5))
    rec_index, dyn_index = inducing_for(latent, LENGTHS, 2, 9)
    posterior = _posterior(
        latent, poses, LENGTHS, 2, reconstruction_inducing=rec_index, dynamics_inducing=dyn_index
    )
    prior = posterior.dynamics_prior(posterior.dynamics_state(latent[3:5]))
    f = posterior.inference_objective(posterior.target(poses[6] + 0.1), prior)
    x = latent[6] + 0.05
    _, grad = f(x)
    eps = 1e-6
    numeric = [(f(x + eps * e)[0] - f(x - eps * e)[0]) / (2 * eps) for e in np.eye(3)]
    np.testing.assert_allclose(grad, numeric, rtol=1e-6, atol=1e-7)


# -- fits ---------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def walk():
    """Two training sequences of the synthetic walk and held-out frames."""
    poses = synthesize("walk_forward", n_frames=700, seed=0).select(DEFAULT_JOINT_NAMES)
    return [poses[:250], poses[250:500]], poses[500:]


@pytest.fixture(scope="module")
def sparse_model(walk):
    train, _ = walk
    return GPDM(
        reduction="pca", n_outer=6, n_inner=10, approximation="sparse", inducing_points=40
    ).fit(train, DEFAULT_JOINT_NAMES)


def _onestep_reference(model: GPDM, poses: np.ndarray) -> np.ndarray:
    """Row t predicts frame t+1 as the predictor does (observed pose plus the restored
    change), each latent by the posterior's scipy reference, without the filter."""
    posterior = model.posterior_
    out = np.empty_like(poses)
    previous = None
    for t, pose in enumerate(poses):
        prior = None if previous is None else posterior.dynamics_prior(previous)
        latent = posterior.reference_infer(posterior.target(pose), prior)
        following, _ = posterior.predict_next_latent(latent[None])
        restored, _ = posterior.latent_to_pose(np.vstack([latent, following]))
        out[t] = pose + restored[1] - restored[0]
        previous = latent
    return out


def test_a_sparse_fit_predicts_one_step_better_than_the_last_pose(walk, sparse_model):
    train, test = walk
    assert sparse_model.posterior_.approximation == "sparse"
    assert len(sparse_model.posterior_.reconstruction_inducing) == 40
    obj, vector = sparse_model.fitted_objective()
    assert isinstance(obj, SparseGPDMObjective)
    assert obj(vector)[0] == pytest.approx(sparse_model.objective_history_[-1], rel=1e-12)
    assert sparse_model.objective() == obj(vector)[0]
    model_rmse = evaluate_onestep(lambda p: _onestep_reference(sparse_model, p), test[:120])
    last_pose = evaluate_onestep(LastPoseBaseline().fit(train).predict_next, test[:120])
    assert model_rmse < 0.8 * last_pose, (model_rmse, last_pose)


def test_gpdm_checks_the_sparse_parameters(walk):
    train, _ = walk
    with pytest.raises(ParameterError) as info:
        GPDM(approximation="fitc").fit(train)
    assert info.value.field == "approximation"
    with pytest.raises(ParameterError) as info:
        GPDM(approximation="sparse", inducing_points=0).fit(train)
    assert info.value.field == "inducing_points"


def test_a_sparse_model_file_round_trips(sparse_model, tmp_path):
    path = save_model(sparse_model, tmp_path / "sparse.npz")
    header = read_header(path)
    assert header["approximation"] == "sparse"
    assert header["params"]["approximation"] == "sparse"
    assert header["params"]["inducing_points"] == 40
    loaded = load_model(path)
    posterior, original = loaded.posterior_, sparse_model.posterior_
    assert posterior.approximation == "sparse"
    for name in ("reconstruction_inducing", "dynamics_inducing"):
        np.testing.assert_array_equal(getattr(posterior, name), getattr(original, name))
    assert (loaded.approximation, loaded.inducing_points) == ("sparse", 40)
    x = original.latent[::50]
    for a, b in zip(loaded.predict_next_latent(x), sparse_model.predict_next_latent(x)):
        np.testing.assert_array_equal(a, b)
    for a, b in zip(
        loaded.latent_to_pose(x, return_var=True), sparse_model.latent_to_pose(x, return_var=True)
    ):
        np.testing.assert_array_equal(a, b)
    assert loaded.objective() == sparse_model.objective()
    with np.load(path, allow_pickle=False) as archive:
        members = {name: archive[name] for name in archive.files}
    del members["dynamics_inducing"]
    header = json.loads(members["header"].tobytes().decode("utf-8"))
    del header["arrays"]["dynamics_inducing"]
    members["header"] = np.frombuffer(json.dumps(header).encode("utf-8"), dtype=np.uint8)
    members["header_sha256"] = np.frombuffer(
        __import__("hashlib").sha256(members["header"].tobytes()).hexdigest().encode(),
        dtype=np.uint8,
    )
    np.savez(tmp_path / "cut.npz", **members)
    from nao_gpdm.exceptions import ModelFileError

    with pytest.raises(ModelFileError, match="inducing frames"):
        load_model(tmp_path / "cut.npz")


def test_an_exact_model_file_without_the_sparse_keys_loads_as_exact(walk, tmp_path):
    train, _ = walk
    model = GPDM(reduction="pca", n_outer=1, n_inner=3).fit(train[0][:60])
    path = save_model(model, tmp_path / "exact.npz")
    with np.load(path, allow_pickle=False) as archive:
        members = {name: archive[name] for name in archive.files}
    header = json.loads(members["header"].tobytes().decode("utf-8"))
    assert header["approximation"] == "exact"
    for key in ("approximation", "inducing_jitter"):
        del header[key]
    for key in ("approximation", "inducing_points"):
        del header["params"][key]
    members["header"] = np.frombuffer(json.dumps(header).encode("utf-8"), dtype=np.uint8)
    members["header_sha256"] = np.frombuffer(
        __import__("hashlib").sha256(members["header"].tobytes()).hexdigest().encode(),
        dtype=np.uint8,
    )
    np.savez(tmp_path / "old.npz", **members)
    old = load_model(tmp_path / "old.npz")
    assert old.approximation == "exact" and old.posterior_.approximation == "exact"
    x = model.latent_[::9]
    np.testing.assert_array_equal(old.latent_to_pose(x), model.latent_to_pose(x))


# -- options ------------------------------------------------------------------------------------


def test_the_training_config_checks_and_records_the_approximation():
    config = TrainingConfig(approximation="sparse", inducing_points=64)
    model = config.make_model()
    assert (model.approximation, model.inducing_points) == ("sparse", 64)
    assert config.to_dict()["approximation"] == "sparse"
    assert TrainingConfig(**config.to_dict()) == config
    assert (TrainingConfig().approximation, TrainingConfig().inducing_points) == ("exact", 100)
    for field, value in (
        ("approximation", "fitc"),
        ("inducing_points", 0),
        ("inducing_points", 2.5),
    ):
        with pytest.raises(TrainingConfigError) as info:
            TrainingConfig(**{field: value})
        assert info.value.field == field


def test_the_command_line_sets_the_approximation():
    from nao_gpdm.commands.fit import add_model_arguments, config_from_args

    parser = ArgumentParser()
    add_model_arguments(parser)

    def config(*argv: str) -> TrainingConfig:
        return config_from_args(parser.parse_args(list(argv)))

    assert config().approximation == "exact"
    chosen = config("--approximation", "sparse", "--inducing-points", "50")
    assert (chosen.approximation, chosen.inducing_points) == ("sparse", 50)
    with pytest.raises(ParameterError) as info:
        config("--inducing-points", "0")
    assert info.value.field == "--inducing-points"
    with pytest.raises(SystemExit):
        parser.parse_args(["--approximation", "fitc"])


# -- the predictor over a sparse posterior ------------------------------------------------------


def _dtc(kernel, inducing, inputs, targets, jitter):
    """The DTC predictive equations (Titsias 2009, eq. 6) with explicit inverses: mean
    and variance functions of a point, written from the formulas (no code under test)."""
    Kuu = kernel.cross(inducing, inducing)
    Kuu += jitter * max(float(np.mean(Kuu.diagonal())), kernel.noise_floor) * np.eye(len(Kuu))
    Kuf = kernel.cross(inducing, inputs)
    sigma = Kuu + Kuf @ Kuf.T / kernel.noise
    weights = np.linalg.solve(sigma, Kuf @ targets) / kernel.noise
    explained = np.linalg.inv(Kuu) - np.linalg.inv(sigma)

    def predict(x):
        k = kernel.cross(inducing, x[None])[:, 0]
        return k @ weights, float(kernel.diag(x[None])[0] - k @ explained @ k)

    return predict


def test_the_fast_posterior_of_a_sparse_model_is_the_dtc_posterior(walk, sparse_model):
    """Every quantity the Newton filter computes for a sparse posterior: the restored pose
    and its variance, the inference objective with its gradient and Hessian, the next
    latent and its variance, against the explicit DTC formulas and finite differences."""
    _, test = walk
    posterior = sparse_model.posterior_
    fast = sparse_model.latent_filter().fast_
    assert fast.basis.shape == (40, 3) and fast.n_in == len(posterior.dynamics_inducing)
    rec, dyn = posterior.reconstruction_kernel, posterior.dynamics_kernel
    jitter = posterior.inducing_jitter
    pose_of = _dtc(rec, fast.basis, posterior.latent, posterior.centred_poses, jitter)
    next_of = _dtc(
        dyn,
        posterior.dynamics_sparse.inducing,
        posterior.dynamics_inputs,
        posterior.dynamics_outputs,
        jitter,
    )
    rng = np.random.default_rng(5)
    target = InferenceTarget(test[7], np.ones(test.shape[1], bool), fast.mean, fast.w2)
    prior = (posterior.latent[30] + 0.02, 0.01)
    for x in posterior.latent[rng.integers(0, len(posterior.latent), 5)] + 0.05:
        mean, s = pose_of(x)
        k = fast.rec_kernel_rows(x[None])
        np.testing.assert_allclose(fast.poses_of(k)[0], posterior.mean + mean, atol=1e-9)
        assert fast.latent_variance(k[0]) == pytest.approx(s, rel=1e-7)

        def f(point):
            return fast.objective(point, target, prior, order=0)[0]

        resid = target.centred - mean
        direct = 0.5 * np.sum(fast.w2 * resid**2) / s + 0.5 * len(resid) * np.log(s)
        direct += 0.5 * np.sum((x - prior[0]) ** 2) / prior[1]
        value, grad, hess = fast.objective(x, target, prior, order=2)
        assert value == pytest.approx(direct, rel=1e-9)
        eps = 1e-5 * fast.rec_lengthscale
        steps = np.eye(3) * eps
        numeric = [(f(x + e) - f(x - e)) / (2 * eps) for e in steps]
        np.testing.assert_allclose(grad, numeric, rtol=1e-5, atol=1e-6 * np.abs(numeric).max())
        grad_at = [np.array(fast.objective(x + e, target, prior, order=1)[1]) for e in steps]
        numeric_h = (np.array(grad_at) - np.array(grad)[None]) / eps
        # the Hessian only steers Newton: its leading directions (hess_rank of them)
        scale = np.abs(numeric_h).max()
        np.testing.assert_allclose(hess, numeric_h, rtol=0.05, atol=0.05 * scale)
        state = posterior.dynamics_state(np.vstack([x - 0.01, x]))
        next_mean, next_var = next_of(state)
        got_mean, got_var = fast.dynamics(state)
        # The dynamics GP's Sigma is ill-conditioned (its noise is ~1e-5): the explicit
        # inverses keep ~4 digits of the mean; the variance, k(x, x) - k^T A k ~1e-5 of
        # k(x, x), is held to 1e-8 of k(x, x). The posterior's own triangular solves
        # (SparseGP.predict) agree with the filter to round-off.
        prior_var = float(dyn.diag(state[None])[0])
        np.testing.assert_allclose(got_mean, next_mean, atol=1e-4 * np.abs(next_mean).max())
        assert got_var == pytest.approx(max(next_var, posterior.noise_floor), abs=1e-8 * prior_var)
        ref_mean, ref_var = posterior.predict_next_latent(state[None])
        np.testing.assert_allclose(got_mean, ref_mean[0], rtol=1e-9, atol=1e-12)
        assert got_var == pytest.approx(float(ref_var[0]), abs=1e-10 * prior_var)


def test_the_latent_filter_solves_a_sparse_posterior_by_newton(walk, sparse_model):
    _, test = walk
    poses = test[:40]
    latent_filter = sparse_model.latent_filter(horizon=10)
    assert latent_filter.solver == "newton" and latent_filter.fast_ is not None
    newton = sparse_model.predict_horizons(poses, [1, 10])
    scipy = sparse_model.predict_horizons(poses, [1, 10], solver="scipy")
    for k in (1, 10):
        assert np.all(np.isfinite(newton[k]))
        np.testing.assert_allclose(newton[k], scipy[k], atol=1e-5)
    np.testing.assert_allclose(newton[1], _onestep_reference(sparse_model, poses), atol=1e-5)
    steps = [latent_filter.step(pose) for pose in poses]
    assert latent_filter.fallbacks_ == 0 and steps[-1].horizon.shape == (10, poses.shape[1])
    path = sparse_model.rollout(sparse_model.latent_[0], 20)
    assert path.shape == (21, 3) and np.all(np.isfinite(path))
    mean, _ = sparse_model.predict_next_latent(path[0])
    np.testing.assert_allclose(path[1], mean, atol=1e-12)
    generated, restored = latent_filter.generate(path[0], 20)
    reference, _ = sparse_model.posterior_.latent_to_pose(generated)
    np.testing.assert_allclose(restored, reference, atol=1e-9)
    assert sparse_model.transform(poses[:5]).shape == (5, 3)


def test_the_scale_benchmark_prints_its_keys(monkeypatch):
    """``benchmarks/scale.py --quick``: the JSON's shape, not its numbers."""
    import importlib
    from pathlib import Path

    monkeypatch.syspath_prepend(str(Path(__file__).resolve().parents[1] / "benchmarks"))
    scale = importlib.import_module("scale")
    report = scale.main(["--quick", "--outer", "1", "--inner", "3", "--test-frames", "30"])
    assert [(r["frames"], r["approximation"]) for r in report["runs"]] == [
        (500, "exact"),
        (500, "sparse"),
        (1000, "exact"),
        (1000, "sparse"),
    ]
    for run in report["runs"]:
        for key in ("wall_s", "peak_mb", "onestep_rmse", "tenstep_rmse"):
            assert np.isfinite(run[key]) and run[key] > 0, key
    assert report["runs"][1]["tenstep_rmse_rel_diff"] is not None
    for key in ("cost_exponent_exact", "cost_exponent_sparse"):
        assert np.isfinite(report[key])
    json.dumps(report)
