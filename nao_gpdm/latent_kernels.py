"""Kernels on latent points for the GPDM (METHOD.md §3), with analytic gradients.

Two kernels, in the GPflow/GPy manner: small objects that own their
hyper-parameters, build their Gram matrix and back-propagate ``dL/dK`` to their
parameters and to the latent points. The model (:mod:`nao_gpdm.gpdm`) never
looks inside them.

* :class:`ReconstructionKernel` (eq. 10): ``beta1 exp(-|x-x'|^2 / (2 beta2^2)) + beta3 delta``
* :class:`DynamicsKernel` (eq. 12): ``alpha1 exp(-|x-x'|^2 / (2 alpha2^2)) + alpha3 x.x' + alpha4 delta``

Hyper-parameters are positive. The optimiser sees ``theta = ln(value - floor)``
(the floor keeps noise variances away from 0, METHOD.md §3); the objective stays
the MAP objective in the values themselves. The priors follow Wang's GPDM code:
``p(theta) ~ 1/theta`` on variances, on *inverse* widths and on *inverse* noise
variances, which adds ``power * ln(value)`` to the negative log posterior with
power +1 for a variance, -2 for a width and -1 for a noise variance.

Speed matters: one evaluation of the GPDM objective builds, factors and inverts
two N x N matrices, and everything else here is kept to a handful of passes over
them. Matrices are handled as Fortran-ordered arrays of which only the lower
triangle is meaningful after LAPACK has touched them; symmetric BLAS routines
(``dsymm``) read that triangle directly, so no matrix is ever symmetrised.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import blas

NOISE_FLOOR = 1e-6


@dataclass
class KernelTerms:
    """What :meth:`LatentKernel.gram` computed, kept for :meth:`LatentKernel.backprop`."""

    K: np.ndarray  # full Gram matrix incl. noise, Fortran order (symmetric)
    rbf: np.ndarray  # exp(-|x-x'|^2 / (2 l^2)), unscaled, Fortran order


class LatentKernel:
    """RBF (+ optional linear) + white-noise kernel on latent points.

    Parameters are given by value; ``fixed`` names parameters the optimiser may
    not move (the reconstruction kernel's variance, which W absorbs).
    """

    names: tuple[str, ...] = ()
    prior_powers: tuple[float, ...] = ()
    has_linear: bool = False
    #: index of each role in ``names``
    _variance = 0
    _lengthscale = 1
    _noise = -1

    def __init__(
        self, values: dict[str, float], fixed: tuple[str, ...] = (), noise_floor=NOISE_FLOOR
    ):
        unknown = set(values) - set(self.names)
        if unknown:
            raise ValueError(f"{type(self).__name__}: unknown hyper-parameters {sorted(unknown)}")
        missing = set(self.names) - set(values)
        if missing:
            raise ValueError(f"{type(self).__name__}: missing hyper-parameters {sorted(missing)}")
        self.noise_floor = float(noise_floor)
        self.floors = np.zeros(len(self.names))
        self.floors[self._noise] = self.noise_floor
        self.values = np.array([float(values[n]) for n in self.names])
        bad = [
            n
            for n, v, f in zip(self.names, self.values, self.floors)
            if not (v > f and np.isfinite(v))
        ]
        if bad:
            raise ValueError(
                f"{type(self).__name__}: hyper-parameters must be finite and above their floor: {bad}"
            )
        self.fixed = tuple(fixed)
        self.free = np.array([n not in self.fixed for n in self.names])

    # -- parameters -----------------------------------------------------------------
    @property
    def n_free(self) -> int:
        return int(self.free.sum())

    def get_free_log_params(self) -> np.ndarray:
        return np.log(self.values[self.free] - self.floors[self.free])

    def set_free_log_params(self, theta: np.ndarray) -> None:
        values = self.values.copy()
        values[self.free] = self.floors[self.free] + np.exp(theta)
        self.values = values

    def as_dict(self) -> dict[str, float]:
        return {n: float(v) for n, v in zip(self.names, self.values)}

    @property
    def variance(self) -> float:
        return float(self.values[self._variance])

    @property
    def lengthscale(self) -> float:
        return float(self.values[self._lengthscale])

    @property
    def noise(self) -> float:
        return float(self.values[self._noise])

    @property
    def linear(self) -> float:
        return 0.0

    def log_prior(self) -> tuple[float, np.ndarray]:
        """``sum power * ln(value)`` and its gradient w.r.t. the free log-parameters."""
        powers = np.asarray(self.prior_powers)
        value = float(np.sum(powers * np.log(self.values)))
        dtheta = powers / self.values * (self.values - self.floors)
        return value, dtheta[self.free]

    # -- matrices -------------------------------------------------------------------
    def _scaled_sqdist_exp(self, A: np.ndarray, B: np.ndarray) -> np.ndarray:
        inv_l2 = 1.0 / self.lengthscale**2
        half_a = 0.5 * inv_l2 * np.einsum("ij,ij->i", A, A)
        half_b = 0.5 * inv_l2 * np.einsum("ij,ij->i", B, B)
        # -|a-b|^2/(2l^2) = a.b/l^2 - |a|^2/(2l^2) - |b|^2/(2l^2); clip the
        # round-off that would make a distance negative.
        E = (A * inv_l2) @ B.T
        E -= half_a[:, None]
        E -= half_b[None, :]
        np.minimum(E, 0.0, out=E)
        return np.exp(E, out=E)

    def gram(self, X: np.ndarray) -> KernelTerms:
        """Gram matrix of the rows of ``X`` (noise on the diagonal)."""
        # X X^T is symmetric, so its transpose is a free Fortran-ordered copy.
        rbf = self._scaled_sqdist_exp(X, X).T
        K = rbf * self.variance
        if self.has_linear:
            K += (X * self.linear) @ X.T
        K.flat[:: K.shape[0] + 1] += self.noise
        return KernelTerms(K=np.asfortranarray(K), rbf=rbf)

    def cross(self, A: np.ndarray, B: np.ndarray) -> np.ndarray:
        """Noise-free cross-covariance ``k(A_i, B_j)``."""
        K = self._scaled_sqdist_exp(np.atleast_2d(A), np.atleast_2d(B)) * self.variance
        if self.has_linear:
            K += (np.atleast_2d(A) * self.linear) @ np.atleast_2d(B).T
        return K

    def diag(self, B: np.ndarray) -> np.ndarray:
        """``k(b, b)`` for each row of ``B``, noise included (a new point's variance)."""
        B = np.atleast_2d(B)
        out = np.full(B.shape[0], self.variance + self.noise)
        if self.has_linear:
            out += self.linear * np.einsum("ij,ij->i", B, B)
        return out

    def backprop(
        self, terms: KernelTerms, G: np.ndarray, X: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Chain ``G = dL/dK`` (symmetric; only its lower triangle is read) to the
        free log-parameters and to ``X``. ``G`` is overwritten."""
        n, d = X.shape
        inv_l2 = 1.0 / self.lengthscale**2
        g_diag = G.diagonal().copy()
        # [X, 1] so that one symmetric product gives both G X and G 1.
        X1 = np.empty((n, d + 1), order="F")
        X1[:, :d] = X
        X1[:, d] = 1.0
        dvalues = np.zeros(len(self.names))
        dX = np.zeros_like(X)
        if self.has_linear:
            GX = blas.dsymm(1.0, G, X1[:, :d], side=0, lower=1)
            dvalues[2] = np.sum(GX * X)
            dX += 2.0 * self.linear * GX
        # P = G (.) rbf, in place; the upper triangle is junk and is never read.
        P = np.multiply(G, terms.rbf, out=G)
        PX1 = blas.dsymm(1.0, P, X1, side=0, lower=1)
        PX, P1 = PX1[:, :d], PX1[:, d]
        # sum_ij P_ij |x_i - x_j|^2 = 2 sum_i |x_i|^2 (P1)_i - 2 sum_i x_i.(PX)_i
        sq = np.einsum("ij,ij->i", X, X)
        p_dist = 2.0 * (sq @ P1) - 2.0 * np.sum(X * PX)
        dvalues[self._variance] = np.sum(P1)
        dvalues[self._lengthscale] = self.variance * p_dist * inv_l2 / self.lengthscale
        dvalues[self._noise] = np.sum(g_diag)
        # d k_ij / d x_i = -k_ij (x_i - x_j) / l^2, counted for (i, j) and (j, i)
        dX -= (2.0 * self.variance * inv_l2) * (X * P1[:, None] - PX)
        dtheta = dvalues * (self.values - self.floors)
        return dtheta[self.free], dX


class ReconstructionKernel(LatentKernel):
    """k_Y (eq. 10): RBF + white noise. ``beta1`` is fixed at 1 by the GPDM (W absorbs it)."""

    names = ("beta1", "beta2", "beta3")
    prior_powers = (1.0, -2.0, -1.0)
    _variance, _lengthscale, _noise = 0, 1, 2

    def __init__(
        self,
        beta1: float = 1.0,
        beta2: float = 1.0,
        beta3: float = float(np.exp(-1.0)),
        fixed: tuple[str, ...] = ("beta1",),
        noise_floor: float = NOISE_FLOOR,
    ):
        super().__init__(dict(beta1=beta1, beta2=beta2, beta3=beta3), fixed, noise_floor)


class DynamicsKernel(LatentKernel):
    """k_X (eq. 12): RBF + linear + white noise."""

    names = ("alpha1", "alpha2", "alpha3", "alpha4")
    prior_powers = (1.0, -2.0, 1.0, -1.0)
    has_linear = True
    _variance, _lengthscale, _noise = 0, 1, 3

    def __init__(
        self,
        alpha1: float = 0.9,
        alpha2: float = 1.0,
        alpha3: float = 0.1,
        alpha4: float = float(np.exp(-1.0)),
        fixed: tuple[str, ...] = (),
        noise_floor: float = NOISE_FLOOR,
    ):
        super().__init__(
            dict(alpha1=alpha1, alpha2=alpha2, alpha3=alpha3, alpha4=alpha4), fixed, noise_floor
        )

    @property
    def linear(self) -> float:
        return float(self.values[2])
