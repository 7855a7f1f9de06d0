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

The LAPACK/BLAS calls on those matrices (:func:`potrf_lower`, :func:`potrs_lower`,
:func:`potri_lower`, :func:`syrk_lower`, :func:`symm_lower`) release the GIL, so the
GPDM objective can build and factor its two kernel matrices in two threads at once
(``GPDM(threads=2)``). scipy's ``scipy.linalg.lapack``/``blas`` wrappers hold the GIL
for the whole call (measured here: two threads each running dpotrf + dpotri on a
500 x 500 matrix finish at 0.8-0.95x the speed of one thread running both); these
functions call the very same routines of scipy's OpenBLAS through the function
pointers ``scipy.linalg.cython_lapack``/``cython_blas`` export, by ctypes, which
releases the GIL - same routine, same arguments, so the same bits.
"""

from __future__ import annotations

import ctypes
import functools
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.linalg import cython_blas, cython_lapack

NOISE_FLOOR = 1e-6


# -- LAPACK and BLAS without the GIL --------------------------------------------------------
_capsule_name = ctypes.PYFUNCTYPE(ctypes.c_char_p, ctypes.py_object)(
    ("PyCapsule_GetName", ctypes.pythonapi)
)
_capsule_pointer = ctypes.PYFUNCTYPE(ctypes.c_void_p, ctypes.py_object, ctypes.c_char_p)(
    ("PyCapsule_GetPointer", ctypes.pythonapi)
)
_LOWER = ctypes.c_char(b"L")
_NO_TRANS = ctypes.c_char(b"N")
_LEFT = ctypes.c_char(b"L")


@functools.cache
def _routine(library: str, name: str, n_args: int) -> Callable[..., None]:
    """A Fortran-convention routine (every argument a pointer) as a GIL-releasing ctypes
    function (CFUNCTYPE, not PYFUNCTYPE: ctypes drops the GIL around the call)."""
    module = {"lapack": cython_lapack, "blas": cython_blas}[library]
    capsule = module.__pyx_capi__[name]
    pointer = _capsule_pointer(capsule, _capsule_name(capsule))
    return ctypes.CFUNCTYPE(None, *([ctypes.c_void_p] * n_args))(pointer)


def _fortran_matrix(a: np.ndarray, name: str) -> ctypes.c_int:
    """The leading dimension of ``a``, after checking LAPACK may read and write it in place."""
    if a.dtype != np.float64 or a.ndim != 2 or not a.flags.f_contiguous or not a.flags.writeable:
        raise ValueError(f"{name} must be a writeable Fortran-ordered float64 matrix")
    return ctypes.c_int(max(a.shape[0], 1))


def potrf_lower(a: np.ndarray) -> int:
    """dpotrf: ``a`` (n x n, Fortran) becomes its lower Cholesky factor in place (the upper
    triangle is left as it was); returns LAPACK's ``info`` (0: success)."""
    lda = _fortran_matrix(a, "a")
    n, info = ctypes.c_int(a.shape[0]), ctypes.c_int(0)
    _routine("lapack", "dpotrf", 5)(
        ctypes.byref(_LOWER), ctypes.byref(n), a.ctypes.data, ctypes.byref(lda), ctypes.byref(info)
    )
    return info.value


def potri_lower(factor: np.ndarray) -> int:
    """dpotri: the lower Cholesky ``factor`` becomes the lower triangle of the inverse of
    the matrix it factors, in place; returns ``info``."""
    lda = _fortran_matrix(factor, "factor")
    n, info = ctypes.c_int(factor.shape[0]), ctypes.c_int(0)
    _routine("lapack", "dpotri", 5)(
        ctypes.byref(_LOWER),
        ctypes.byref(n),
        factor.ctypes.data,
        ctypes.byref(lda),
        ctypes.byref(info),
    )
    return info.value


def potrs_lower(factor: np.ndarray, b: np.ndarray) -> np.ndarray:
    """dpotrs: ``K^-1 b`` from the lower Cholesky ``factor`` of K, as a new Fortran array.

    Raises:
        ValueError: LAPACK reported an illegal argument.
    """
    lda = _fortran_matrix(factor, "factor")
    out = np.array(b, dtype=np.float64, order="F")
    ldb = _fortran_matrix(out, "b")
    n, nrhs, info = ctypes.c_int(factor.shape[0]), ctypes.c_int(out.shape[1]), ctypes.c_int(0)
    _routine("lapack", "dpotrs", 8)(
        ctypes.byref(_LOWER),
        ctypes.byref(n),
        ctypes.byref(nrhs),
        factor.ctypes.data,
        ctypes.byref(lda),
        out.ctypes.data,
        ctypes.byref(ldb),
        ctypes.byref(info),
    )
    if info.value != 0:
        raise ValueError(f"dpotrs: illegal argument (info={info.value})")
    return out


