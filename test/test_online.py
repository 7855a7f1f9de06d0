"""The fast online filter (nao_gpdm/online.py) against independent references.

References written here, not taken from the code under test: the inference
objective of METHOD.md §3 with explicit kernel matrices and ``np.linalg.solve``,
minimised by scipy from many starts (the global MAP); the GPDM's own prediction
methods; an extended-precision (long double) Cholesky for sigma_X^2; finite
differences for derivatives.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import cho_factor, cho_solve
from scipy.optimize import minimize

import nao_gpdm.online.filter as filter_module
from nao_gpdm.gpdm import GPDM
from nao_gpdm.joints import DEFAULT_JOINT_NAMES
from nao_gpdm.online import FastPosterior, FilterStep, LatentFilter
from nao_gpdm.posterior import InferenceTarget
from nao_gpdm.synth import synthesize

N_TRAIN = 400


@pytest.fixture(scope="module")
def walk():
    """B-GPDM on 400 frames of the synthetic walk (I=4); frames 400-699 held out."""
    poses = synthesize("walk_forward", 700, 100.0, seed=0).select(DEFAULT_JOINT_NAMES)
    model = GPDM(n_outer=4, n_inner=10).fit(poses[:N_TRAIN], DEFAULT_JOINT_NAMES)
    return model, poses[N_TRAIN:]


@pytest.fixture(scope="module")
def filtered(walk):
    """The fast filter run over the held-out frames: its steps and latents."""
    model, test = walk
    filt = LatentFilter(model)
    steps = [filt.step(pose) for pose in test]
    assert filt.fallbacks_ == 0
    return steps


class DirectObjective:
    """METHOD.md §3's inference objective with explicit kernels (no code under test).

    f(x) = sum_obs w_m^2 (y_m - y_m(x))^2 / (2 s) + n_obs / 2 ln s [+ |x - mu|^2 / (2 v)],
    s = k(x, x) - k^T K^-1 k, with its gradient (for scipy) by the chain rule.
    """

    def __init__(self, model: GPDM):
        rec, dyn = model.reconstruction_kernel_, model.dynamics_kernel_
        self.X = model.latent_
        self.var, self.ls, self.noise = rec.variance, rec.lengthscale, rec.noise
        K = self.rbf(self.X, self.X) + self.noise * np.eye(len(self.X))
        self.K_factor = cho_factor(K)
        self.K_inv_Y = cho_solve(self.K_factor, model.centred_poses_)
        self.mean, self.w2 = model.mean_, model.weights_**2
        X_in, X_out = model.latent_[:-1], model.latent_[1:]
        self.dyn = dyn
        self.X_in = X_in
        self.K_x = (
            self.rbf(X_in, X_in, dyn.variance, dyn.lengthscale)
            + dyn.linear * X_in @ X_in.T
            + dyn.noise * np.eye(len(X_in))
        )
        self.K_x_inv_out = np.linalg.solve(self.K_x, X_out)
        self.step_variance = np.mean((X_out - X_in) ** 2)

    def rbf(self, a, b, var=None, ls=None):
        var = self.var if var is None else var
        ls = self.ls if ls is None else ls
        return var * np.exp(-((a[:, None, :] - b[None]) ** 2).sum(-1) / (2 * ls**2))

    def prior(self, previous: np.ndarray) -> tuple[np.ndarray, float]:
        """Dynamics mean and sigma_X^2 + mean squared training step (GPDM.infer_latent)."""
        dyn = self.dyn
        k = self.rbf(self.X_in, previous[None], dyn.variance, dyn.lengthscale)[:, 0]
        k += dyn.linear * self.X_in @ previous
        var = dyn.variance + dyn.linear * previous @ previous + dyn.noise
        var -= k @ np.linalg.solve(self.K_x, k)
        return k @ self.K_x_inv_out, var + self.step_variance

    def value_and_grad(self, x, pose, observed=None, prior=None):
        observed = np.isfinite(pose) if observed is None else observed
        n = observed.sum()
        diff = self.X - x
        k = self.var * np.exp(-(diff**2).sum(1) / (2 * self.ls**2))
        J = diff * (k / self.ls**2)[:, None]  # dk/dx
        mu = self.mean + k @ self.K_inv_Y
        K_inv_k = cho_solve(self.K_factor, k)
        s = self.var + self.noise - k @ K_inv_k
        wr = np.where(observed, self.w2 * (pose - mu), 0.0)
        q = np.sum(np.where(observed, pose - mu, 0.0) * wr)
        value = q / (2 * s) + 0.5 * n * np.log(s)
        ds = -2.0 * J.T @ K_inv_k
        grad = -(J.T @ (self.K_inv_Y @ wr)) / s + (0.5 * n / s - 0.5 * q / s**2) * ds
        if prior is not None:
            value += np.sum((x - prior[0]) ** 2) / (2 * prior[1])
            grad = grad + (x - prior[0]) / prior[1]
        return value, grad

    def __call__(self, x, pose, observed=None, prior=None):
        return self.value_and_grad(np.asarray(x, float), pose, observed, prior)[0]

    def global_map(self, pose, observed=None, prior=None, n_starts=12):
        """scipy's best optimum from training latents spread over the trajectory
        (and the prior mean), tightly converged."""
        index = np.linspace(0, len(self.X) - 1, n_starts).astype(int)
        starts = list(self.X[index])
        if prior is not None:
            starts.append(prior[0])
        best = None
        for start in starts:
            result = minimize(
                self.value_and_grad,
                start,
                args=(pose, observed, prior),
                jac=True,
                method="L-BFGS-B",
                options={"ftol": 1e-15, "gtol": 1e-9, "maxiter": 500},
            )
            if best is None or result.fun < best.fun:
                best = result
        return best.x, best.fun


@pytest.fixture(scope="module")
def direct(walk):
    return DirectObjective(walk[0])


FRAMES = (3, 57, 140, 222)


@pytest.mark.parametrize("with_prior", [False, True])
def test_infer_is_the_global_map_and_no_worse_than_the_reference(
    walk, filtered, direct, with_prior
):
    model, test = walk
    filt = LatentFilter(model)
    for t in FRAMES:
        previous = filtered[t - 1].latent if with_prior else None
        prior = direct.prior(previous) if with_prior else None
        fast = filt.infer(test[t], previous)
        x_map, f_map = direct.global_map(test[t], prior=prior)
        f_fast = direct(fast, test[t], prior=prior)
        np.testing.assert_allclose(fast, x_map, atol=1e-6)
        assert f_fast <= f_map + 1e-9 * abs(f_map)
        reference = model.infer_latent(test[t], previous)
        assert f_fast <= direct(reference, test[t], prior=prior) + 1e-9 * abs(f_map)
        np.testing.assert_allclose(fast, reference, atol=1e-4)
    assert filt.fallbacks_ == 0


@pytest.mark.parametrize("with_prior", [False, True])
def test_masked_joints_drop_out_of_the_likelihood(walk, filtered, direct, with_prior):
    model, test = walk
    filt = LatentFilter(model)
    rng = np.random.default_rng(7)
    for t, n_missing in zip(FRAMES, (1, 5, 8, 11)):  # 11 missing leaves the minimum, 12
        pose = test[t].copy()
        pose[rng.choice(pose.size, n_missing, replace=False)] = np.nan
        previous = filtered[t - 1].latent if with_prior else None
        prior = direct.prior(previous) if with_prior else None
        fast = filt.infer(pose, previous)
        x_map, f_map = direct.global_map(pose, prior=prior)
        np.testing.assert_allclose(fast, x_map, atol=1e-6)
        assert direct(fast, pose, prior=prior) <= f_map + 1e-9 * abs(f_map)
        # an explicit mask means the same as NaN
        observed = np.isfinite(pose)
        np.testing.assert_allclose(
            filt.infer(np.where(observed, pose, 0.0), previous, observed), fast, atol=1e-12
        )
    assert filt.fallbacks_ == 0


def test_step_outputs_equal_the_gpdm_formulas(walk, filtered):
    model, test = walk
    for t in (1, 90, 250):
        step, pose = filtered[t], test[t]
        assert isinstance(step, FilterStep)
        mean, var = model.predict_next_latent(step.latent)
        np.testing.assert_allclose(step.next_latent, mean, atol=1e-10)
        # the reference's own round-off on sigma_X^2 is ~1e-9 (see the next test)
        np.testing.assert_allclose(step.next_latent_variance, var, atol=1e-8)
        path = model.rollout(step.latent, 10)
        restored = model.latent_to_pose(path)
        np.testing.assert_allclose(step.horizon, pose + restored[1:] - restored[0], atol=1e-9)
        np.testing.assert_array_equal(step.next_pose, step.horizon[0])
        _, pose_var = model.latent_to_pose(path[1], return_var=True)
        np.testing.assert_allclose(step.next_pose_variance, pose_var, rtol=1e-9)
        assert step.observed.all() and step.horizon.shape == (10, len(pose))


def test_next_latent_variance_matches_extended_precision(walk, filtered):
    """sigma_X^2 = k(x,x) - k^T K_X^-1 k by a long-double Cholesky: the fast path is
    at least as exact as the posterior's Cholesky solve (K_X's noise is ~1e-5)."""
    model, _ = walk
    dyn = model.dynamics_kernel_
    X_in = model.latent_[:-1].astype(np.longdouble)
    a1, ls, a3, a4 = (np.longdouble(v) for v in dyn.values)

    def kern(A, B):
        d2 = ((A[:, None, :] - B[None, :, :]) ** 2).sum(-1)
        return a1 * np.exp(-d2 / (2 * ls * ls)) + a3 * (A @ B.T)

    K = kern(X_in, X_in) + a4 * np.eye(len(X_in), dtype=np.longdouble)
    L = np.zeros_like(K)
    for j in range(len(K)):
        v = K[j:, j] - L[j:, :j] @ L[j, :j]
        L[j, j] = np.sqrt(v[0])
        L[j + 1 :, j] = v[1:] / L[j, j]
    for t in (5, 120, 280):
        x = filtered[t].latent.astype(np.longdouble)
        k = kern(X_in, x[None])[:, 0]
        y = np.zeros_like(k)
        for i in range(len(k)):
            y[i] = (k[i] - L[i, :i] @ y[:i]) / L[i, i]
        truth = float(a1 + a3 * (x @ x) + a4 - y @ y)
        fast_err = abs(filtered[t].next_latent_variance - truth)
        reference_err = abs(float(model.predict_next_latent(filtered[t].latent)[1]) - truth)
        assert fast_err <= max(reference_err, 1e-12)


def test_masked_step_restores_the_missing_joints(walk, filtered):
    model, test = walk
    filt = LatentFilter(model)
    filt.step(test[9])
    pose = test[10].copy()
    pose[[2, 12, 20]] = np.nan
    step = filt.step(pose)
    assert not step.observed[[2, 12, 20]].any() and step.observed.sum() == len(pose) - 3
    restored = model.latent_to_pose(model.rollout(step.latent, 10))
    expected = np.where(step.observed, pose - restored[0], 0.0) + restored[1:]
    np.testing.assert_allclose(step.horizon, expected, atol=1e-9)
    assert np.all(np.isfinite(step.horizon))


def test_fast_filter_tracks_the_reference_filter_and_beats_the_last_pose(walk, filtered):
    model, test = walk
    reference = LatentFilter(model, solver="scipy")
    for t in range(40):
        ref = reference.step(test[t])
        np.testing.assert_allclose(filtered[t].latent, ref.latent, atol=1e-4)
        np.testing.assert_allclose(filtered[t].horizon, ref.horizon, atol=1e-4)
    predicted = np.array([s.next_pose for s in filtered[:-1]])
    filter_rmse = np.sqrt(np.mean((predicted - test[1:]) ** 2))
    last_pose_rmse = np.sqrt(np.mean((test[:-1] - test[1:]) ** 2))
    assert filter_rmse < 0.8 * last_pose_rmse


def test_objective_derivatives_match_the_direct_formula(walk, direct):
    model, test = walk
    fast = LatentFilter(model).fast_
    pose = test[30].copy()
    pose[[4, 7]] = np.nan
    observed = np.isfinite(pose)
    target = InferenceTarget(pose, observed, fast.mean, fast.w2)
    prior = (model.latent_[31] + 0.02, 0.01)
    eps = 1e-5
    for x in (model.latent_[30] + [0.03, -0.02, 0.01], model.latent_[200] + 0.3):
        f, g, H = fast.objective(x, target, prior)
        f_direct, g_direct = direct.value_and_grad(x, pose, observed, prior)
        assert f == pytest.approx(f_direct, rel=1e-10)
        np.testing.assert_allclose(g, g_direct, rtol=1e-8, atol=1e-8 * np.abs(g_direct).max())
        steps = np.eye(3) * eps
        grad_fd = [
            (direct(x + e, pose, prior=prior) - direct(x - e, pose, prior=prior)) / (2 * eps)
            for e in steps
        ]
        np.testing.assert_allclose(g, grad_fd, rtol=1e-6, atol=1e-6 * np.abs(grad_fd).max())
        hess_fd = np.array(
            [
                (
                    direct.value_and_grad(x + e, pose, observed, prior)[1]
                    - direct.value_and_grad(x - e, pose, observed, prior)[1]
                )
                / (2 * eps)
                for e in steps
            ]
        )
        # the Hessian uses fewer eigen-directions (it only steers the iterations)
        np.testing.assert_allclose(H, hess_fd, atol=5e-3 * np.abs(hess_fd).max())


def test_truncation_falls_back_to_exact_evaluations(walk, direct):
    """With few eigen-directions kept, points whose kernel vector they do not
    represent are evaluated with all of them: still the direct formula's values."""
    model, test = walk
    fast = FastPosterior(model.posterior_, eig_rtol=0.1)
    assert fast.eig_rank < 60
    target = InferenceTarget(test[0], np.ones(test.shape[1], bool), fast.mean, fast.w2)
    rng = np.random.default_rng(5)
    for x in model.latent_[rng.integers(0, N_TRAIN, 10)] + rng.normal(0.0, 0.2, (10, 3)):
        value, grad, _ = fast.objective(x, target, None, order=1)
        f_direct, g_direct = direct.value_and_grad(x, test[0])
        assert value == pytest.approx(f_direct, rel=1e-10)
        np.testing.assert_allclose(grad, g_direct, rtol=1e-7, atol=1e-7 * np.abs(g_direct).max())
    assert fast.exact_evaluations >= 5


