"""The fitted state of a GPDM as one frozen object: what every prediction reads.

:class:`GPDMPosterior` holds the learned latent trajectory, the centred training
poses, the joint weights W, copies of both kernels and the factorisations the
predictive equations of METHOD.md §3 need. It is built once, by
:meth:`GPDM.fit <nao_gpdm.gpdm.GPDM.fit>` or by :func:`nao_gpdm.model_io.load_model`,
and never changes afterwards (its arrays are read-only), so the estimator, the
online filter (:mod:`nao_gpdm.online`) and the model files share it without
reaching into each other's private state.

It also owns the one inference objective (the latent of an observed pose,
METHOD.md §3), with joints that were not observed left out of the likelihood;
the online filter's fast solver and the scipy reference both minimise it.
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.linalg import cho_solve, solve_triangular
from scipy.optimize import minimize

from nao_gpdm.latent_kernels import (
    DynamicsKernel,
    LatentKernel,
    ReconstructionKernel,
    potrf_lower,
)

__all__ = [
    "APPROXIMATIONS",
    "INDUCING_JITTER",
    "GPDMPosterior",
    "InferenceTarget",
    "LatentPrior",
    "SparseGP",
    "check_inducing_index",
    "cholesky",
    "lagged_inputs",
    "dynamics_pairs",
    "first_frames",
]

#: ``(mean, variance)`` of the isotropic Gaussian prior on a latent point.
LatentPrior = tuple[np.ndarray, float]

#: ``GPDM(approximation=...)``: the exact GPs of METHOD.md §3, or both through M inducing
#: points (:mod:`nao_gpdm.sparse`).
APPROXIMATIONS = ("exact", "sparse")
#: Added to the diagonal of a sparse GP's K_ZZ, times its mean diagonal: farthest-point
#: inducing inputs of a smooth trajectory still make K_ZZ nearly singular.
INDUCING_JITTER = 1e-6


def cholesky(K: np.ndarray) -> np.ndarray:
    """Lower Cholesky factor, in place of ``K`` (a writeable Fortran-ordered float64 matrix;
    its upper triangle is left as it was), without holding the GIL
    (:func:`nao_gpdm.latent_kernels.potrf_lower`); returns ``K``.

    Raises:
        numpy.linalg.LinAlgError: ``K`` is not positive definite.
    """
    info = potrf_lower(K)
    if info != 0:
        raise np.linalg.LinAlgError(f"kernel matrix is not positive definite (dpotrf info={info})")
    return K


def _lower_cholesky(K: np.ndarray) -> np.ndarray:
    """The lower Cholesky factor with its upper triangle zeroed (for triangular solves)."""
    return np.tril(cholesky(np.array(K, dtype=float, order="F")))


def _posterior_variance(L: np.ndarray, k: np.ndarray, prior_variance: np.ndarray) -> np.ndarray:
    """``k(x, x) - k^T K^-1 k`` per column of ``k``, through ``L^-1 k`` (``K = L L^T``).

    Not through an explicit K^-1: when the noise is small against the signal (the fit
    drives the reconstruction noise to ~1e-6 of its variance with the joint noise
    floor) K is ill-conditioned (~1e8) and ``k^T (K^-1 k)`` loses the few digits
    ``s`` has (measured 1e-3 relative against 1e-10 this way, on such a model).
    """
    v = solve_triangular(L, k, lower=True, check_finite=False)
    return prior_variance - np.einsum("ij,ij->j", v, v)


def rbf_cross(A: np.ndarray, B: np.ndarray, lengthscale: float) -> np.ndarray:
    """``exp(-|a_i - b_j|^2 / (2 l^2))`` (the unscaled RBF factor of a latent kernel), in
    the expanded form the kernels use, with round-off that would make a distance
    negative clipped."""
    inv_l2 = 1.0 / lengthscale**2
    E = (A * inv_l2) @ B.T
    E -= (0.5 * inv_l2 * np.einsum("ij,ij->i", A, A))[:, None]
    E -= (0.5 * inv_l2 * np.einsum("ij,ij->i", B, B))[None, :]
    np.minimum(E, 0.0, out=E)
    return np.exp(E, out=E)


def dynamics_pairs(
    sequence_lengths: Sequence[int] | np.ndarray, order: int = 1
) -> tuple[np.ndarray, np.ndarray]:
    """Row indices of the dynamics pairs inside each sequence of the stacked latent:
    ``inputs`` (P, order), column j the frame j + 1 steps back, and ``outputs`` (P,),
    so that x[outputs[i]] follows x[inputs[i, 0]], x[inputs[i, 1]], ... No pair
    crosses a sequence boundary (METHOD.md §3; order 2 is §5's second-order model).
    """
    starts = np.cumsum([0, *list(sequence_lengths)[:-1]])
    outputs = np.concatenate(
        [np.arange(s + order, s + n) for s, n in zip(starts, sequence_lengths)]
    ).astype(np.intp)
    inputs = outputs[:, None] - np.arange(1, order + 1)[None, :]
    return inputs, outputs


def first_frames(sequence_lengths: Sequence[int] | np.ndarray, order: int = 1) -> np.ndarray:
    """The frames without a predecessor in the dynamics (the first ``order`` of each
    sequence), which get the isotropic prior N(0, I) instead."""
    starts = np.cumsum([0, *list(sequence_lengths)[:-1]])
    return (starts[:, None] + np.arange(order)[None, :]).ravel().astype(np.intp)


def lagged_inputs(latent: np.ndarray, inputs: np.ndarray) -> np.ndarray:
    """The dynamics GP's input rows ``[x_{t-1}, x_{t-2}, ...]`` (P, order * d)."""
    return latent[inputs].reshape(len(inputs), -1)


def _frozen(array: np.ndarray | Sequence[int], dtype: type = float) -> np.ndarray:
    out: np.ndarray = np.array(array, dtype=dtype, copy=True)
    out.setflags(write=False)
    return out


def check_inducing_index(index: np.ndarray | Sequence[int], n_rows: int) -> np.ndarray:
    """Distinct row indices below ``n_rows``, frozen, sorted.

    Raises:
        ValueError: anything else.
    """
    out = np.asarray(index)
    if (
        out.ndim != 1
        or len(out) == 0
        or not np.issubdtype(out.dtype, np.integer)
        or int(out.min()) < 0
        or int(out.max()) >= n_rows
        or len(np.unique(out)) != len(out)
    ):
        raise ValueError(f"inducing frames must be distinct row indices below {n_rows}")
    return _frozen(np.sort(out), dtype=np.int64)


class InferenceTarget:
    """One observed pose, prepared for the inference objective.

    ``centred`` is the pose minus the training mean, 0 where not observed;
    ``w2o`` the squared joint weights, 0 where not observed; ``n_obs`` the
    number of observed joints (the ``M/2 ln sigma^2`` term counts only those).
    """

    __slots__ = ("centred", "w2o", "n_obs", "observed")

    def __init__(
        self,
        pose: np.ndarray,
        observed: np.ndarray,
        mean: np.ndarray,
        w2: np.ndarray,
        n_obs: int | None = None,
    ) -> None:
        self.observed = observed
        self.n_obs = int(observed.sum()) if n_obs is None else n_obs
        if self.n_obs == len(pose):
            self.centred = pose - mean
            self.w2o = w2
        else:
            self.centred = np.where(observed, pose - mean, 0.0)
            self.w2o = np.where(observed, w2, 0.0)


@dataclass(frozen=True, eq=False)
class SparseGP:
    """One GP through M inducing inputs Z (:mod:`nao_gpdm.sparse`): the DTC predictive
    equations, which are those of the variational bound (Titsias 2009, eq. 6), from
    M x M factors only. With Q = K_XZ K_ZZ^-1 K_ZX and Sigma = K_ZZ + K_ZX K_XZ / s,

        mean(x) = k_Z(x)^T Sigma^-1 K_ZX T / s,
        var(x)  = k(x, x) - k_Z(x)^T (K_ZZ^-1 - Sigma^-1) k_Z(x)   (noise included),

    kept as ``K_ZZ + jitter = Lu Lu^T`` and ``B = I + Lu^-1 K_ZX K_XZ Lu^-T / s = LB
    LB^T``: ``var = k(x, x) - |Lu^-1 k|^2 + |LB^-1 Lu^-1 k|^2``, through triangular
    solves for the reason :func:`_posterior_variance` gives. At Z = X without jitter
    both are the exact GP's.

    Attributes
    ----------
    inducing : (M, q) the inducing inputs Z.
    alpha : (M, D) the mean's weights ``Sigma^-1 K_ZX T / s``: ``mean = k_Z(x)^T alpha``.
    inducing_cholesky : (M, M) Lu.
    bound_cholesky : (M, M) LB.
    """

    inducing: np.ndarray
    alpha: np.ndarray
    inducing_cholesky: np.ndarray
    bound_cholesky: np.ndarray

    @classmethod
    def fit(
        cls,
        kernel: LatentKernel,
        inputs: np.ndarray,
        inducing: np.ndarray,
        targets: np.ndarray,
        jitter: float = INDUCING_JITTER,
    ) -> SparseGP:
        """Factor once, O(N M^2).

        Raises:
            numpy.linalg.LinAlgError: K_ZZ + jitter is not positive definite.
        """
        s = kernel.noise
        m = len(inducing)
        Kuu = kernel.cross(inducing, inducing)
        scale = float(np.mean(Kuu.diagonal()))  # as nao_gpdm.sparse adds it
        Kuu.flat[:: m + 1] += jitter * max(scale, kernel.noise_floor)
        Lu = _lower_cholesky(Kuu)
        V = solve_triangular(Lu, kernel.cross(inducing, inputs), lower=True, check_finite=False)
        LB = _lower_cholesky(np.eye(m) + (V @ V.T) / s)
        c = solve_triangular(LB, V @ targets, lower=True, check_finite=False) / s
        h = solve_triangular(LB, c, lower=True, trans="T", check_finite=False)
        alpha = solve_triangular(Lu, h, lower=True, trans="T", check_finite=False)
        return cls(_frozen(inducing), _frozen(alpha), _frozen(Lu), _frozen(LB))

    def variance(self, k: np.ndarray, prior_variance: np.ndarray) -> np.ndarray:
        """``var`` per column of ``k = k_Z(x)`` (``prior_variance`` = k(x, x) + noise)."""
        v = solve_triangular(self.inducing_cholesky, k, lower=True, check_finite=False)
        w = solve_triangular(self.bound_cholesky, v, lower=True, check_finite=False)
        return prior_variance - np.einsum("ij,ij->j", v, v) + np.einsum("ij,ij->j", w, w)

    def explained_matrix(self) -> np.ndarray:
        """A = K_ZZ^-1 - Sigma^-1 (M x M, symmetric positive semi-definite): ``var = k(x, x)
        - k_Z(x)^T A k_Z(x)``, as the online filter's eigen-directions take it
        (:class:`nao_gpdm.online.FastPosterior`), ``|Lu^-1|^2 - |LB^-1 Lu^-1|^2`` in
        products of the inverse factors."""
        eye = np.eye(len(self.inducing))
        inv_lu = solve_triangular(self.inducing_cholesky, eye, lower=True, check_finite=False)
        inner = solve_triangular(self.bound_cholesky, inv_lu, lower=True, check_finite=False)
        A = inv_lu.T @ inv_lu - inner.T @ inner
        return 0.5 * (A + A.T)

    def explained(self, k: np.ndarray) -> tuple[float, np.ndarray]:
        """For one kernel vector ``k = k_Z(x)``: ``k^T A k`` and ``A k``, A = K_ZZ^-1 -
        Sigma^-1 (what the variance subtracts from k(x, x), and half its gradient in k)."""
        Lu, LB = self.inducing_cholesky, self.bound_cholesky
        v = solve_triangular(Lu, k, lower=True, check_finite=False)
        u = solve_triangular(LB, v, lower=True, check_finite=False)
        back = solve_triangular(LB, u, lower=True, trans="T", check_finite=False)
        Ak = solve_triangular(Lu, v - back, lower=True, trans="T", check_finite=False)
        return float(v @ v) - float(u @ u), Ak

    def predict(self, kernel: LatentKernel, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Mean (n, D) and variance (n,) at the rows of ``x``."""
        k = kernel.cross(self.inducing, x)
        return k.T @ self.alpha, self.variance(k, kernel.diag(x))


@dataclass(frozen=True, eq=False)
class GPDMPosterior:
    """Everything a fitted GPDM predicts from (METHOD.md §3), read-only.

    Build it with :meth:`from_fit`; the derived fields are computed there.

    Attributes
    ----------
    latent : (N, d) learned latent trajectory, sequences stacked.
    centred_poses : (N, M) training poses minus ``mean``.
    mean : (M,) training mean pose.
    weights : (M,) joint weights W.
    sequence_lengths : (S,) frames of each training sequence.
    reconstruction_kernel, dynamics_kernel : copies of the fitted kernels.
    noise_floor : lower bound of every predictive variance.
    dynamics_order : 1 (x_t from x_{t-1}, METHOD.md §3) or 2 (from x_{t-1}, x_{t-2}).
    dynamics_inputs : (P, order * d) the dynamics GP's inputs, newest lag first.
    dynamics_outputs : (P, d) the latent point each input row is followed by.
    reconstruction_cholesky : (N, N) lower Cholesky factor of K_Y (None when sparse).
    reconstruction_alpha : (N, M) K_Y^-1 Y (None when sparse).
    dynamics_cholesky : (P, P) lower Cholesky factor of K_X (None when sparse).
    dynamics_alpha : (P, d) K_X^-1 X_out (None when sparse).
    step_variance : mean squared latent step per dimension (the online filter's
        prior adds it; see :meth:`nao_gpdm.gpdm.GPDM.infer_latent`).
    reconstruction_inducing : (M,) for a sparse posterior, the frames (rows of
        ``latent``) that are the reconstruction GP's inducing inputs; else None.
    dynamics_inducing : (M,) the same for the dynamics GP (rows of the dynamics pairs).
    reconstruction_sparse, dynamics_sparse : the two :class:`SparseGP` (None if exact).
    inducing_jitter : the sparse GPs' jitter (:data:`INDUCING_JITTER`).
    """

    latent: np.ndarray
    centred_poses: np.ndarray
    mean: np.ndarray
    weights: np.ndarray
    sequence_lengths: np.ndarray
    reconstruction_kernel: ReconstructionKernel
    dynamics_kernel: DynamicsKernel
    noise_floor: float
    dynamics_order: int
    dynamics_inputs: np.ndarray
    dynamics_outputs: np.ndarray
    reconstruction_cholesky: np.ndarray | None
    reconstruction_alpha: np.ndarray | None
    dynamics_cholesky: np.ndarray | None
    dynamics_alpha: np.ndarray | None
    step_variance: float
    reconstruction_inducing: np.ndarray | None = None
    dynamics_inducing: np.ndarray | None = None
    reconstruction_sparse: SparseGP | None = None
    dynamics_sparse: SparseGP | None = None
    inducing_jitter: float = INDUCING_JITTER

    @classmethod
    def from_fit(
        cls,
        latent: np.ndarray,
        centred_poses: np.ndarray,
        mean: np.ndarray,
        weights: np.ndarray,
        sequence_lengths: Sequence[int] | np.ndarray,
        reconstruction_kernel: ReconstructionKernel,
        dynamics_kernel: DynamicsKernel,
        noise_floor: float,
        dynamics_order: int = 1,
        reconstruction_inducing: np.ndarray | None = None,
        dynamics_inducing: np.ndarray | None = None,
        inducing_jitter: float = INDUCING_JITTER,
    ) -> GPDMPosterior:
        """Factor the kernel matrices of a fitted state once; every prediction reuses them.

        With ``reconstruction_inducing`` and ``dynamics_inducing`` (the inducing frames
        of a sparse fit, both or neither) the posterior is sparse: two
        :class:`SparseGP` instead of the N x N factors.

        Raises:
            ValueError: arrays whose shapes disagree, or that hold NaN or inf; inducing
                indices that are not distinct rows, or only one of the two.
            numpy.linalg.LinAlgError: a kernel matrix that is not positive definite.
        """
        latent = _frozen(latent)
        centred_poses = _frozen(centred_poses)
        lengths = _frozen(sequence_lengths, dtype=np.int64)
        n_frames = centred_poses.shape[0]
        if latent.ndim != 2 or latent.shape[0] != n_frames or int(lengths.sum()) != n_frames:
            raise ValueError("latent, poses and sequence lengths disagree in size")
        mean, weights = _frozen(mean), _frozen(weights)
        if mean.shape != (centred_poses.shape[1],) or weights.shape != mean.shape:
            raise ValueError("mean and weights must have one entry per joint")
        for name, array in (("latent", latent), ("poses", centred_poses), ("weights", weights)):
            if not np.all(np.isfinite(array)):
                raise ValueError(f"{name} contains NaN or inf")
        rec, dyn = copy.deepcopy(reconstruction_kernel), copy.deepcopy(dynamics_kernel)
        if dynamics_order not in (1, 2) or np.any(lengths <= dynamics_order):
            raise ValueError(
                f"dynamics order {dynamics_order} needs sequences longer than that, "
                f"got lengths {lengths.tolist()}"
            )
        in_index, out_index = dynamics_pairs(lengths, dynamics_order)
        inputs, dynamics_outputs = lagged_inputs(latent, in_index), latent[out_index]
        steps = dynamics_outputs - latent[in_index[:, 0]]
        if (reconstruction_inducing is None) != (dynamics_inducing is None):
            raise ValueError("a sparse posterior needs the inducing frames of both GPs")
        state: dict[str, Any] = dict(
            latent=latent,
            centred_poses=centred_poses,
            mean=mean,
            weights=weights,
            sequence_lengths=lengths,
            reconstruction_kernel=rec,
            dynamics_kernel=dyn,
            noise_floor=float(noise_floor),
            dynamics_order=int(dynamics_order),
            dynamics_inputs=_frozen(inputs),
            dynamics_outputs=_frozen(dynamics_outputs),
            step_variance=float(np.mean(steps**2)),
        )
        if reconstruction_inducing is not None and dynamics_inducing is not None:
            rec_index = check_inducing_index(reconstruction_inducing, n_frames)
            dyn_index = check_inducing_index(dynamics_inducing, len(out_index))
            jitter = float(inducing_jitter)
            return cls(
                **state,
                reconstruction_cholesky=None,
                reconstruction_alpha=None,
                dynamics_cholesky=None,
                dynamics_alpha=None,
                reconstruction_inducing=rec_index,
                dynamics_inducing=dyn_index,
                reconstruction_sparse=SparseGP.fit(
                    rec, latent, latent[rec_index], centred_poses, jitter
                ),
                dynamics_sparse=SparseGP.fit(
                    dyn, inputs, inputs[dyn_index], dynamics_outputs, jitter
                ),
                inducing_jitter=jitter,
            )
        rec_chol = _lower_cholesky(rec.gram(latent).K)
        dyn_chol = _lower_cholesky(dyn.gram(inputs).K)
        return cls(
            **state,
            reconstruction_cholesky=_frozen(rec_chol),
            reconstruction_alpha=_frozen(cho_solve((rec_chol, True), centred_poses)),
            dynamics_cholesky=_frozen(dyn_chol),
            dynamics_alpha=_frozen(cho_solve((dyn_chol, True), dynamics_outputs)),
        )

    # -- sizes ------------------------------------------------------------------------------
    @property
    def approximation(self) -> str:
        """``"sparse"`` (:class:`SparseGP` for both GPs) or ``"exact"`` (N x N factors)."""
        return "exact" if self.reconstruction_sparse is None else "sparse"

    @property
    def n_frames(self) -> int:
        return int(self.latent.shape[0])

    @property
    def n_joints(self) -> int:
        return int(self.centred_poses.shape[1])

    @property
    def n_components(self) -> int:
        return int(self.latent.shape[1])

    # -- predictive equations (METHOD.md §3) --------------------------------------------------
    @property
    def state_dim(self) -> int:
        """Length of a dynamics state ``[x_t, x_{t-1}, ...]`` (order * d)."""
        return self.dynamics_order * self.n_components

    def dynamics_state(self, recent: np.ndarray) -> np.ndarray:
        """The dynamics input ``[x_t, x_{t-1}, ...]`` from the last latent points
        ``recent`` (oldest first, as in time); with fewer points than the order the
        oldest is repeated (the motion taken as at rest)."""
        recent = np.atleast_2d(np.asarray(recent, dtype=float))
        order = self.dynamics_order
        rows = [recent[max(len(recent) - 1 - j, 0)] for j in range(order)]
        return np.concatenate(rows)

    def predict_next_latent(self, latent: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Mean mu_X(x) and isotropic variance sigma_X^2(x) of the next latent, for rows
        ``x`` of dynamics states (:meth:`dynamics_state`; the latent point itself for
        the first-order model)."""
        dyn = self.dynamics_kernel
        if self.dynamics_sparse is not None:
            mean, var = self.dynamics_sparse.predict(dyn, latent)
            return mean, np.maximum(var, self.noise_floor)
        chol, alpha = self.dynamics_cholesky, self.dynamics_alpha
        assert chol is not None and alpha is not None  # exact
        k = dyn.cross(self.dynamics_inputs, latent)
        mean = k.T @ alpha
        var = _posterior_variance(chol, k, dyn.diag(latent))
        return mean, np.maximum(var, self.noise_floor)

    def latent_to_pose(self, latent: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Restored poses y(x) and per-joint variances sigma_Y^2(x) / w_m^2, for rows ``x``."""
        rec = self.reconstruction_kernel
        if self.reconstruction_sparse is not None:
            restored, var = self.reconstruction_sparse.predict(rec, latent)
            pose = self.mean + restored
        else:
            chol, alpha = self.reconstruction_cholesky, self.reconstruction_alpha
            assert chol is not None and alpha is not None  # exact
            k = rec.cross(self.latent, latent)
            pose = self.mean + k.T @ alpha
            var = _posterior_variance(chol, k, rec.diag(latent))
        var = np.maximum(var, self.noise_floor)[:, None] / self.weights**2
        return pose, var

    def dynamics_prior(self, previous_state: np.ndarray) -> LatentPrior:
        """The inference prior given the previous dynamics state: ``N(mu_X(x),
        sigma_X^2(x) + step_variance)`` (see :meth:`nao_gpdm.gpdm.GPDM.infer_latent`
        for why the step variance is added)."""
        mean, var = self.predict_next_latent(np.atleast_2d(previous_state))
        return mean[0], float(var[0]) + self.step_variance

    # -- inference of the latent of an observed pose ------------------------------------------
    def target(self, pose: np.ndarray, observed: np.ndarray | None = None) -> InferenceTarget:
        """``pose`` (model joint order; NaN or ``observed`` False = not observed) prepared
        for :meth:`inference_objective`."""
        pose = np.asarray(pose, dtype=float)
        if observed is None:
            observed = np.isfinite(pose)
        return InferenceTarget(pose, observed, self.mean, self.weights**2)

    def inference_objective(
        self, target: InferenceTarget, prior: LatentPrior | None = None
    ) -> Callable[[np.ndarray], tuple[float, np.ndarray]]:
        """f(x) and its gradient: the negative log posterior of a latent point x given
        the observed joints of ``target`` (METHOD.md §3),

            f(x) = sum_obs w_m^2 (y_m - y_m(x))^2 / (2 s) + n_obs/2 ln s [+ |x - mu|^2 / (2 v)],

        s = sigma_Y^2(x), with ``prior = (mu, v)`` when a previous latent is known.
        """
        rec = self.reconstruction_kernel
        inv_l2 = 1.0 / rec.lengthscale**2
        k_self = rec.variance + rec.noise
        w2o, centred, n_obs = target.w2o, target.centred, target.n_obs
        floor = self.noise_floor
        sparse = self.reconstruction_sparse
        X: np.ndarray
        alpha: np.ndarray
        # explained(k) = (k^T A k, A k) with A = K_Y^-1 (exact) or K_ZZ^-1 - Sigma^-1
        # (sparse, k = k_Z(x)): s = k(x, x) - k^T A k.
        explained: Callable[[np.ndarray], tuple[float, np.ndarray]]
        if sparse is not None:
            X, alpha = sparse.inducing, sparse.alpha
            explained = sparse.explained
        else:
            chol, exact_alpha = self.reconstruction_cholesky, self.reconstruction_alpha
            assert chol is not None and exact_alpha is not None  # exact
            X, alpha = self.latent, exact_alpha

            def explained(k: np.ndarray) -> tuple[float, np.ndarray]:
                v = solve_triangular(chol, k, lower=True, check_finite=False)
                Kk = solve_triangular(chol, v, lower=True, trans="T", check_finite=False)
                return float(v @ v), Kk

        def f(x: np.ndarray) -> tuple[float, np.ndarray]:
            diff = X - x
            k = rec.variance * np.exp(-0.5 * inv_l2 * np.einsum("ij,ij->i", diff, diff))
            J = diff * (k * inv_l2)[:, None]  # dk/dx
            quad, Kk = explained(k)
            s = max(k_self - quad, floor)
            r = centred - k @ alpha
            q = float(np.sum(w2o * r * r))
            value = 0.5 * q / s + 0.5 * n_obs * np.log(s)
            ds = -2.0 * (Kk @ J)
            grad = -((w2o * r) @ (alpha.T @ J)) / s + (0.5 * n_obs / s - 0.5 * q / s**2) * ds
            if prior is not None:
                dx = x - prior[0]
                value += 0.5 * float(dx @ dx) / prior[1]
                grad = grad + dx / prior[1]
            return value, grad

        return f

    def nearest_training_latent(self, target: InferenceTarget) -> np.ndarray:
        """The training latent whose pose is nearest to the target's observed joints
        (weighted by W)."""
        diff = self.centred_poses - target.centred
        return self.latent[np.argmin(np.einsum("ij,ij,j->i", diff, diff, target.w2o))]

    def reference_infer(
        self, target: InferenceTarget, prior: LatentPrior | None = None
    ) -> np.ndarray:
        """The latent of one pose by scipy's L-BFGS-B on :meth:`inference_objective`,
        from the nearest training latent (and, with a prior, from its mean), keeping
        the best finite optimum: the reference the online filter is tested against."""
        nearest = self.nearest_training_latent(target)
        starts = [nearest] if prior is None else [prior[0], nearest]
        f = self.inference_objective(target, prior)
        best_x, best_f = np.array(starts[0], dtype=float), np.inf
        for start in starts:
            result = minimize(f, start, jac=True, method="L-BFGS-B", options={"maxiter": 50})
            if np.isfinite(result.fun) and np.all(np.isfinite(result.x)) and result.fun < best_f:
                best_x, best_f = np.array(result.x, dtype=float), float(result.fun)
        return best_x