def syrk_lower(alpha: float, a: np.ndarray, beta: float, c: np.ndarray) -> np.ndarray:
    """dsyrk: the lower triangle of ``c`` becomes ``alpha a a^T + beta c``, in place; returns ``c``."""
    lda, ldc = _fortran_matrix(a, "a"), _fortran_matrix(c, "c")
    n, k = ctypes.c_int(c.shape[0]), ctypes.c_int(a.shape[1])
    _routine("blas", "dsyrk", 10)(
        ctypes.byref(_LOWER),
        ctypes.byref(_NO_TRANS),
        ctypes.byref(n),
        ctypes.byref(k),
        ctypes.byref(ctypes.c_double(alpha)),
        a.ctypes.data,
        ctypes.byref(lda),
        ctypes.byref(ctypes.c_double(beta)),
        c.ctypes.data,
        ctypes.byref(ldc),
    )
    return c


def symm_lower(alpha: float, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """dsymm: ``alpha A b`` for the symmetric A whose lower triangle ``a`` holds, as a new
    Fortran array (``b`` must be Fortran-ordered)."""
    lda, ldb = _fortran_matrix(a, "a"), _fortran_matrix(b, "b")
    out = np.zeros(b.shape, order="F")
    ldc = _fortran_matrix(out, "c")
    m, n = ctypes.c_int(b.shape[0]), ctypes.c_int(b.shape[1])
    _routine("blas", "dsymm", 12)(
        ctypes.byref(_LEFT),
        ctypes.byref(_LOWER),
        ctypes.byref(m),
        ctypes.byref(n),
        ctypes.byref(ctypes.c_double(alpha)),
        a.ctypes.data,
        ctypes.byref(lda),
        b.ctypes.data,
        ctypes.byref(ldb),
        ctypes.byref(ctypes.c_double(0.0)),
        out.ctypes.data,
        ctypes.byref(ldc),
    )
    return out


@dataclass
class KernelTerms:
    """What :meth:`LatentKernel.gram` computed, kept for :meth:`LatentKernel.backprop`."""

    # Fortran order, lower triangles (see LatentKernel.gram):
    K: np.ndarray  # the Gram matrix incl. noise
    rbf: np.ndarray  # exp(-|x-x'|^2 / (2 l^2)), unscaled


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
    #: Columns per block of :meth:`gram` (64 x 500 float64 temporaries: 256 kB).
    GRAM_BLOCK = 64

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

    @property
    def free_noise_position(self) -> int | None:
        """The noise variance's index among the free log-parameters (None when fixed)."""
        noise = self._noise % len(self.names)
        return int(np.sum(self.free[:noise])) if self.free[noise] else None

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

    def gram(self, X: np.ndarray, out: KernelTerms | None = None) -> KernelTerms:
        """Gram matrix of the rows of ``X`` (noise on the diagonal): its lower triangle.

        Everything that reads it (LAPACK's lower factorisations, ``dsymm``, ``eigh``) reads
        the lower triangle only, so only that is computed, about half the exponentials;
        above the diagonal the arrays hold zeros, or the symmetric values within a block
        of the diagonal. Built in blocks of :attr:`GRAM_BLOCK` columns, each computed
        transposed (C order is the Fortran block) so that the temporaries stay in cache
        and every write is contiguous; measured here on 500 points, 0.7x the time of the
        full matrix for the reconstruction kernel and 0.35x for the dynamics kernel,
        whose linear term a full product had added across memory layouts.

        ``out``: the terms of an earlier call on as many points, whose arrays are reused
        (what routines here leave above the diagonal stays finite and is never read). A
        500-point objective evaluation allocated ~8 MB of fresh matrices, and the pages
        the allocator handed back and took again cost it a quarter of its time (measured:
        21 -> 15 ms of CPU per evaluation with the allocator told to keep them).
        """
        n = len(X)
        inv_l2 = 1.0 / self.lengthscale**2
        half = 0.5 * inv_l2 * np.einsum("ij,ij->i", X, X)
        scaled = X * inv_l2
        linear = X * self.linear if self.has_linear else None
        if out is not None and out.K.shape == (n, n):
            K, rbf = out.K, out.rbf
        else:
            K, rbf = np.zeros((n, n), order="F"), np.zeros((n, n), order="F")
        for start in range(0, n, self.GRAM_BLOCK):
            stop = min(start + self.GRAM_BLOCK, n)
            # columns start:stop from the diagonal down, as their transpose
            E = scaled[start:stop] @ X[start:].T
            E -= half[start:stop, None]
            E -= half[None, start:]
            np.minimum(E, 0.0, out=E)  # round-off that would make a distance negative
            np.exp(E, out=E)
            rbf[start:, start:stop] = E.T
            E *= self.variance
            if linear is not None:
                # (x_i alpha3) . x_j for row i, column j, as the full product rounds it
                E += (linear[start:] @ X[start:stop].T).T
            K[start:, start:stop] = E.T
        K.flat[:: n + 1] += self.noise
        return KernelTerms(K=K, rbf=rbf)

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
            GX = symm_lower(1.0, G, X1[:, :d])
            dvalues[2] = np.sum(GX * X)
            dX += 2.0 * self.linear * GX
        # P = G (.) rbf, in place; the upper triangle is junk and is never read.
        P = np.multiply(G, terms.rbf, out=G)
        PX1 = symm_lower(1.0, P, X1)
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