def test_a_wrong_prior_is_caught_by_the_training_latents(walk, direct):
    """A prediction in another phase of the gait (a lost filter): the check of the
    objective at every training latent finds the better basin."""
    model, test = walk
    checked, unchecked = LatentFilter(model), LatentFilter(model, check_training=False)
    gains = []
    for shift in (13, 25, 37, 50, 63):
        previous = model.latent_[20 + shift]
        prior = direct.prior(previous)
        on = checked.infer(test[20], previous)
        off = unchecked.infer(test[20], previous)
        f_on, f_off = direct(on, test[20], prior=prior), direct(off, test[20], prior=prior)
        assert f_on <= f_off + 1e-9 * abs(f_off)
        if f_on < f_off - 1.0:
            x_map, f_map = direct.global_map(test[20], prior=prior)
            np.testing.assert_allclose(on, x_map, atol=1e-6)
            gains.append(f_off - f_on)
    assert gains, "the check never mattered: the test no longer tests it"
    assert checked.checks_ >= len(gains) and unchecked.checks_ == 0


def test_trust_region_step_solves_the_subproblem():
    from nao_gpdm.online._trust_region import trust_region_step

    rng = np.random.default_rng(11)
    for _ in range(40):
        A = rng.normal(size=(3, 3))
        H = A + A.T + rng.normal() * 2.0 * np.eye(3)
        g = rng.normal(size=3)
        radius = 0.05 + abs(rng.normal())
        p = np.array(trust_region_step(H.tolist(), g.tolist(), radius))
        assert np.linalg.norm(p) <= radius * (1 + 1e-9)
        model = g @ p + 0.5 * p @ H @ p
        # brute force: the minimum over a fine sampling of the ball
        u = rng.normal(size=(20000, 3))
        u *= (radius * rng.uniform(0, 1, (20000, 1)) ** (1 / 3)) / np.linalg.norm(
            u, axis=1, keepdims=True
        )
        sampled = np.min(u @ g + 0.5 * np.einsum("ij,jk,ik->i", u, H, u))
        assert model <= sampled + 1e-12


