"""The fast evaluation of the inference objective behind the online filter (ROS-free).

:class:`FastPosterior` holds arrays precomputed once per model so that one
evaluation of the objective (value, gradient, Hessian) costs a few small
matrix-vector products. How it is fast (the per-message core for a 500-frame model), measured on the
synthetic walk (``benchmarks/predict.py``):

* The inference objective of METHOD.md §3 lives in d = 3 dimensions, so it is
  solved by a trust-region Newton method with the analytic gradient and Hessian
  (3 x 3 algebra in plain Python) instead of ``scipy.optimize.minimize``, whose
  per-call overhead alone is milliseconds. Started from the dynamics prediction,
  with the previous frame's Hessian for the first step, it needs ~3.6 objective
  values per frame.
* ``K_Y^-1 k(x)`` is never formed. With the eigendecomposition ``K_Y = U diag(e)
  U^T`` (noise ``beta3`` included, so ``e_j >= beta3``), ``k^T K_Y^-1 k = sum_j
  (u_j^T k)^2 / e_j`` and only the directions with ``e_j`` clearly above beta3 are
  kept: the kernel vector has (almost) nothing in the others, and what it has there
  (``rest``) enters as ``|rest|^2 / beta3``; ~130 of 500 directions are kept. The
  error this leaves is at most ``|rest|^2 max(dropped 1/beta3 - 1/e_j)``, computed at
  every evaluation; above ``exact_tol`` the evaluation is redone with all directions,
  so the truncation costs no accuracy. When beta3 is small against the signal (the
  joint noise floor drives it to ~1e-6), s keeps only the digits that survive the
  inherent cancellation ``k(x, x) - k^T K^-1 k``, so ``rest`` is computed as a vector
  rather than as ``|k|^2 - |z|^2`` (see :meth:`FastPosterior._projections`).
  sigma_X^2 is the posterior's own formula, ``k(x, x) - |L^-1 k|^2`` with its
  Cholesky factor of ``K_X``: one BLAS triangular solve (``dtrsv``, ``N^2 / 2``
  multiply-adds). Projections on the eigen-directions of ``K_X`` above its noise
  cost more for a second-order model, whose 6-D states leave most of them there.
  The kernel vector is *not* sparse (the latent spans only a few length-scales),
  so an active set of training points would not help.
* The objective at every training latent costs one matrix-vector product (their
  restored poses and variances are fixed): each frame checks it for a better
  basin, and without a prior it picks the starts.
* Horizon poses need the mean only; only the next pose gets a variance.

A sparse posterior (:class:`~nao_gpdm.posterior.SparseGP` for both GPs) is solved the
same way over its M inducing inputs (:attr:`FastPosterior.basis`): its variance
subtracts ``k_Z^T A k_Z`` with ``A = K_ZZ^-1 - Sigma^-1``, taken by all M of A's
eigen-directions (K^-1 written as ``identity I - U diag(D) U^T`` covers both: identity
1/beta3 exact, 0 sparse), and sigma_X^2 by its two triangular factors.

``benchmarks/predict.py`` measures the core against the scipy reference. What is
left is mostly numpy's per-call overhead and ~13,000 exponentials per message (the
poses and the rollout need every kernel value).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg.blas import ddot as _ddot
from scipy.linalg.blas import dtrsv as _dtrsv

from nao_gpdm.online._trust_region import all_finite, solve_spd, trust_region_step
from nao_gpdm.posterior import GPDMPosterior, InferenceTarget, LatentPrior

__all__ = ["FastPosterior"]


def _dot(a: np.ndarray, b: np.ndarray) -> float:
    """a . b of two contiguous float64 vectors (BLAS ddot: a quarter of numpy's
    call overhead, which dominates at these sizes)."""
    return _ddot(a, b)


class FastPosterior:
    """Arrays precomputed once per posterior for the Newton filter (see the module docstring).

    Not thread-safe: evaluations reuse work buffers.

    Parameters
    ----------
    posterior : the fitted state (:attr:`nao_gpdm.gpdm.GPDM.posterior_`).
    eig_rtol : eigen-directions of ``K_Y`` kept for values and gradients
        (``D_j > eig_rtol / beta3``).
    hess_rtol : the same for the Hessian, which only steers the iterations and
        needs less (``D_j > hess_rtol / beta3``).
    exact_tol : the largest error bound on ``k^T K_Y^-1 k`` accepted from the kept
        directions; above it an evaluation is redone with all of them.

    The defaults keep ~120 of 500 directions of ``K_Y`` on the synthetic walk, and no
    held-out frame of it needs an exact evaluation.
    """

    # Beyond this |x|^2 / (2 l^2) the expanded squared distance loses its digits (and
    # any kernel value is 0 anyway): the direct form is used instead.
    _EXPANSION_LIMIT = 1e5
    # newton(avoid=...): within this many length-scales of the known optimum (and
    # above its value) a search is taken to be converging to it.
    _AVOID_RADIUS = 0.2

    def __init__(
        self,
        posterior: GPDMPosterior,
        eig_rtol: float = 1e-6,
        hess_rtol: float = 0.1,
        exact_tol: float = 1e-13,
    ) -> None:
        self.posterior = posterior
        rec, dyn = posterior.reconstruction_kernel, posterior.dynamics_kernel
        X = np.ascontiguousarray(posterior.latent, dtype=float)
        self.X = X  # the training latents (starts, training_values)
        sparse = posterior.reconstruction_sparse
        # The points kernel vectors are taken over: the training latents, or a sparse
        # posterior's inducing inputs (its predictions are sums over those alone).
        basis = X if sparse is None else np.ascontiguousarray(sparse.inducing, dtype=float)
        self.basis = basis
        N, d = basis.shape
        self.dim = d
        self.n_joints = M = posterior.n_joints
        self.mean = np.ascontiguousarray(posterior.mean, dtype=float)
        self.w2 = np.ascontiguousarray(posterior.weights, dtype=float) ** 2
        self.noise_floor = float(posterior.noise_floor)
        poses = np.asarray(posterior.centred_poses, dtype=float)
        # [Y^2, Y]: one product gives every training pose's weighted distance to a target.
        self._pose_moments = np.ascontiguousarray(np.hstack([poses**2, poses]))
        # The objective at every training latent is as cheap: their restored poses
        # y(x_i) and variances s(x_i) are fixed, so f(x_i) is one product of
        # [y_i^2 / (2 s_i), y_i / (2 s_i), 1 / (2 s_i), ln s_i / 2, x_i, |x_i|^2 / 2]
        # with coefficients from the target and the prior.
        restored, restored_var = posterior.latent_to_pose(posterior.latent)
        restored = restored - posterior.mean
        train_s = restored_var[:, 0] * posterior.weights[0] ** 2
        half_inv_s = (0.5 / train_s)[:, None]
        self._train_terms = np.ascontiguousarray(
            np.hstack(
                [
                    restored**2 * half_inv_s,
                    restored * half_inv_s,
                    half_inv_s,
                    0.5 * np.log(train_s)[:, None],
                    X,
                    0.5 * np.einsum("ij,ij->i", X, X)[:, None],
                ]
            )
        )
        self._train_coeffs = np.zeros(self._train_terms.shape[1])

        # -- reconstruction kernel --
        self.rec_var = rec.variance
        self.rec_noise = rec.noise
        self.rec_inv_l2 = inv_l2 = 1.0 / rec.lengthscale**2
        self.rec_lengthscale = rec.lengthscale
        self.k_self = rec.variance + rec.noise
        # k_i = exp([x_i / l^2, -|x_i|^2 / (2 l^2), 1] . [x, 1, ln beta1 - |x|^2 / (2 l^2)]):
        # the kernel vector is one matrix-vector product and one exp.
        self._rec_aug = self._augmented(basis, inv_l2)
        self._rec_aug_T = np.ascontiguousarray(self._rec_aug.T)
        self._rec_log_var = math.log(rec.variance)
        # Per point [1, x, x_a x_b (a <= b)]: weighted sums over the training points of
        # 1, x_i and x_i x_i^T are one product, and with them those of (x_i - x)(x_i - x)^T.
        pairs = [(a, b) for a in range(d) for b in range(a, d)]
        self._pairs = pairs
        self._moments = np.ascontiguousarray(
            np.column_stack([np.ones(N), basis, *[basis[:, a] * basis[:, b] for a, b in pairs]])
        )
        # K^-1 as identity I - U diag(D) U^T (U orthonormal): the exact GP's K_Y^-1 =
        # I / beta3 - U diag(1/beta3 - 1/e) U^T from K_Y = U diag(e) U^T; a sparse GP's
        # A = K_ZZ^-1 - Sigma^-1 (what its variance subtracts, SparseGP) = U diag(a) U^T,
        # identity 0 and D = -a. Directions are ordered by |D|, largest first.
        if sparse is None:
            alpha = np.asarray(posterior.reconstruction_alpha, dtype=float)  # K_Y^-1 Y
            e, U = np.linalg.eigh(np.asarray(rec.gram(X).K))
            identity = 1.0 / rec.noise
            e_inv = 1.0 / e  # the eigenvalues of K^-1
            D = identity - e_inv  # >= 0 up to round-off, since e >= beta3
        else:
            alpha = np.asarray(sparse.alpha, dtype=float)  # (M_Z, M): mean = k_Z^T alpha
            a, U = np.linalg.eigh(sparse.explained_matrix())
            identity = 0.0
            e_inv, D = a, -a
        order = np.argsort(-np.abs(D))
        D, U, e_inv = D[order], U[:, order], e_inv[order]
        self.identity = identity
        if sparse is None:
            self.eig_rank = r = int(np.sum(D > eig_rtol * identity))
            # The identity part carries J^T J / beta3 exactly; what is dropped here is
            # the D-part's small corrections to it.
            self.hess_rank = rh = min(r, int(np.sum(D > hess_rtol * identity)))
        else:
            # M x M: every direction, for values and the Hessian alike. With no identity
            # part, A's largest eigenvalues are K_ZZ's near-null (jitter) directions,
            # where k_Z has almost nothing: a rank cut by |D| would keep those and drop
            # what J^T A J is made of.
            self.eig_rank = self.hess_rank = r = rh = N
        self.D_dropped = float(np.max(np.abs(D[r:]), initial=0.0))
        # Rows [alpha^T; U^T]: one product gives the pose mean and the projections
        # z = U^T k that s(x) needs; the leading rows serve the Hessian.
        self.F_exact = np.ascontiguousarray(np.vstack([alpha.T, U.T]))
        self.inv_e_exact = np.ascontiguousarray(e_inv)
        self.F = np.ascontiguousarray(self.F_exact[: M + r])
        self.inv_e = np.ascontiguousarray(self.inv_e_exact[:r])
        self._U = np.ascontiguousarray(U[:, :r])
        self.exact_tol = float(exact_tol)
        self.last_hessian: list[list[float]] | None = None
        self.last_evaluations = 0  # objective values of the last newton call
        self.exact_evaluations = 0
        self._xb = np.ones(d + 2)
        self._k = np.empty(N)
        self._rest = np.empty(N)
        # See _projections: |k|^2 <= N variance^2, s >= beta3. Without an identity part
        # (sparse) the rest is not needed at all.
        self.stiff = identity > 0 and 1e-16 * N * rec.variance**2 / rec.noise**2 > 1e-10
        self._no_rest = np.zeros(N)
        # the U-part's coefficients of K^-1 k: see derivatives
        self._C1 = np.empty(r)
        self._Y = np.empty((2, N))
        self._W = np.empty((3, N))
        self._G = np.empty(M + r)
        # F_hess diag(k) X (F_hess: the leading M + hess_rank rows of F) as
        # ((X^T diag(k)) F_hess^T)^T: a product with rows of F, which the value has just
        # read (a precomputed F_hess (x) X would be another matrix as large as F to keep
        # in the cache).
        self._X_T = np.ascontiguousarray(basis.T)
        self._kX = np.empty((d, N))
        self.D_hess = np.ascontiguousarray(D[:rh])
        self._S = np.empty((d + 1, M + rh))
        self._B = np.zeros((M + rh, d + 2))
        self._c = np.empty(M + rh)

        # -- dynamics kernel --
        dyn_sparse = posterior.dynamics_sparse
        if dyn_sparse is None:
            X_in = np.ascontiguousarray(posterior.dynamics_inputs, dtype=float)
            dyn_alpha = np.asarray(posterior.dynamics_alpha, dtype=float)  # K_X^-1 X_out
        else:  # the same sums over the inducing inputs
            X_in = np.ascontiguousarray(dyn_sparse.inducing, dtype=float)
            dyn_alpha = np.asarray(dyn_sparse.alpha, dtype=float)
        self.X_in = X_in
        self.n_in = len(X_in)
        self.dyn_var = dyn.variance
        self.dyn_linear = dyn.linear
        self.dyn_noise = dyn.noise
        self.dyn_inv_l2 = 1.0 / dyn.lengthscale**2
        self._dyn_aug = self._augmented(X_in, self.dyn_inv_l2)
        self._dyn_log_var = math.log(dyn.variance)
        # mu_X(x) = (K_X^-1 X_out)^T (alpha1 rbf + alpha3 X_in x): with e = [alpha1 rbf, x],
        # one product [(K_X^-1 X_out)^T, alpha3 (K_X^-1 X_out)^T X_in] e.
        self._dyn_map = np.ascontiguousarray(
            np.hstack([dyn_alpha.T, dyn.linear * (dyn_alpha.T @ X_in)])
        )
        self.order = posterior.dynamics_order
        self.state_dim = posterior.state_dim
        self._eb = np.empty(self.n_in + self.state_dim)
        self._xb_dyn = np.ones(self.state_dim + 2)
        # sigma_X^2 = k(x, x) - |L^-1 k|^2 with the posterior's own Cholesky factor of
        # K_X (the reference's formula, so both agree to round-off): one BLAS triangular
        # solve (dtrsv, N^2 / 2 multiply-adds). Sparse: SparseGP.variance's two factors,
        # k(x, x) - |Lu^-1 k|^2 + |LB^-1 Lu^-1 k|^2.
        if dyn_sparse is None:
            chol = posterior.dynamics_cholesky
            assert chol is not None  # an exact posterior has its factor
            self._dyn_chol = np.asfortranarray(chol, dtype=float)
            self._dyn_bound_chol: np.ndarray | None = None
        else:
            self._dyn_chol = np.asfortranarray(dyn_sparse.inducing_cholesky, dtype=float)
            self._dyn_bound_chol = np.asfortranarray(dyn_sparse.bound_cholesky, dtype=float)
        self._dyn_k = np.empty(self.n_in)
        self.step_variance = float(posterior.step_variance)

    @staticmethod
    def _augmented(X: np.ndarray, inv_l2: float) -> np.ndarray:
        return np.ascontiguousarray(
            np.column_stack(
                [X * inv_l2, -0.5 * inv_l2 * np.einsum("ij,ij->i", X, X), np.ones(len(X))]
            )
        )

    def _kernel(self, aug: np.ndarray, X: np.ndarray, inv_l2: float, log_var: float, x, out):
        """``variance * exp(-|x_i - x|^2 / (2 l^2))`` for the rows of ``X`` into ``out``."""
        a = 0.5 * inv_l2 * _dot(x, x)
        if a > self._EXPANSION_LIMIT:
            diff = X - x
            np.einsum("ij,ij->i", diff, diff, out=out)
            out *= -0.5 * inv_l2
            out += log_var
        else:
            xb = self._xb if aug is self._rec_aug else self._xb_dyn
            xb[: len(x)] = x
            xb[-1] = log_var - a
            np.dot(aug, xb, out=out)
        return np.exp(out, out=out)

    # -- dynamics -----------------------------------------------------------------------
    def dynamics_mean(self, x: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """mu_X(x) of METHOD.md §3, ``x`` a dynamics state ``[x_t, x_{t-1}, ...]``."""
        eb = self._eb
        self._kernel(
            self._dyn_aug, self.X_in, self.dyn_inv_l2, self._dyn_log_var, x, eb[: self.n_in]
        )
        eb[self.n_in :] = x
        return np.dot(self._dyn_map, eb, out=out)

    def dynamics(self, x: np.ndarray) -> tuple[np.ndarray, float]:
        """mu_X(x) and sigma_X^2(x) (floored like :meth:`GPDMPosterior.predict_next_latent`)."""
        mean = self.dynamics_mean(x)
        k = np.dot(self.X_in, x, out=self._dyn_k)
        k *= self.dyn_linear
        k += self._eb[: self.n_in]
        v = _dtrsv(self._dyn_chol, k, lower=1)
        var = self.dyn_var + self.dyn_linear * _dot(x, x) + self.dyn_noise - _dot(v, v)
        if self._dyn_bound_chol is not None:
            w = _dtrsv(self._dyn_bound_chol, v, lower=1)
            var += _dot(w, w)
        return mean, max(var, self.noise_floor)

    def rollout(self, path: np.ndarray, previous: np.ndarray | None = None) -> None:
        """Fill ``path[1:]`` with the dynamics mean from ``path[0]``.

        ``previous``: for a second-order model, the latent point before ``path[0]``
        (None: at rest, ``path[0]`` itself).

        :meth:`dynamics_mean` inlined, the state assembled where its product reads it:
        the steps depend on each other and cannot be batched, so each is kept to the
        two products and the exponential.
        """
        d, n = self.dim, self.n_in
        eb, xb = self._eb, self._xb_dyn
        kernel, state = eb[:n], eb[n:]
        aug, dyn_map = self._dyn_aug, self._dyn_map
        half_inv_l2, log_var = 0.5 * self.dyn_inv_l2, self._dyn_log_var
        second = self.order == 2
        if second:
            state[d:] = path[0] if previous is None else previous
        for i in range(len(path) - 1):
            if second:
                state[:d] = path[i]
                if i > 0:
                    state[d:] = path[i - 1]
            else:
                state[:] = path[i]
            a = half_inv_l2 * _dot(state, state)
            if a > self._EXPANSION_LIMIT:  # far outside the data: the direct form
                self.dynamics_mean(state.copy(), out=path[i + 1])
                continue
            xb[:-2] = state
            xb[-1] = log_var - a
            np.dot(aug, xb, out=kernel)
            np.exp(kernel, out=kernel)
            np.dot(dyn_map, eb, out=path[i + 1])

    # -- reconstruction -----------------------------------------------------------------
    def rec_kernel_rows(self, P: np.ndarray) -> np.ndarray:
        """k_Y(P_a, B_i) for the rows of ``P`` and the basis points B: (len(P), len(B))."""
        inv_l2 = self.rec_inv_l2
        a = 0.5 * inv_l2 * np.einsum("ij,ij->i", P, P)
        if a.max() > self._EXPANSION_LIMIT:
            diff = P[:, None, :] - self.basis[None]
            E = np.einsum("aij,aij->ai", diff, diff) * (-0.5 * inv_l2) + self._rec_log_var
        else:
            Pb = np.empty((len(P), self.dim + 2))
            Pb[:, : self.dim] = P
            Pb[:, self.dim] = 1.0
            Pb[:, -1] = self._rec_log_var - a
            E = Pb @ self._rec_aug_T
        return np.exp(E, out=E)

    def poses_of(self, kernel_rows: np.ndarray) -> np.ndarray:
        """Restored poses y(x) from kernel rows (``rec_kernel_rows``)."""
        # F's leading rows are alpha^T: read where the inference has just read them
        poses = kernel_rows @ self.F[: self.n_joints].T
        poses += self.mean
        return poses

    def _projections(
        self, k: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None, float]:
        """The rows F used, ``F k`` (the pose mean, then z = U^T k), ``1/e`` of the
        directions in z, the part of ``k`` outside them (None: not computed) and its
        squared norm.

        ``k^T K_Y^-1 k = z^T diag(1/e) z + |rest|^2 / beta3``, exact but for the dropped
        directions' ``1/e_j`` taken as ``1/beta3``: an error of at most ``|rest|^2
        D_dropped``; above ``exact_tol`` every direction is used (and rest is 0).
        ``|rest|^2 = |k|^2 - |z|^2`` costs nothing more, but divided by beta3 that
        difference carries an error of ~1e-16 |k|^2 / beta3: where that could reach
        ``1e-10 s`` (:attr:`stiff`: a small beta3, as the joint noise floor gives) the
        rest is computed as a vector instead.
        """
        M = self.n_joints
        G = np.dot(self.F, k, out=self._G)
        z = G[M:]
        rest: np.ndarray | None = None
        if self.stiff:
            rest = np.dot(self._U, z, out=self._rest)
            np.subtract(k, rest, out=rest)
            rr = _dot(rest, rest)
        else:
            rr = max(_dot(k, k) - _dot(z, z), 0.0)
        if rr * self.D_dropped <= self.exact_tol:
            return self.F, G, self.inv_e, rest, rr
        # Outside what the kept eigen-directions represent: exact for this point.
        self.exact_evaluations += 1
        return self.F_exact, self.F_exact @ k, self.inv_e_exact, self._no_rest, 0.0

    def _variance(self, G: np.ndarray, inv_e: np.ndarray, rr: float) -> tuple[float, np.ndarray]:
        """s = k(x, x) - k^T K_Y^-1 k (floored) and ``z / e``, from :meth:`_projections`."""
        z = G[self.n_joints :]
        ez = inv_e * z
        s = self.k_self - _dot(z, ez) - rr * self.identity
        return max(s, self.noise_floor), ez

    def latent_variance(self, k: np.ndarray) -> float:
        """sigma_Y^2 = k(x, x) - k^T K_Y^-1 k for a kernel row ``k`` (floored)."""
        _F, G, inv_e, _rest, rr = self._projections(k)
        return self._variance(G, inv_e, rr)[0]

    def nearest_distances(self, target: InferenceTarget) -> np.ndarray:
        """Weighted squared distance of each training pose to the target's observed joints
        (up to a constant): sum_obs w_m^2 (Y_im^2 - 2 Y_im c_m)."""
        w2o = target.w2o
        return self._pose_moments @ np.concatenate((w2o, -2.0 * w2o * target.centred))

    def training_values(self, target: InferenceTarget, prior: LatentPrior | None) -> np.ndarray:
        """The objective at each training latent (N,), from the fixed y(x_i), s(x_i):
        sum_obs w_m^2 (c_m^2 - 2 c_m y_im + y_im^2) / (2 s_i) + n ln s_i / 2 + prior."""
        M, d = self.n_joints, self.dim
        w2o, c = target.w2o, target.centred
        coeffs = self._train_coeffs
        coeffs[:M] = w2o
        np.multiply(w2o, c, out=coeffs[M : 2 * M])
        coeffs[M : 2 * M] *= -2.0
        coeffs[2 * M] = float(coeffs[M : 2 * M] @ c) * -0.5
        coeffs[2 * M + 1] = target.n_obs
        if prior is None:
            coeffs[2 * M + 2 :] = 0.0
            return self._train_terms @ coeffs
        mean, var = prior
        # |x_i - mu|^2 / (2 v) = (|x_i|^2 / 2 - x_i . mu + |mu|^2 / 2) / v
        np.multiply(mean, -1.0 / var, out=coeffs[2 * M + 2 : 2 * M + 2 + d])
        coeffs[-1] = 1.0 / var
        values = self._train_terms @ coeffs
        values += 0.5 * float(mean @ mean) / var
        return values

    # -- the inference objective ----------------------------------------------------------
    def value(self, x: np.ndarray, target: InferenceTarget, prior: LatentPrior | None) -> float:
        """The masked objective at ``x``; keeps what :meth:`derivatives` needs.

        f(x) = sum_obs w_m^2 (y_m - y_m(x))^2 / (2 s) + n_obs/2 ln s [+ |x - mu|^2 / (2 v)],
        s = k(x, x) - k^T K_Y^-1 k.

        s is exact but for the cancellation inherent in ``k(x, x) - k^T K^-1 k`` (it
        keeps ~10 digits at beta3 ~1e-6 of the signal variance). The gradient cancels
        more: ``J^T K^-1 k`` is small beside its terms, ~1e-4 relative there against
        ~1e-6 through a Cholesky solve, which moves the optimum by ~1e-5 length-scales.
        """
        M = self.n_joints
        k = self._kernel(self._rec_aug, self.basis, self.rec_inv_l2, self._rec_log_var, x, self._k)
        F, G, inv_e, rest, rr = self._projections(k)
        s, ez = self._variance(G, inv_e, rr)
        resid = target.centred - G[:M]
        wr = target.w2o * resid
        q = _dot(wr, resid)
        n = target.n_obs
        value = 0.5 * q / s + 0.5 * n * math.log(s)
        if prior is not None:
            dx = (x - prior[0]).tolist()
            value += 0.5 * sum(v * v for v in dx) / prior[1]
        self._state = (x, target, prior, F, G, ez, rest, s, wr, q)
        return value

    def derivatives(self, order: int = 2) -> tuple[list[float], list[list[float]] | None]:
        """Gradient (exact) and, with ``order`` 2, Hessian (the ``hess_rank`` leading
        eigen-directions in ``J^T K_Y^-1 J``) at the point of the last :meth:`value`."""
        x, target, prior, F, G, ez, rest, s, wr, q = self._state
        M, d = self.n_joints, self.dim
        inv_l2 = self.rec_inv_l2
        k = self._k
        n = target.n_obs
        xl = x.tolist()
        precision = 0.0 if prior is None else 1.0 / prior[1]
        # grad = 0.5 dq / s + 0.5 gamma ds = J^T h with h = -(K^-1 Y w r / s + gamma K^-1 k)
        # (dq = -2 J^T K^-1 Y w r, ds = -2 J^T K^-1 k, J = dk/dx, J_i = k_i (x_i - x) / l^2),
        # K^-1 k = U (z / e) + rest / beta3 (see _projections)
        #        = k / beta3 - U (z / beta3 - z / e) where beta3 is not small.
        gamma = n / s - q / (s * s)
        inv_noise = self.identity  # 1 / beta3 (exact), 0 (sparse)
        # wr^T F[:M] and the U-part of K^-1 k as two vector-matrix products: one product
        # of F with a half-zero 2-row matrix took 3.5x as long (numpy's small gemm).
        h = np.dot(wr, F[:M], out=self._Y[0])
        if rest is None:  # only with the kept directions (an exact evaluation has rest 0)
            coeffs = np.subtract(G[M:] * inv_noise, ez, out=self._C1)
        else:
            coeffs = ez
        kinv_k = np.dot(coeffs, F[M:], out=self._Y[1])
        if rest is None:
            np.subtract(k * inv_noise, kinv_k, out=kinv_k)
        else:
            kinv_k += rest * inv_noise
        h *= -1.0 / s
        h -= gamma * kinv_k
        W = self._W
        np.multiply(h, k, out=W[0])
        np.multiply(k, k, out=W[1])
        np.multiply(kinv_k, k, out=W[2])
        # sums of w_i [1, x_i, x_i x_i^T] for w = h k, k^2 and (K^-1 k) k
        hk, mom_kk, mom_ik = (W @ self._moments).tolist()
        g2 = -gamma * self.identity
        m0h, m1h = hk[0], hk[1 : 1 + d]
        # J^T h = (sum_i h_i k_i x_i - x sum_i h_i k_i) / l^2
        grad = [(m1h[a] - xl[a] * m0h) * inv_l2 for a in range(d)]
        if prior is not None:
            pl = prior[0].tolist()
            grad = [g + (a - b) * precision for g, a, b in zip(grad, xl, pl)]
        if order == 1:
            return grad, None

        # Hessian. With H_i = d2 k_i / dx2 = k_i (u_i u_i^T / l^4 - I / l^2), u_i = x_i - x:
        # d2f = dmu^T W dmu / s - gamma J^T K^-1 J + sum_i h_i H_i
        #       - (dq ds^T + ds dq^T) / (2 s^2) + (q / s^3 - n / (2 s^2)) ds ds^T,
        # J^T K^-1 J = J^T J / beta3 - (U^T J)^T D (U^T J) over the hess_rank leading
        # directions. Sums of w_i u_i u_i^T come from the moments above:
        # S2 - m1 x^T - x m1^T + m0 x x^T.
        # F J (rows dmu^T and (U^T J)^T): with FX_i = F_i (x) x_i,
        # F J = (R - x (F k)^T) / l^2, R = k^T FX. All the products of F J with itself,
        # and with w r are one product S B, S = [R; F k], B = [(S c)^T, w r].
        rh = self.hess_rank
        S = self._S
        np.multiply(self._X_T, k, out=self._kX)
        F_hess = self.F[: M + rh]
        for a in range(d):  # d vector products: 0.65x the time of one (d x N) (N x M+rh)
            np.dot(F_hess, self._kX[a], out=S[a])
        S[d] = G[: M + rh]
        c = self._c
        np.multiply(target.w2o, 1.0 / s, out=c[:M])
        np.multiply(self.D_hess, gamma, out=c[M:])
        B = self._B
        np.multiply(S.T, c[:, None], out=B[:, : d + 1])
        B[:M, d + 1] = wr
        T = (S @ B).tolist()
        gcg, gw = T[d][d], T[d][d + 1]
        # (F J) c (F J)^T = (RcR^T - RcG x^T - x (RcG)^T + GcG x x^T) / l^4
        rcg = [T[a][d] for a in range(d)]
        dq = [(T[a][d + 1] - xl[a] * gw) * inv_l2 for a in range(d)]  # = -dq / 2
        m0k, m1k = mom_kk[0], mom_kk[1 : 1 + d]
        s2 = hk[1 + d :]
        w0 = m0h + g2 * m0k  # u u^T weights: h k (sum h_i H_i) and -gamma k^2 / beta3
        w1 = [m1h[a] + g2 * m1k[a] for a in range(d)]
        s2k = mom_kk[1 + d :]
        # ds = -2 J^T K^-1 k
        ds = [-2.0 * (mom_ik[1 + a] - xl[a] * mom_ik[0]) * inv_l2 for a in range(d)]
        inv_l4 = inv_l2 * inv_l2
        outer_dd = q / (s * s * s) - 0.5 * n / (s * s)
        cross = 1.0 / (s * s)  # -(dq ds^T + ds dq^T) / (2 s^2) in terms of -dq / 2
        diag_extra = precision - m0h * inv_l2
        Hl = [[0.0] * d for _ in range(d)]
        for index, (a, b) in enumerate(self._pairs):
            fjcfj = T[a][b] - rcg[a] * xl[b] - xl[a] * rcg[b] + gcg * xl[a] * xl[b]
            uu = s2[index] + g2 * s2k[index] - w1[a] * xl[b] - xl[a] * w1[b] + w0 * xl[a] * xl[b]
            value_ab = (
                (fjcfj + uu) * inv_l4
                + cross * (dq[a] * ds[b] + ds[a] * dq[b])
                + outer_dd * ds[a] * ds[b]
            )
            if a == b:
                value_ab += diag_extra
            Hl[a][b] = Hl[b][a] = value_ab
        return grad, Hl

    def objective(
        self,
        x: np.ndarray,
        target: InferenceTarget,
        prior: LatentPrior | None,
        order: int = 2,
    ) -> tuple[float, list[float] | None, list[list[float]] | None]:
        """Value and (``order`` 1: gradient; 2: and Hessian), as lists."""
        value = self.value(np.asarray(x, dtype=float), target, prior)
        if order == 0:
            return value, None, None
        grad, hess = self.derivatives(order)
        return value, grad, hess

    def newton(
        self,
        x0: np.ndarray,
        target: InferenceTarget,
        prior: LatentPrior | None,
        max_evaluations: int = 40,
        xtol: float = 1e-4,
        reuse: float = 1e-3,
        hessian: list[list[float]] | None = None,
        avoid: tuple[np.ndarray, float] | None = None,
    ) -> tuple[np.ndarray, float, int] | None:
        """Trust-region Newton from ``x0`` (lengths in units of the kernel length-scale).

        Where the Newton step is inside the trust radius and the Hessian positive
        definite, that step; otherwise the 3-D trust-region subproblem is solved
        exactly (eigen-decomposition). Trial points get the value only; the
        derivatives are computed when a trial is accepted. The radius starts at one
        length-scale (beyond it the quadratic model says nothing).

        Returns ``(x, f(x), evaluations)`` or None if it did not converge. It stops
        at a Newton step below ``xtol`` and takes that step without another
        evaluation: the error after it is of the order of the step's square. After
        an accepted step shorter than ``reuse`` the Hessian is not recomputed (it
        changed by about that fraction), which saves most of an evaluation and costs
        a little accuracy in the last step. With the defaults, measured on 500
        held-out frames of the synthetic walk against the same solver run to
        convergence: error p50 3e-10, max 1.4e-7 (latent units).

        ``hessian``: a Hessian from elsewhere (the previous frame's optimum) for the
        first step, which then needs the gradient only; it is replaced by the
        Hessian at the current point as soon as a step from it fails. The Hessian
        of the final step is left in ``last_hessian``.

        ``avoid``: a known optimum ``(x, f(x))``; the search gives up (None) once the
        start or an accepted point is within ``_AVOID_RADIUS`` length-scales of it with
        a higher value: from there it converges to that optimum. The filter's search
        for another basin mostly ends there (on the synthetic walk three in four of
        them did, after ~8 evaluations each); the optima it found elsewhere were all
        more than 0.3 length-scales away and never came within 0.1. The number of
        evaluations of the call, whatever it returns, is left in ``last_evaluations``.
        """
        x = np.array(x0, dtype=float)
        f = self.value(x, target, prior)
        evaluations = 1
        if not math.isfinite(f):
            self.last_evaluations = evaluations
            return None
        near = (self._AVOID_RADIUS * self.rec_lengthscale) ** 2
        if avoid is not None and f > avoid[1] and float(np.sum((x - avoid[0]) ** 2)) < near:
            self.last_evaluations = evaluations
            return None
        fresh = hessian is None  # H was computed at x
        g, H_here = self.derivatives(2 if fresh else 1)
        H_start = H_here if hessian is None else hessian
        if H_start is None or not all_finite(g, H_start):
            self.last_evaluations = evaluations
            return None
        H: list[list[float]] = H_start
        lengthscale = self.rec_lengthscale
        tol, reuse_size = xtol * lengthscale, reuse * lengthscale
        radius = lengthscale
        while evaluations < max_evaluations:
            p = solve_spd(H, g, 0.0)
            size = math.inf if p is None else math.sqrt(sum(v * v for v in p))
            if p is not None and max(abs(v) for v in p) <= tol:
                self.last_hessian = H
                # the quadratic model's value at the final point
                self.last_evaluations = evaluations
                return x + np.array(p), f + 0.5 * sum(a * b for a, b in zip(g, p)), evaluations
            if p is None or size > radius:  # no Newton step, or one beyond the radius
                p = trust_region_step(H, g, radius)
                size = radius
            predicted = -sum(a * b for a, b in zip(g, p)) - 0.5 * sum(
                p[a] * H[a][b] * p[b] for a in range(self.dim) for b in range(self.dim)
            )
            x_new = x + np.array(p)
            f_new = self.value(x_new, target, prior)
            evaluations += 1
            actual = f - f_new
            # Below f's round-off (~1e-11 relative, see value) the decrease cannot be
            # measured; there a step that reduces the gradient is taken.
            unresolved = predicted <= 1e-9 * (1.0 + abs(f))
            if math.isfinite(f_new) and (
                (predicted > 0.0 and actual >= 1e-4 * predicted) or unresolved
            ):
                keep_hessian = fresh and size <= reuse_size
                g_new, H_computed = self.derivatives(1 if keep_hessian else 2)
                H_new = H if keep_hessian or H_computed is None else H_computed
                if unresolved and max(map(abs, g_new)) > max(map(abs, g)):
                    g_new = [math.nan]  # rejected
                if all_finite(g_new, H_new):
                    x, f, g, H = x_new, f_new, g_new, H_new
                    fresh = not keep_hessian
                    if (
                        avoid is not None
                        and f > avoid[1]
                        and float(np.sum((x - avoid[0]) ** 2)) < near
                    ):
                        self.last_evaluations = evaluations
                        return None  # on its way to the known optimum
                    if actual > 0.75 * predicted and size >= 0.99 * radius:
                        radius = min(2.0 * radius, 4.0 * lengthscale)
                    elif actual < 0.25 * predicted:
                        radius = 0.5 * size
                    continue
            if not fresh:
                # a step from a Hessian of elsewhere failed: get the one at x
                self.value(x, target, prior)
                evaluations += 1
                g, H_computed = self.derivatives(2)
                if H_computed is None:  # not with order 2
                    self.last_evaluations = evaluations
                    return None
                H, fresh = H_computed, True
                continue
            radius = 0.25 * size
            if radius < 1e-3 * tol:
                self.last_evaluations = evaluations
                return None
        self.last_evaluations = evaluations
        return None