def test_reset_generate_and_fallback(walk, monkeypatch):
    model, test = walk
    filt = LatentFilter(model, horizon=3)
    filt.step(test[0])
    filt.reset()
    assert filt.latent_ is None
    np.testing.assert_allclose(filt.step(test[5]).latent, filt.infer(test[5]), atol=1e-12)

    path, poses = filt.generate(filt.latent_, 20)
    np.testing.assert_allclose(path, model.rollout(filt.latent_, 20), atol=1e-10)
    np.testing.assert_allclose(poses, model.latent_to_pose(path), atol=1e-10)

    # a solver that fails hands the frame to the scipy reference, and says so
    monkeypatch.setattr(filt.fast_, "newton", lambda *args, **kwargs: None)
    previous = filt.latent_
    step = filt.step(test[6])
    assert filt.fallbacks_ == 1
    np.testing.assert_allclose(step.latent, model.infer_latent(test[6], previous), atol=1e-6)
    # with missing joints the reference minimises the masked objective
    pose = test[7].copy()
    pose[[0, 9, 16]] = np.nan
    previous = filt.latent_
    latent = filt.infer(pose, previous)
    assert filt.fallbacks_ == 2
    direct = DirectObjective(model)
    prior = direct.prior(previous)
    x_map, f_map = direct.global_map(pose, prior=prior)
    np.testing.assert_allclose(latent, x_map, atol=1e-4)
    assert direct(latent, pose, prior=prior) <= f_map + 1e-7 * abs(f_map)


def test_bad_input_gives_clear_errors_and_never_a_nan_state(walk):
    model, test = walk
    filt = LatentFilter(model)
    with pytest.raises(ValueError, match="23 joints"):
        filt.step(test[0][:5])
    few = np.full(test.shape[1], np.nan)
    few[:11] = test[0][:11]
    with pytest.raises(ValueError, match="at least 12"):
        filt.step(few)
    with pytest.raises(ValueError, match="boolean"):
        filt.infer(test[0], observed=np.ones(23))
    with pytest.raises(ValueError, match="observed is NaN"):
        filt.infer(few, observed=np.ones(23, bool))
    with pytest.raises(ValueError, match="coordinates"):
        filt.infer(test[0], previous_latent=np.zeros(2))
    with pytest.raises(ValueError, match="NaN or inf"):
        filt.infer(test[0], previous_latent=np.array([0.0, np.nan, 0.0]))
    with pytest.raises(ValueError, match="horizon"):
        LatentFilter(model, horizon=0)
    with pytest.raises(ValueError, match="solver"):
        LatentFilter(model, solver="lbfgs")
    with pytest.raises(ValueError, match="not fitted"):
        LatentFilter(GPDM())
    assert filt.latent_ is None  # nothing was accepted

    # garbage that passes the checks (wild angles, inf read as missing, the minimum
    # of joints) moves the filter but never makes it non-finite, and it recovers
    rng = np.random.default_rng(3)
    garbage = [
        test[0] + 50.0,
        rng.normal(0.0, 20.0, test.shape[1]),
        np.where(np.arange(23) < 12, test[1], np.inf),
        np.full(23, -1e6),
    ]
    for pose in [test[0], *garbage, test[1], test[2]]:
        step = filt.step(pose)
        for value in (step.latent, step.next_latent, step.horizon, step.next_pose_variance):
            assert np.all(np.isfinite(value))
        assert np.isfinite(step.next_latent_variance)
        assert np.all(np.isfinite(filt.latent_))


def test_filter_recovers_after_garbage_and_reset(walk, filtered):
    model, test = walk
    filt = LatentFilter(model)
    for pose in (test[0], test[0] + 50.0, np.full(23, -1e6)):
        filt.step(pose)
    filt.reset()
    for pose in test[3:10]:
        step = filt.step(pose)
    # back on the track of the filter that saw the clean stream from frame 0
    np.testing.assert_allclose(step.latent, filtered[9].latent, atol=1e-3)


def test_the_spec_prior_leaves_out_the_step_variance(walk):
    """prior="spec" is METHOD.md §3's formula: sigma_X^2 alone; the default widens it."""
    model, test = walk
    widened = LatentFilter(model, horizon=1)
    spec = LatentFilter(model, horizon=1, prior="spec")
    first_w, first_s = widened.step(test[0]), spec.step(test[0])
    np.testing.assert_array_equal(first_w.latent, first_s.latent)  # no prior yet
    step_variance = model.posterior_.step_variance
    assert widened._prior_cache[2] == pytest.approx(first_w.next_latent_variance + step_variance)
    assert spec._prior_cache[2] == pytest.approx(first_s.next_latent_variance)
    assert step_variance > 10 * first_s.next_latent_variance
    with pytest.raises(ValueError, match="prior"):
        LatentFilter(model, prior="flat")


@pytest.fixture(scope="module")
def floored(walk):
    """The walk's B-GPDM with the joint noise floor (I=8): the fit drives beta3 to ~2e-5
    of the signal variance and K_Y's condition number to ~1e7."""
    _, test = walk
    poses = synthesize("walk_forward", N_TRAIN, 100.0, seed=0).select(DEFAULT_JOINT_NAMES)
    model = GPDM(
        n_outer=8, n_inner=10, joint_noise_floor=0.01, reduction_params={"standardize": 0.01}
    ).fit(poses, DEFAULT_JOINT_NAMES)
    return model, test


def test_small_reconstruction_noise_keeps_the_digits_of_s(floored):
    """With beta3 ~1e-6 of the signal variance, s = k(x,x) - k^T K_Y^-1 k is ~1e-6 and
    cancels six digits. The fast path and the posterior's own variance agree with the
    direct Cholesky formula to 1e-7 (an explicit K_Y^-1 gave 1e-3; the former fast
    form, |k|^2 / beta3 - z^T D z, fewer than two digits), and the filter needs no
    fallback to scipy. The gradient cancels ~1e4 in J^T K_Y^-1 k (|h| ~ 1e13 for |g| ~ 1e9)
    and is held to 1e-3 relative (measured 1e-4; the direct formula's 1e-6): enough for
    the latent, checked against the direct global MAP."""
    model, test = floored
    direct = DirectObjective(model)
    K = direct.rbf(direct.X, direct.X) + direct.noise * np.eye(len(direct.X))
    assert np.linalg.cond(K) > 5e6
    fast = LatentFilter(model).fast_
    target = InferenceTarget(test[40], np.ones(test.shape[1], bool), fast.mean, fast.w2)
    rng = np.random.default_rng(2)
    for x in model.latent_[rng.integers(0, N_TRAIN, 8)] + rng.normal(0.0, 0.05, (8, 3)):
        k = direct.rbf(direct.X, x[None])[:, 0]
        s_direct = direct.var + direct.noise - k @ cho_solve(direct.K_factor, k)
        assert s_direct < 1e-4
        s_posterior = model.posterior_.latent_to_pose(x[None])[1][0, 0] * fast.w2[0]
        assert s_posterior == pytest.approx(s_direct, rel=1e-7)
        assert fast.latent_variance(k) == pytest.approx(s_direct, rel=1e-7)
        value, grad, _ = fast.objective(x, target, None, order=1)
        f_direct, g_direct = direct.value_and_grad(x, test[40])
        assert value == pytest.approx(f_direct, rel=1e-8, abs=1e-8)
        np.testing.assert_allclose(grad, g_direct, rtol=1e-3, atol=1e-3 * np.abs(g_direct).max())
    filt = LatentFilter(model)
    for pose in test[:150]:
        filt.step(pose)
    assert filt.fallbacks_ == 0
    for t in (10, 90):
        x_map, f_map = direct.global_map(test[t])
        x_fast = filt.infer(test[t])
        assert direct(x_fast, test[t]) <= f_map + 1e-6 * abs(f_map)
        np.testing.assert_allclose(x_fast, x_map, atol=1e-3 * direct.ls)


@pytest.fixture(scope="module")
def walk_second_order():
    """A second-order B-GPDM (the trainer's default order) on 300 frames of the walk."""
    poses = synthesize("walk_forward", 400, 100.0, seed=1).select(DEFAULT_JOINT_NAMES)
    model = GPDM(n_outer=2, n_inner=10, dynamics_order=2).fit(poses[:300], DEFAULT_JOINT_NAMES)
    return model, poses[300:]


def test_second_order_steps_equal_the_posterior_formulas(walk_second_order):
    """The fast dynamics of a 6-D state (mean, sigma_X^2 by the Cholesky solve, the
    inlined rollout) against the posterior's own predictive equations from the same
    latents."""
    model, test = walk_second_order
    posterior = model.posterior_
    filt = LatentFilter(model)
    previous = None
    for pose in test[:40]:
        step = filt.step(pose)
        path = [step.latent if previous is None else previous, step.latent]
        variance = None
        for _ in range(filt.horizon):
            mean, var = posterior.predict_next_latent(
                posterior.dynamics_state(np.vstack(path[-2:]))[None]
            )
            variance = float(var[0]) if variance is None else variance
            path.append(mean[0])
        ahead = np.array(path[1:])
        np.testing.assert_allclose(step.next_latent, ahead[1], atol=1e-10)
        np.testing.assert_allclose(step.next_latent_variance, variance, rtol=1e-9)
        restored = model.latent_to_pose(ahead)
        np.testing.assert_allclose(step.gpdm_horizon, pose + restored[1:] - restored[0], atol=1e-9)
        previous = step.latent
    assert filt.fallbacks_ == 0


def test_a_pulled_optimum_is_searched_from_the_training_latents(walk, direct, monkeypatch):
    """Priors a little ahead of or behind the pose's phase: where no training latent's
    value beats the prior basin's optimum (the value gate alone keeps that basin),
    the pull check finds a lower optimum, never a higher one, and on some frames the
    global MAP (not on all: it searches from the best training latent only)."""
    model, test = walk
    new = LatentFilter(model)
    monkeypatch.setattr(filter_module, "PULL_CHECK", np.inf)
    old = LatentFilter(model)
    gains, at_map = 0, 0
    for t in range(0, 300, 10):
        for shift in (-8, -5, 5, 8):
            i = int(np.clip(20 + t + shift, 0, N_TRAIN - 1))
            previous = model.latent_[i]
            prior = direct.prior(previous)
            monkeypatch.setattr(filter_module, "PULL_CHECK", np.inf)
            checks = old.checks_
            off = old.infer(test[t], previous)
            value_gate_fired = old.checks_ > checks
            monkeypatch.undo()
            on = new.infer(test[t], previous)
            f_on, f_off = direct(on, test[t], prior=prior), direct(off, test[t], prior=prior)
            assert f_on <= f_off + 1e-9 * abs(f_off)
            if f_on < f_off - 1.0 and not value_gate_fired:
                x_map, f_map = direct.global_map(test[t], prior=prior)
                assert f_map <= f_on + 1e-9 * abs(f_on)
                gains += 1
                at_map += bool(np.allclose(on, x_map, atol=1e-6))
    assert gains and at_map, "the pull check never gained: the test no longer tests it"


def test_newton_gives_up_near_a_known_optimum(walk):
    model, test = walk
    filt = LatentFilter(model)
    fast = filt.fast_
    target = InferenceTarget(test[0], np.ones(test.shape[1], bool), fast.mean, fast.w2)
    x, f, evaluations = fast.newton(model.latent_[20], target, None)
    assert fast.last_evaluations == evaluations
    start = x + 0.05 * fast.rec_lengthscale
    assert fast.newton(start, target, None) is not None  # converges to x ...
    assert fast.newton(start, target, None, avoid=(x, f)) is None  # ... so it gives up
    assert fast.last_evaluations == 1
    # a start in another basin is searched to its own optimum, avoid or not
    others = 0
    for start in model.latent_[::20]:
        a = fast.newton(start, target, None)
        if a is None or np.linalg.norm(a[0] - x) < 0.3 * fast.rec_lengthscale:
            continue
        b = fast.newton(start, target, None, avoid=(x, f))
        assert b is not None and np.allclose(a[0], b[0]) and a[2] == b[2]
        others += 1
    assert others, "no start found another optimum: the test no longer tests it"


@pytest.fixture(scope="module")
def default_walk():
    """The trainer's default model (second order, the stacked correction) of 300 frames
    of the synthetic walk (I=5), and 400 held-out frames at 100 Hz."""
    from nao_gpdm.datasets import prepare_training_data
    from nao_gpdm.training import TrainingConfig, train

    motion = synthesize("walk_forward", 700, 100.0, seed=0)
    config = TrainingConfig(n_frames=300, n_outer=5)
    data = prepare_training_data([motion], config)
    return train(data, config), data.held_out[0]


@pytest.mark.parametrize("gap", [2, 4])
def test_a_step_over_lost_frames_advances_the_dynamics_that_far(default_walk, gap):
    """Every ``gap``-th frame only (lost messages, or a slower stream): stepping by
    ``gap`` model steps predicts the next frame far better than taking each message as
    one step, and the fast filter agrees with the scipy reference doing the same."""
    model, test = default_walk
    by_steps, one_each = LatentFilter(model), LatentFilter(model)
    reference = LatentFilter(model, solver="scipy")
    frames = range(0, 200, gap)
    errors: dict[str, list[np.ndarray]] = {"steps": [], "one": [], "last": []}
    for k, t in enumerate(frames):
        steps = 1 if k == 0 else gap
        fast, ref = by_steps.step(test[t], steps=steps), reference.step(test[t], steps=steps)
        # as closely as they agree one step at a time (the two solvers' tolerances)
        np.testing.assert_allclose(fast.latent, ref.latent, atol=1e-4)
        np.testing.assert_allclose(fast.horizon, ref.horizon, atol=1e-4)
        if k >= 3:  # past the filter's start
            errors["steps"].append(fast.next_pose - test[t + 1])
            errors["one"].append(one_each.step(test[t]).next_pose - test[t + 1])
            errors["last"].append(test[t] - test[t + 1])
        else:
            one_each.step(test[t])
    rmse = {name: float(np.sqrt(np.mean(np.square(e)))) for name, e in errors.items()}
    assert rmse["steps"] < 0.8 * rmse["one"], rmse
    assert rmse["steps"] < 0.6 * rmse["last"], rmse


def test_steps_must_be_a_positive_integer(walk):
    model, test = walk
    for bad in (0, -1, 1.5, "2"):
        with pytest.raises(ValueError, match="steps"):
            LatentFilter(model).step(test[0], steps=bad)
