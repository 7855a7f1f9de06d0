"""Gaussian Process Dynamical Model and its balanced variant (METHOD.md §3).

:class:`GPDM` is a scikit-learn style estimator: parameters in ``__init__``,
``fit(poses)`` learns the latent trajectory ``latent_`` and the kernels, and the
prediction methods map between joint space and latent space:

* :meth:`GPDM.predict_next_latent` - the dynamics' mean and variance,
* :meth:`GPDM.latent_to_pose` - the pose (and per-joint variance) of a latent point,
* :meth:`GPDM.rollout` - the mean trajectory from a start point (paper §7),
* :meth:`GPDM.infer_latent` / :meth:`GPDM.transform` - latent of observed poses,
* :meth:`GPDM.predict_next` / :meth:`GPDM.predict_ahead` - one- and k-step prediction
  in joint space, aligned like :mod:`nao_gpdm.baselines` (row t predicts t+k).

The objective, its gradient and Algorithm 3's loop are in :class:`GPDMObjective`
and :meth:`GPDM.fit`.
"""

from __future__ import annotations

import contextlib
import copy
import logging
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import Executor, ThreadPoolExecutor
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from scipy.linalg import lapack
from scipy.optimize import minimize

from nao_gpdm.base import ParamsMixin
from nao_gpdm.exceptions import NotFittedError
from nao_gpdm.latent_kernels import (
    NOISE_FLOOR,
    DynamicsKernel,
    KernelTerms,
    ReconstructionKernel,
    potri_lower,
    potrs_lower,
    syrk_lower,
)
from nao_gpdm.metrics import as_sequences
from nao_gpdm.posterior import (
    APPROXIMATIONS,
    INDUCING_JITTER,
    GPDMPosterior,
    cholesky,
    dynamics_pairs,
    first_frames,
    lagged_inputs,
)
from nao_gpdm.validation import check_choice, check_int

if TYPE_CHECKING:  # the online package imports nothing of this module at run time
    from nao_gpdm.correction import StackedCorrection
    from nao_gpdm.online import FastPosterior, LatentFilter

log = logging.getLogger(__name__)

#: scipy's optimisers, and ``"L-BFGS-B-bounded"``: L-BFGS-B on ln(noise) of each free noise
#: variance, bounded below at the noise floor (see :meth:`GPDMObjective.noise_entries`).
OPTIMIZERS = ("L-BFGS-B", "L-BFGS-B-bounded", "CG", "BFGS")
BOUNDED_OPTIMIZER = "L-BFGS-B-bounded"
DYNAMICS_ORDERS = (1, 2)
#: How the dynamics kernel's hyper-parameters are fitted (``GPDM(dynamics_schedule=...)``).
DYNAMICS_SCHEDULES = ("free", "fixed", "anneal")
#: ``GPDM(threads=...)``: the objective's two GP terms in one thread or in two.
THREADS = (1, 2)
#: ``GPDM(n_restarts=...)``: each restart starts from the initial latent plus Gaussian
#: noise of this many of its standard deviations per dimension (the whitened latent's 0.1).
RESTART_SCALE = 0.1
#: The dynamics kernel's hyper-parameters that ``"fixed"`` and ``"anneal"`` hold (unless a
#: ``dynamics_kernel`` is given): the fixed values we take from Wang, Fleet & Hertzmann
#: (2008), 0.009, 0.2, 0.001, 1e6 for an RBF variance, an *inverse squared* width, a
#: linear variance and an inverse noise variance (quoted from memory, not checked against
#: the paper's text here: what holds them is measured, not cited), in this project's form
#: (alpha2 a width, alpha4 a variance). Their noise variance, 1e-6, is this project's noise floor, which a
#: kernel's parameter must exceed; 2e-6 keeps it above (and is freed from there).
FIXED_DYNAMICS: dict[str, float] = {
    "alpha1": 0.009,
    "alpha2": float(1.0 / np.sqrt(0.2)),
    "alpha3": 0.001,
    "alpha4": 2e-6,
}


def _dynamics_kernel(
    values: dict[str, float], fixed: tuple[str, ...], noise_floor: float
) -> DynamicsKernel:
    return DynamicsKernel(
        values["alpha1"],
        values["alpha2"],
        values["alpha3"],
        values["alpha4"],
        fixed=fixed,
        noise_floor=noise_floor,
    )


@dataclass(frozen=True)
class FitProgress:
    """Reported to the ``callback`` after each outer iteration of Algorithm 3."""

    iteration: int  # 1-based
    n_iterations: int
    objective: float
    elapsed_s: float
    evaluations: int


class GPDMObjective:
    """The negative log posterior L of METHOD.md §3 for fixed poses and W.

    Called with the packed vector ``[X.ravel(), theta_Y, theta_X]`` it returns
    ``(L, dL/dvector)`` from one Cholesky and one inverse of each kernel matrix.

    The first frame(s) of each sequence carry the isotropic prior 1/2 x^T x with
    weight 1, as METHOD.md §3 writes L, for GPDM and B-GPDM alike (decided; the
    hand-computed test in ``test/test_gpdm.py`` pins it). Wang's code multiplies this
    term by the balance weight lambda too; with lambda = M/d that pulls the start of
    each sequence towards the origin M/d times harder, which the spec does not ask for:
    the prior is on the first latent point, not part of the dynamics the balance
    weighs against the reconstruction.
    """

    def __init__(
        self,
        poses: np.ndarray,
        sequence_lengths: Sequence[int] | np.ndarray,
        latent_dim: int,
        reconstruction_kernel: ReconstructionKernel,
        dynamics_kernel: DynamicsKernel,
        dynamics_weight: float,
        kappa: float,
        dynamics_order: int = 1,
        joint_noise_floor: float | None = None,
    ):
        self.poses = np.asfortranarray(poses)
        self.joint_noise_floor = joint_noise_floor
        self.n_frames, self.n_joints = poses.shape
        self.latent_dim = latent_dim
        self.reconstruction_kernel = reconstruction_kernel
        self.dynamics_kernel = dynamics_kernel
        self.dynamics_weight = float(dynamics_weight)
        self.kappa = float(kappa)
        self.dynamics_order = int(dynamics_order)
        self.first_index = first_frames(sequence_lengths, self.dynamics_order)
        # in_index (P, order): the lags of each output frame, newest first
        self.in_index, self.out_index = dynamics_pairs(sequence_lengths, self.dynamics_order)
        self.weights = np.ones(self.n_joints)
        self.evaluations = 0
        #: With an executor, each evaluation runs the dynamics term in it while the
        #: calling thread runs the reconstruction term (:meth:`GPDM.fit` with threads=2).
        self.executor: Executor | None = None
        # Each term's matrices, reused by the next evaluation (LatentKernel.gram's out);
        # one per term, so the two threads never share one.
        self._reconstruction_terms: KernelTerms | None = None
        self._dynamics_terms: KernelTerms | None = None

    # -- packing ----------------------------------------------------------------------
    def pack(self, latent: np.ndarray) -> np.ndarray:
        return np.concatenate(
            [
                latent.ravel(),
                self.reconstruction_kernel.get_free_log_params(),
                self.dynamics_kernel.get_free_log_params(),
            ]
        )

    def unpack(self, vector: np.ndarray) -> np.ndarray:
        """Set the kernels' parameters from ``vector`` and return the latent points."""
        n_x = self.n_frames * self.latent_dim
        n_y = self.reconstruction_kernel.n_free
        self.reconstruction_kernel.set_free_log_params(vector[n_x : n_x + n_y])
        self.dynamics_kernel.set_free_log_params(vector[n_x + n_y :])
        return vector[:n_x].reshape(self.n_frames, self.latent_dim)

    def noise_entries(self) -> tuple[np.ndarray, np.ndarray]:
        """Where the free noise variances (beta3, alpha4) sit in the packed vector, and
        their floors (the packed entry is ln(noise - floor))."""
        at, floors = [], []
        offset = self.n_frames * self.latent_dim
        for kernel in (self.reconstruction_kernel, self.dynamics_kernel):
            position = kernel.free_noise_position
            if position is not None:
                at.append(offset + position)
                floors.append(kernel.noise_floor)
            offset += kernel.n_free
        return np.array(at, dtype=np.intp), np.array(floors)

    def begin_iteration(self, latent: np.ndarray) -> None:
        """An outer iteration of :meth:`GPDM.fit` starts from ``latent``: the exact
        objective has nothing to re-choose (the sparse one re-chooses its inducing
        frames, :meth:`nao_gpdm.sparse.SparseGPDMObjective.begin_iteration`)."""

    # -- W ----------------------------------------------------------------------------
    def optimal_weights(self, latent: np.ndarray) -> np.ndarray:
        """Closed-form minimiser w_m^2 = N / (Y_m^T K_Y^-1 Y_m + 1/kappa^2), each w_m at
        most sqrt(beta3) / ``joint_noise_floor`` when that is set."""
        L = cholesky(self.reconstruction_kernel.gram(latent).K)
        half, info = lapack.dtrtrs(L, self.poses, lower=1)
        quad = np.einsum("ij,ij->j", half, half)
        weights = np.sqrt(self.n_frames / (quad + 1.0 / self.kappa**2))
        if self.joint_noise_floor is None:
            return weights
        # The noise std of joint m is sqrt(beta3) / w_m; L is convex in w_m, so the
        # minimiser over w_m <= sqrt(beta3) / floor is the unconstrained one, clipped.
        cap = np.sqrt(self.reconstruction_kernel.noise) / self.joint_noise_floor
        return np.minimum(weights, cap)

    def weight_terms(self) -> float:
        """The terms of L that depend on W alone."""
        w = self.weights
        return float(-self.n_frames * np.sum(np.log(w)) + np.sum(w**2) / (2.0 * self.kappa**2))

    # -- one GP term ------------------------------------------------------------------
    @staticmethod
    def _gp_term(
        terms: KernelTerms, targets: np.ndarray, weight: float
    ) -> tuple[float, np.ndarray, np.ndarray]:
        """weight * (D/2 ln|K| + 1/2 tr(K^-1 T T^T)), with dL/dK (lower triangle) and K^-1 T.

        Overwrites ``terms.K``; releases the GIL in its LAPACK calls (see
        :mod:`nao_gpdm.latent_kernels`).

        Raises:
            numpy.linalg.LinAlgError: K is not positive definite.
        """
        n_cols = targets.shape[1]
        L = cholesky(terms.K)
        logdet = 2.0 * np.sum(np.log(L.diagonal()))
        alpha = potrs_lower(L, targets)
        value = weight * (0.5 * n_cols * logdet + 0.5 * np.sum(targets * alpha))
        info = potri_lower(L)
        if info != 0:
            raise np.linalg.LinAlgError(f"dpotri failed (info={info})")
        # dL/dK = weight/2 (D K^-1 - K^-1 T T^T K^-1), lower triangle, in place.
        G = syrk_lower(-0.5 * weight, alpha, 0.5 * weight * n_cols, L)
        return value, G, alpha

    def _reconstruction_term(self, latent: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
        """The reconstruction GP's value, d/dtheta_Y and d/dX."""
        rec = self.reconstruction_kernel
        terms = self._reconstruction_terms = rec.gram(latent, out=self._reconstruction_terms)
        value, G, _ = self._gp_term(terms, self.poses * self.weights, 1.0)
        dtheta, dlatent = rec.backprop(terms, G, latent)
        return value, dtheta, dlatent

    def _dynamics_term(
        self, latent: np.ndarray
    ) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
        """The dynamics GP's value, d/dtheta_X, d/d(lagged inputs) and K_X^-1 X_out."""
        dyn = self.dynamics_kernel
        latent_in = lagged_inputs(latent, self.in_index)
        terms = self._dynamics_terms = dyn.gram(latent_in, out=self._dynamics_terms)
        value, G, alpha = self._gp_term(terms, latent[self.out_index], self.dynamics_weight)
        dtheta, dlatent_in = dyn.backprop(terms, G, latent_in)
        return value, dtheta, dlatent_in, alpha

    def __call__(self, vector: np.ndarray) -> tuple[float, np.ndarray]:
        self.evaluations += 1
        latent = self.unpack(vector)
        rec, dyn = self.reconstruction_kernel, self.dynamics_kernel
        if self.executor is None:
            value_y, dtheta_y, dlatent = self._reconstruction_term(latent)
            value_x, dtheta_x, dlatent_in, alpha_x = self._dynamics_term(latent)
        else:
            # The two terms share only read-only inputs; each runs its own kernel.
            dynamics = self.executor.submit(self._dynamics_term, latent)
            try:
                value_y, dtheta_y, dlatent = self._reconstruction_term(latent)
            finally:
                value_x, dtheta_x, dlatent_in, alpha_x = dynamics.result()
        # Each lag's column and out_index hold distinct rows, so fancy += is exact.
        # Summed here, in one order whatever ran the terms, so threads change no bit.
        d = self.latent_dim
        for lag in range(self.dynamics_order):
            dlatent[self.in_index[:, lag]] += dlatent_in[:, lag * d : (lag + 1) * d]
        dlatent[self.out_index] += self.dynamics_weight * alpha_x

        first = latent[self.first_index]
        dlatent[self.first_index] += first
        prior_y, dprior_y = rec.log_prior()
        prior_x, dprior_x = dyn.log_prior()

        value = (
            value_y
            + value_x
            + 0.5 * float(np.sum(first**2))
            + prior_y
            + prior_x
            + self.weight_terms()
        )
        grad = np.concatenate([dlatent.ravel(), dtheta_y + dprior_y, dtheta_x + dprior_x])
        return value, grad


class LogNoiseCoordinates:
    """``objective`` with each free noise variance as ln(noise) instead of the packed
    ln(noise - floor) (``optimizer="L-BFGS-B-bounded"``): call it with the vector in
    these coordinates for ``(L, dL/dvector)`` in them; :attr:`bounds` holds L-BFGS-B's
    lower bound on those entries, ln(floor (1 + 1e-6))."""

    def __init__(self, objective: GPDMObjective, size: int):
        self.objective = objective
        self.at, self.floors = objective.noise_entries()
        self.lows = np.log(self.floors * (1.0 + 1e-6))
        self.bounds: list[tuple[float | None, float | None]] = [(None, None)] * size
        for i, low in zip(self.at, self.lows):
            self.bounds[i] = (float(low), None)

    def to_log_noise(self, vector: np.ndarray) -> np.ndarray:
        w = np.array(vector, dtype=float)
        w[self.at] = np.log(self.floors + np.exp(vector[self.at]))
        return w

    def to_offset(self, w: np.ndarray) -> np.ndarray:
        vector = np.array(w, dtype=float)
        vector[self.at] = np.log(np.exp(w[self.at]) - self.floors)
        return vector

    def offset_gradient(self, w: np.ndarray, gradient: np.ndarray) -> np.ndarray:
        """dL/d(packed vector) from dL/dw at ``w``."""
        noise = np.exp(w[self.at])
        out = np.array(gradient, dtype=float)
        out[self.at] *= (noise - self.floors) / noise
        return out

    def __call__(self, w: np.ndarray) -> tuple[float, np.ndarray]:
        value, grad = self.objective(self.to_offset(w))
        noise = np.exp(w[self.at])
        grad[self.at] *= noise / (noise - self.floors)  # d ln(noise - floor) / d ln(noise)
        return value, grad


def _bounded_noise_round(
    objective: GPDMObjective, vector: np.ndarray, n_inner: int
) -> tuple[np.ndarray, float, np.ndarray]:
    """``n_inner`` L-BFGS-B iterations in :class:`LogNoiseCoordinates`; returns the
    packed vector, L and dL/dvector in the objective's own coordinates."""
    coordinates = LogNoiseCoordinates(objective, len(vector))
    start = coordinates.to_log_noise(vector)
    start[coordinates.at] = np.maximum(start[coordinates.at], coordinates.lows)
    result = minimize(
        coordinates,
        start,
        jac=True,
        method="L-BFGS-B",
        bounds=coordinates.bounds,
        options={"maxiter": n_inner},
    )
    gradient = coordinates.offset_gradient(result.x, result.jac)
    return coordinates.to_offset(result.x), float(result.fun), gradient


@dataclass(frozen=True)
class FitRecord:
    """How a fit went: what :meth:`GPDM.fit` measured, and what a model file keeps."""

    objective_history: np.ndarray  # L after each outer iteration
    n_evaluations: int
    fit_time_s: float
    optimizer: str
    #: the convergence stop ended the fit before I outer iterations (``objective_tol``,
    #: ``gradient_tol``); the outer iterations run are ``len(objective_history)``
    converged: bool = False
    #: the final L of every start, the initial latent's first (``n_restarts``); the fit
    #: kept is the lowest's; empty in model files written before restarts existed
    start_objectives: tuple[float, ...] = ()


class GPDM(ParamsMixin):
    """GPDM / balanced GPDM with a reduction-initialised latent space (paper Algorithm 3).

    Parameters
    ----------
    n_components : latent dimension d (3 in the paper).
    reduction : name for :func:`nao_gpdm.reduction.make_reduction` (``"pca"``,
        ``"autoencoder"``, ``"linear"``, ``"polynomial"``, ``"tanh"``, ``"rbf"``,
        ``"rbf_ht_a"``, ``"rbf_ht_b"``) or an unfitted reduction object with
        ``fit_transform``.
    reduction_params : extra keyword arguments for ``make_reduction``.
    balanced : B-GPDM (dynamics term weighted by M/d, eq. 18) if True, else GPDM.
    n_outer, n_inner : Algorithm 3's I and L.
    optimizer : ``"L-BFGS-B"`` (default), ``"CG"`` or ``"BFGS"`` (scipy), or
        ``"L-BFGS-B-bounded"``: L-BFGS-B with each free noise variance as ln(noise) and a
        lower bound just above its floor, instead of ln(noise - floor). Near the floor
        the latter's gradient vanishes (dL/d ln(noise - floor) = (noise - floor) dL/dnoise),
        so a fit that wants the floor only creeps towards it; Wang's code optimises
        ln(1 / noise) and clips there. Measured on the shipped walk at I=50, L=10: the
        paper configuration's dynamics noise ended at 2.2e-6 (GPDM) / 1.5e-6 (B-GPDM)
        and L 300 / 2,500 above Wang's, nearly all of it that noise; bounded, L -81,678 /
        -142,932 against his -81,552 / -143,148 (the B-GPDM's 0.15 % short is within its
        fit-to-fit spread). It gained nothing in prediction or rollouts there, and
        fitted the hand wave worse at that budget, so only the paper configuration
        (:meth:`nao_gpdm.training.TrainingConfig.paper`) uses it.
    kappa : scale of the half-normal prior on each w_m.
    noise_floor : lower bound of both noise variances (of the default kernels) and of
        every predictive variance.
    dynamics_order : 1, the paper's first-order dynamics x_t = f(x_{t-1}), or 2,
        x_t = f(x_{t-1}, x_{t-2}) (Wang, Fleet & Hertzmann 2008; METHOD.md §5): the
        dynamics GP's input carries the latent velocity, so phases that pass one
        pose in opposite directions stay apart.
    joint_noise_floor : the least observation noise (std, rad) the model assumes on any
        joint, or None (the paper's model). The closed-form W update makes each joint's
        noise std sqrt(beta3) / w_m match what the reconstruction leaves unexplained,
        so a joint that only jitters by an encoder count or two gets the largest
        weight of all and the latent is spent on its jitter (METHOD.md §2); the floor
        caps w_m at sqrt(beta3) / floor. Each W update minimises L over that box at the
        beta3 of the moment; the inner steps then move beta3, so with a floor L can
        rise a little from one outer iteration to the next.
    dynamics_schedule : how the dynamics kernel's hyper-parameters are fitted.
        ``"free"`` (the paper's): optimised with the latent from the first outer
        iteration. ``"fixed"``: held at their starting values for the whole fit, as
        Wang, Fleet & Hertzmann (2008) do for smooth latent trajectories; the start is
        :data:`FIXED_DYNAMICS` unless ``dynamics_kernel`` is given. ``"anneal"``: held
        so for the first ``n_outer // 2`` outer iterations, then freed (a name in the
        kernel's own ``fixed`` stays fixed). Measured on the six cases of
        ``benchmarks/generate.py`` (mean rollouts kept in the cycle) and
        ``benchmarks/predict_quality.py --n-outer 30`` (worst held-out skill at 1 and
        10 steps): the paper's model (``--config paper``) keeps 1 of 6 (settles on 3),
        worst skill 14.5 / 5.0; ``"anneal"`` keeps 2 (the shipped walk too; settles
        on 5), 4.97 / 4.73; with the product's floors (``--config floors``) 1 (2),
        5.01 / 3.02, and with the floors and ``"anneal"`` (``floors_anneal``) 2
        (settles on all 6), 2.18 / 2.69. ``"fixed"`` (``fixed_dynamics``) keeps 2
        (settles on 5), 5.79 / 3.60. The shipped walk's L gets worse (B-GPDM -134,437
        annealed against -140,249 free): the MAP optimum with free hyper-parameters
        is the one whose rollout runs off.
    threads : 2 (the default) or 1: with 2, each objective evaluation builds, factors
        and inverts the dynamics GP's kernel matrix in a second thread while the
        calling thread does the reconstruction GP's (the LAPACK calls release the GIL,
        :mod:`nao_gpdm.latent_kernels`), with BLAS held at one thread for the fit
        (threadpoolctl) so no BLAS thread spins against them; 1 runs both in the
        calling thread. The fit is the same to the bit either way. Measured by
        ``benchmarks/train.py`` on 2 cores shared with other work: the paper's
        500-frame fit 1.45-1.5x faster with 2 (``speedup``), one evaluation 1.5-1.76x
        (``evaluation_speedup``), while one thread with two BLAS threads instead runs
        an evaluation at 0.35-0.6x (``blas_threads_speedup``). Where one fit already
        runs per core (the process pool of :func:`nao_gpdm.parallel.run_tasks`), 1
        keeps to one thread per core.
    n_restarts : how many more fits start from the initial latent perturbed by
        :data:`RESTART_SCALE` of its standard deviation per dimension (seeded by
        ``seed``); the fit with the lowest final L is kept (scikit-learn's
        ``GaussianProcessRegressor(n_restarts_optimizer=...)``, with the latent as what
        is perturbed). 0 (the default): one fit from the initial latent. Measured on the
        shipped walk's 500 frames with the paper configuration (I=50, L=10, bounded
        L-BFGS-B) against Wang's code's L on them (-81,552 GPDM, -143,148 B-GPDM): the
        initial latent's fit -81,678 / -142,932, six perturbed starts each -81,573 to
        -81,669 / -143,256 to -143,742, so the best of three reaches Wang's in both
        (the B-GPDM's first start alone does not), at three times the fit's cost. The
        paper configuration (:meth:`nao_gpdm.training.TrainingConfig.paper`) uses 2.
    objective_tol, gradient_tol : the convergence stop, off (None) by default, so a
        fit runs all I outer iterations unless asked. After an outer iteration the fit
        stops when ``|L_prev - L| <= objective_tol * max(|L|, 1)`` (the relative change
        of L over that outer iteration) or when the largest absolute component of dL
        over the optimised vector (latent and free log hyper-parameters; unbounded, so
        this is the projected gradient) is at most ``gradient_tol``; I x L stays the
        cap. With ``dynamics_schedule="anneal"`` neither test runs before the second
        outer iteration with the dynamics freed (the first changes the problem).
        ``fit_record_.converged`` says whether the stop fired. Measured with
        ``benchmarks/train.py --bags`` (the three shipped bags, ``TrainingConfig()``
        and ``TrainingConfig.paper()``) and ``benchmarks/train.py`` (the paper's fit of
        the synthetic walk, ``reference_final_*``): I x L = 500 does not converge these
        fits (on the walk L still changes by 6e-4 of itself in the last outer
        iteration and the largest gradient component is ~1e4), so no tolerance both
        saves evaluations and keeps L within 0.1 %: ``objective_tol=1e-3`` stops all
        six fits after 24-43 outer iterations (-35 % time on average) with L
        0.5-4.2 % worse and the one-step RMSE up to 11 % different; 1e-4 fires on two
        (L 2.4 % and 0.5 % worse); 1e-5 on none.
    approximation : ``"exact"`` (the default, METHOD.md §3) or ``"sparse"``: both GPs
        through ``inducing_points`` inducing inputs, the variational bound of
        :mod:`nao_gpdm.sparse` (O(N M^2) per evaluation instead of O(N^3), no N x N
        matrix: for long recordings). The inducing inputs are training latents: first by
        farthest-point sampling on the initial latent, then at the start of each outer
        iteration a greedy-variance proposal per GP, kept where it lowers L
        (:meth:`~nao_gpdm.sparse.SparseGPDMObjective.choose_inducing`); within an
        iteration they are tied to their frames.
        W, the schedules, the convergence stop, ``threads`` and the progress are the
        same; predictions use the DTC equations (:class:`~nao_gpdm.posterior.SparseGP`),
        which the online filter's Newton solver takes over the M inducing inputs
        (:class:`~nao_gpdm.online.FastPosterior`). With ``inducing_points`` >= the frames the fit is the
        exact one, up to the jitter (:data:`~nao_gpdm.posterior.INDUCING_JITTER`).
    inducing_points : M, the inducing inputs of each GP (``approximation="sparse"``;
        at most the frames, resp. the dynamics pairs).
    seed : seeds the reduction where it is random (auto-encoder) and the restarts' perturbations;
        the rest is deterministic.
    callback : called with a :class:`FitProgress` after each outer iteration.
    reconstruction_kernel, dynamics_kernel : the kernels' starting hyper-parameters, as
        kernel objects (GPflow's ``GPLVM(kernel=...)``); None for the defaults of
        :class:`~nao_gpdm.latent_kernels.ReconstructionKernel` and
        :class:`~nao_gpdm.latent_kernels.DynamicsKernel` with ``noise_floor``. The
        objects given are copied, never changed.

    Attributes
    ----------
    posterior_ : :class:`~nao_gpdm.posterior.GPDMPosterior`, everything the
        predictions read (frozen).
    latent_ : (N, d) the learned latent trajectory (``posterior_.latent``).
    centred_poses_ : (N, M) training poses minus ``mean_``.
    mean_ : (M,) training mean pose.
    weights_ : (M,) joint weights W.
    sequence_lengths_ : (S,) frames of each training sequence.
    reconstruction_kernel_, dynamics_kernel_ : the fitted kernels.
    joint_names_ : names of the M joints (None if fitted without names).
    dynamics_weight_ : lambda of METHOD.md §3 (M/d for B-GPDM, else 1).
    reduction_ : the fitted reduction that initialised the latent (None if an
        initial latent was given, or for a loaded model without one).
    fit_record_ : :class:`FitRecord`; ``objective_history_``, ``n_evaluations_``,
        ``fit_time_s_``, ``optimizer_`` and ``converged_`` read from it.
    metadata_, header_ : set by :func:`nao_gpdm.model_io.load_model` only: the model
        file's training metadata and its whole JSON header.
    """

    metadata_: dict[str, Any]
    header_: dict[str, Any]

    def __init__(
        self,
        n_components: int = 3,
        reduction: str | object = "rbf_ht_a",
        reduction_params: dict | None = None,
        balanced: bool = True,
        n_outer: int = 50,
        n_inner: int = 10,
        optimizer: str = "L-BFGS-B",
        kappa: float = 1e3,
        noise_floor: float = NOISE_FLOOR,
        seed: int = 0,
        callback: Callable[[FitProgress], None] | None = None,
        reconstruction_kernel: ReconstructionKernel | None = None,
        dynamics_kernel: DynamicsKernel | None = None,
        dynamics_order: int = 1,
        joint_noise_floor: float | None = None,
        dynamics_schedule: str = "free",
        threads: int = 2,
        objective_tol: float | None = None,
        gradient_tol: float | None = None,
        approximation: str = "exact",
        inducing_points: int = 100,
        n_restarts: int = 0,
    ):
        self.n_components = n_components
        self.reduction = reduction
        self.reduction_params = reduction_params
        self.balanced = balanced
        self.n_outer = n_outer
        self.n_inner = n_inner
        self.optimizer = optimizer
        self.kappa = kappa
        self.noise_floor = noise_floor
        self.seed = seed
        self.callback = callback
        self.reconstruction_kernel = reconstruction_kernel
        self.dynamics_kernel = dynamics_kernel
        self.dynamics_order = dynamics_order
        self.joint_noise_floor = joint_noise_floor
        self.dynamics_schedule = dynamics_schedule
        self.threads = threads
        self.objective_tol = objective_tol
        self.gradient_tol = gradient_tol
        self.approximation = approximation
        self.inducing_points = inducing_points
        self.n_restarts = n_restarts

    # -- fitted state ---------------------------------------------------------------------
    # Views of posterior_, so the fitted state has one home (AttributeError before fit).
    latent_ = property(lambda self: self.posterior_.latent)
    centred_poses_ = property(lambda self: self.posterior_.centred_poses)
    mean_ = property(lambda self: self.posterior_.mean)
    weights_ = property(lambda self: self.posterior_.weights)
    sequence_lengths_ = property(lambda self: self.posterior_.sequence_lengths)
    reconstruction_kernel_ = property(lambda self: self.posterior_.reconstruction_kernel)
    dynamics_kernel_ = property(lambda self: self.posterior_.dynamics_kernel)
    objective_history_ = property(lambda self: self.fit_record_.objective_history)
    n_evaluations_ = property(lambda self: self.fit_record_.n_evaluations)
    fit_time_s_ = property(lambda self: self.fit_record_.fit_time_s)
    converged_ = property(lambda self: self.fit_record_.converged)
    optimizer_ = property(lambda self: self.fit_record_.optimizer)

    @classmethod
    def from_posterior(
        cls,
        posterior: GPDMPosterior,
        *,
        params: dict | None = None,
        joint_names: Sequence[str] | None = None,
        dynamics_weight: float,
        fit_record: FitRecord,
        reduction: object | None = None,
    ) -> GPDM:
        """A fitted model from its saved parts (what :func:`nao_gpdm.model_io.load_model`
        reads); ``params`` are the ``__init__`` parameters it was fitted with.

        Raises:
            ValueError: joint names that do not match the posterior's joints.
        """
        model = cls(**(params or {}))
        if joint_names is not None and len(joint_names) != posterior.n_joints:
            raise ValueError(f"{len(joint_names)} joint names for {posterior.n_joints} joints")
        model._set_fitted(posterior, joint_names, dynamics_weight, fit_record, reduction)
        return model

    def _set_fitted(
        self,
        posterior: GPDMPosterior,
        joint_names: Sequence[str] | None,
        dynamics_weight: float,
        fit_record: FitRecord,
        reduction: Any,
    ) -> None:
        self.posterior_ = posterior
        self.joint_names_ = tuple(joint_names) if joint_names is not None else None
        self.dynamics_weight_ = float(dynamics_weight)
        self.fit_record_ = fit_record
        self.reduction_ = reduction
        self._fast: FastPosterior | None = None  # the online filter's arrays, built on first use
        # the stacked correction every filter of this model applies (the trainer fits it,
        # model files carry it); None: the GPDM's own predictions
        self.correction_: StackedCorrection | None = None

    # -- fitting ----------------------------------------------------------------------
    def _check_params(self) -> None:
        if not (isinstance(self.n_components, int | np.integer) and self.n_components >= 1):
            raise ValueError(f"n_components must be a positive integer, got {self.n_components!r}")
        for name in ("n_outer", "n_inner"):
            value = getattr(self, name)
            if not (isinstance(value, int | np.integer) and value >= 0):
                raise ValueError(f"{name} must be a non-negative integer, got {value!r}")
        if self.optimizer not in OPTIMIZERS:
            raise ValueError(f"optimizer must be one of {OPTIMIZERS}, got {self.optimizer!r}")
        if not (np.isfinite(self.kappa) and self.kappa > 0):
            raise ValueError(f"kappa must be positive and finite, got {self.kappa!r}")
        if not (np.isfinite(self.noise_floor) and self.noise_floor > 0):
            raise ValueError(f"noise_floor must be positive and finite, got {self.noise_floor!r}")
        floor = self.joint_noise_floor
        if floor is not None and not (
            isinstance(floor, int | float | np.floating) and np.isfinite(floor) and floor > 0
        ):
            raise ValueError(f"joint_noise_floor must be positive or None, got {floor!r}")
        if self.dynamics_order not in DYNAMICS_ORDERS or isinstance(self.dynamics_order, bool):
            raise ValueError(
                f"dynamics_order must be one of {DYNAMICS_ORDERS}, got {self.dynamics_order!r}"
            )
        if self.dynamics_schedule not in DYNAMICS_SCHEDULES:
            raise ValueError(
                f"dynamics_schedule must be one of {DYNAMICS_SCHEDULES}, "
                f"got {self.dynamics_schedule!r}"
            )
        check_choice("approximation", self.approximation, APPROXIMATIONS)
        check_int("inducing_points", self.inducing_points, minimum=1)
        check_int("n_restarts", self.n_restarts, minimum=0)
        if self.threads not in THREADS or isinstance(self.threads, bool):
            raise ValueError(f"threads must be one of {THREADS}, got {self.threads!r}")
        for name in ("objective_tol", "gradient_tol"):
            tol = getattr(self, name)
            if tol is not None and not (
                isinstance(tol, int | float | np.floating)
                and not isinstance(tol, bool)
                and np.isfinite(tol)
                and tol >= 0
            ):
                raise ValueError(f"{name} must be a non-negative number or None, got {tol!r}")
        for name, kind in (
            ("reconstruction_kernel", ReconstructionKernel),
            ("dynamics_kernel", DynamicsKernel),
        ):
            value = getattr(self, name)
            if value is not None and not isinstance(value, kind):
                raise ValueError(f"{name} must be a {kind.__name__} or None, got {value!r}")

    def _initial_kernels(self) -> tuple[ReconstructionKernel, DynamicsKernel]:
        rec = self.reconstruction_kernel
        dyn = self.dynamics_kernel
        if dyn is not None:
            dyn = copy.deepcopy(dyn)
        elif self.dynamics_schedule == "free":
            dyn = DynamicsKernel(noise_floor=self.noise_floor)
        else:
            dyn = _dynamics_kernel(FIXED_DYNAMICS, (), self.noise_floor)
        return (
            copy.deepcopy(rec)
            if rec is not None
            else ReconstructionKernel(noise_floor=self.noise_floor),
            dyn,
        )

    def _held_iterations(self) -> int:
        """How many outer iterations hold the dynamics hyper-parameters (``dynamics_schedule``)."""
        return {"free": 0, "fixed": self.n_outer, "anneal": self.n_outer // 2}[
            self.dynamics_schedule
        ]

    @staticmethod
    def _with_fixed(kernel: DynamicsKernel, fixed: tuple[str, ...]) -> DynamicsKernel:
        """A copy of ``kernel`` at its current values with ``fixed`` held."""
        return _dynamics_kernel(kernel.as_dict(), fixed, kernel.noise_floor)

    def _make_reduction(self) -> Any:
        if not isinstance(self.reduction, str):
            return self.reduction
        from nao_gpdm.reduction import make_reduction

        params = dict(self.reduction_params or {})
        reduction = make_reduction(self.reduction, n_components=self.n_components, **params)
        if "seed" in reduction.get_params():
            reduction.set_params(seed=self.seed)
        return reduction

    def initial_latent(self, sequences: list[np.ndarray]) -> np.ndarray:
        """The reduction's projection, centred and whitened per dimension (as Wang does).

        Sets ``reduction_`` to the fitted reduction.
        """
        stacked = np.vstack(sequences)
        reduction = self._make_reduction()
        self.reduction_ = reduction
        latent = np.asarray(reduction.fit_transform(stacked), dtype=float)
        if latent.shape != (stacked.shape[0], self.n_components):
            raise ValueError(
                f"reduction returned shape {latent.shape}, expected {(stacked.shape[0], self.n_components)}"
            )
        latent = latent - latent.mean(axis=0)
        std = latent.std(axis=0)
        if np.any(std < 1e-12):
            raise ValueError(
                "the reduction gave a constant latent dimension; the data may not move"
            )
        return latent / std

    def fit(
        self,
        poses: np.ndarray | Sequence[np.ndarray],
        joint_names: Sequence[str] | None = None,
        initial_latent: np.ndarray | None = None,
    ) -> GPDM:
        """Fit to one (N x M) pose array or a list of sequences (radians).

        Raises:
            ValueError: bad parameters, or poses that are not finite 2-D arrays of at
                least 3 frames with the same joints.
        """
        self._check_params()
        sequences = as_sequences(poses, "poses", min_frames=2 + int(self.dynamics_order))
        stacked = np.vstack(sequences)
        n_frames, n_joints = stacked.shape
        if joint_names is not None and len(joint_names) != n_joints:
            raise ValueError(f"{len(joint_names)} joint names for {n_joints} joints")
        if n_frames <= self.n_components:
            raise ValueError(
                f"{n_frames} frames is too few for {self.n_components} latent dimensions"
            )
        sequence_lengths = np.array([len(s) for s in sequences])
        mean = stacked.mean(axis=0)
        centred = stacked - mean

        if initial_latent is None:
            latent = self.initial_latent(sequences)
        else:
            latent = np.array(initial_latent, dtype=float)
            if latent.shape != (n_frames, self.n_components):
                raise ValueError(
                    f"initial_latent has shape {latent.shape}, expected {(n_frames, self.n_components)}"
                )
            self.reduction_ = None
        dynamics_weight = n_joints / self.n_components if self.balanced else 1.0
        starts = [latent, *self._perturbed(latent)]
        start = time.perf_counter()
        with self._dynamics_thread() as executor:
            fits = [
                self._fit_from(
                    start_latent,
                    centred,
                    sequence_lengths,
                    dynamics_weight,
                    start,
                    index,
                    len(starts),
                    executor,
                )
                for index, start_latent in enumerate(starts)
            ]
        final = [value for _objective, _vector, _history, _converged, value in fits]
        kept = int(np.argmin(final))
        objective, vector, history, converged, _value = fits[kept]
        if len(starts) > 1:
            log.info(
                "GPDM kept start %d of %d: final objectives %s",
                kept + 1,
                len(starts),
                ", ".join(f"{value:.6g}" for value in final),
            )

        posterior = GPDMPosterior.from_fit(
            latent=objective.unpack(vector),
            centred_poses=centred,
            mean=mean,
            weights=objective.weights,
            sequence_lengths=sequence_lengths,
            reconstruction_kernel=objective.reconstruction_kernel,
            dynamics_kernel=objective.dynamics_kernel,
            noise_floor=self.noise_floor,
            dynamics_order=self.dynamics_order,
            **self._inducing_kwargs(objective),
        )
        record = FitRecord(
            objective_history=np.array(history),
            n_evaluations=sum(fit[0].evaluations for fit in fits),
            fit_time_s=time.perf_counter() - start,
            optimizer=self.optimizer,
            converged=converged,
            start_objectives=tuple(final),
        )
        self._set_fitted(posterior, joint_names, dynamics_weight, record, self.reduction_)
        return self

    @contextlib.contextmanager
    def _dynamics_thread(self) -> Iterator[ThreadPoolExecutor | None]:
        """The thread that evaluates the dynamics term (``threads=2``), or None."""
        if self.threads == 1:
            yield None
            return
        from nao_gpdm.parallel import one_blas_thread

        # The two terms are the threads; BLAS threads on top would only spin against them.
        with one_blas_thread(), ThreadPoolExecutor(1, "gpdm-dynamics") as executor:
            yield executor

    def _perturbed(self, latent: np.ndarray) -> list[np.ndarray]:
        """The restarts' starting latents (``n_restarts``): ``latent`` plus seeded noise."""
        rng = np.random.default_rng(self.seed)
        scale = RESTART_SCALE * latent.std(axis=0)
        return [latent + scale * rng.standard_normal(latent.shape) for _ in range(self.n_restarts)]

    def _fit_from(
        self,
        latent: np.ndarray,
        centred: np.ndarray,
        sequence_lengths: np.ndarray,
        dynamics_weight: float,
        start: float,
        index: int,
        n_starts: int,
        executor: ThreadPoolExecutor | None = None,
    ) -> tuple[GPDMObjective, np.ndarray, list[float], bool, float]:
        """One start of the fit (Algorithm 3 from ``latent``, fresh kernels): the objective
        as it ended, its packed vector, L after each outer iteration, whether the
        convergence stop ended it, and its final L."""
        reconstruction_kernel, dynamics_kernel = self._initial_kernels()
        own_fixed = dynamics_kernel.fixed
        held = self._held_iterations()
        if held > 0:
            dynamics_kernel = self._with_fixed(dynamics_kernel, DynamicsKernel.names)
        objective = self._objective(
            centred,
            sequence_lengths,
            reconstruction_kernel,
            dynamics_kernel,
            dynamics_weight,
            self.dynamics_order,
            self.joint_noise_floor,
            self._inducing(latent, sequence_lengths),
        )
        objective.executor = executor
        try:
            vector, history, converged = self._optimise(
                objective, latent, held, own_fixed, start, index, n_starts
            )
        finally:
            objective.executor = None
        final = history[-1] if history else objective(vector)[0]
        return objective, vector, history, converged, float(final)

    def _inducing(
        self, latent: np.ndarray, sequence_lengths: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray] | None:
        """The inducing frames of both GPs for a sparse fit (None when exact)."""
        if self.approximation != "sparse":
            return None
        from nao_gpdm.sparse import inducing_for

        return inducing_for(latent, sequence_lengths, self.dynamics_order, self.inducing_points)

    def _objective(
        self,
        centred: np.ndarray,
        sequence_lengths: Sequence[int] | np.ndarray,
        reconstruction_kernel: ReconstructionKernel,
        dynamics_kernel: DynamicsKernel,
        dynamics_weight: float,
        dynamics_order: int,
        joint_noise_floor: float | None,
        inducing: tuple[np.ndarray, np.ndarray] | None,
        jitter: float | None = None,
    ) -> GPDMObjective:
        """The exact objective, or with ``inducing`` frames the sparse one."""
        args = (
            centred,
            sequence_lengths,
            self.n_components,
            reconstruction_kernel,
            dynamics_kernel,
            dynamics_weight,
            self.kappa,
            dynamics_order,
            joint_noise_floor,
        )
        if inducing is None:
            return GPDMObjective(*args)
        # sparse imports this module (its objective extends GPDMObjective)
        from nao_gpdm.sparse import SparseGPDMObjective

        return SparseGPDMObjective(
            *args,
            reconstruction_inducing=inducing[0],
            dynamics_inducing=inducing[1],
            jitter=INDUCING_JITTER if jitter is None else jitter,
        )

    @staticmethod
    def _inducing_kwargs(objective: GPDMObjective) -> dict[str, Any]:
        """What :meth:`GPDMPosterior.from_fit` needs of a sparse objective (nothing if exact)."""
        from nao_gpdm.sparse import SparseGPDMObjective

        if not isinstance(objective, SparseGPDMObjective):
            return {}
        return {
            "reconstruction_inducing": objective.reconstruction_inducing,
            "dynamics_inducing": objective.dynamics_inducing,
            "inducing_jitter": objective.jitter,
        }

    def _optimise(
        self,
        objective: GPDMObjective,
        latent: np.ndarray,
        held: int,
        own_fixed: tuple[str, ...],
        start: float,
        index: int = 0,
        n_starts: int = 1,
    ) -> tuple[np.ndarray, list[float], bool]:
        """Algorithm 3's outer loop from ``latent``: the final packed vector, L after each
        outer iteration and whether the convergence stop ended it. ``index`` of
        ``n_starts``: which start this is (the progress counts the outer iterations of
        all starts)."""
        vector = objective.pack(latent)
        history: list[float] = []
        # Before the dynamics are freed (anneal), and on the iteration that frees them,
        # L is another problem's: the stop waits for the second iteration after.
        first_stop = held + 2 if 0 < held < self.n_outer else 2
        for iteration in range(1, self.n_outer + 1):
            if iteration == held + 1 and held > 0:
                # The schedule frees the dynamics hyper-parameters: the packed vector grows.
                latent = objective.unpack(vector)
                objective.dynamics_kernel = self._with_fixed(objective.dynamics_kernel, own_fixed)
                vector = objective.pack(latent)
            resumed = objective.unpack(vector)
            objective.begin_iteration(resumed)
            objective.weights = objective.optimal_weights(resumed)
            if self.n_inner > 0 and self.optimizer == BOUNDED_OPTIMIZER:
                vector, value, gradient = _bounded_noise_round(objective, vector, self.n_inner)
            elif self.n_inner > 0:
                result = minimize(
                    objective,
                    vector,
                    jac=True,
                    method=self.optimizer,
                    options={"maxiter": self.n_inner},
                )
                vector, value, gradient = result.x, float(result.fun), result.jac
            else:
                value, gradient = objective(vector)
            history.append(value)
            elapsed = time.perf_counter() - start
            log.info(
                "GPDM %siteration %d/%d: objective %.6g, %d evaluations, %.2f s",
                f"start {index + 1}/{n_starts}, " if n_starts > 1 else "",
                iteration,
                self.n_outer,
                value,
                objective.evaluations,
                elapsed,
            )
            if self.callback is not None:
                self.callback(
                    FitProgress(
                        index * self.n_outer + iteration,
                        n_starts * self.n_outer,
                        value,
                        elapsed,
                        objective.evaluations,
                    )
                )
            if iteration >= first_stop and iteration < self.n_outer:
                if self._converged(history[-2], value, gradient):
                    log.info("GPDM converged after %d outer iterations", iteration)
                    return vector, history, True
        return vector, history, False

    def _converged(self, previous: float, value: float, gradient: np.ndarray) -> bool:
        """The convergence stop's tests (``objective_tol``, ``gradient_tol``)."""
        if self.objective_tol is not None:
            if abs(previous - value) <= self.objective_tol * max(abs(value), 1.0):
                return True
        if self.gradient_tol is not None:
            if float(np.max(np.abs(gradient))) <= self.gradient_tol:
                return True
        return False

    def objective(self) -> float:
        """L at the fitted state (for checks and reports)."""
        obj, vector = self.fitted_objective()
        return obj(vector)[0]

    def fitted_objective(self) -> tuple[GPDMObjective, np.ndarray]:
        """The objective the fit minimised, at the fitted W, and the fitted state as its
        vector (``objective(vector)`` is ``(L, dL/dvector)`` there)."""
        self._check_fitted()
        posterior = self.posterior_
        inducing = None
        if posterior.reconstruction_inducing is not None:
            assert posterior.dynamics_inducing is not None  # both or neither
            inducing = (posterior.reconstruction_inducing, posterior.dynamics_inducing)
        obj = self._objective(
            posterior.centred_poses,
            posterior.sequence_lengths,
            copy.deepcopy(posterior.reconstruction_kernel),
            copy.deepcopy(posterior.dynamics_kernel),
            self.dynamics_weight_,
            posterior.dynamics_order,
            None,
            inducing,
            posterior.inducing_jitter,
        )
        obj.weights = np.array(posterior.weights)
        return obj, obj.pack(posterior.latent)

    # -- prediction ---------------------------------------------------------------------
    def _check_fitted(self) -> None:
        if not hasattr(self, "posterior_"):
            raise NotFittedError("this GPDM is not fitted yet: call fit() first")

    def _as_latent(self, latent: np.ndarray, width: int | None = None) -> tuple[np.ndarray, bool]:
        arr = np.asarray(latent, dtype=float)
        single = arr.ndim == 1
        arr = np.atleast_2d(arr)
        width = self.n_components if width is None else width
        if arr.ndim != 2 or arr.shape[1] != width:
            raise ValueError(f"latent points must have {width} coordinates, got {arr.shape[-1]}")
        if not np.all(np.isfinite(arr)):
            raise ValueError("latent points contain NaN or inf")
        return arr, single

    def _as_pose(self, pose: np.ndarray) -> np.ndarray:
        arr = np.asarray(pose, dtype=float)
        n_joints = self.posterior_.n_joints
        if arr.shape != (n_joints,):
            raise ValueError(f"a pose must have {n_joints} joints, got shape {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise ValueError("pose contains NaN or inf")
        return arr

    def predict_next_latent(self, latent: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Mean mu_X(x) and (isotropic) variance sigma_X^2(x) of the next latent point.

        ``latent``: a latent point (or rows of them) for the first-order model; for
        ``dynamics_order`` 2 a dynamics state ``[x_t, x_{t-1}]`` (2 d coordinates),
        as :meth:`GPDMPosterior.dynamics_state` builds it.
        """
        self._check_fitted()
        x, single = self._as_latent(latent, width=self.posterior_.state_dim)
        mean, var = self.posterior_.predict_next_latent(x)
        return (mean[0], var[0]) if single else (mean, var)

    def latent_to_pose(
        self, latent: np.ndarray, return_var: bool = False
    ) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
        """Pose y(x) = mean + Y^T K_Y^-1 k_Y(X, x); with ``return_var`` the per-joint variance."""
        self._check_fitted()
        x, single = self._as_latent(latent)
        pose, var = self.posterior_.latent_to_pose(x)
        if not return_var:
            return pose[0] if single else pose
        return (pose[0], var[0]) if single else (pose, var)

    def latent_filter(self, horizon: int = 10, **options: Any) -> LatentFilter:
        """A new :class:`nao_gpdm.online.LatentFilter` on this model (one per stream),
        with the model's ``correction_`` unless ``options`` say ``correction``."""
        from nao_gpdm.online import LatentFilter

        self._check_fitted()
        options.setdefault("correction", self.correction_)
        if self._fast is None:
            from nao_gpdm.online import FastPosterior

            self._fast = FastPosterior(self.posterior_)
        return LatentFilter(self.posterior_, horizon=horizon, fast=self._fast, **options)

    def rollout(self, start_latent: np.ndarray, n_steps: int) -> np.ndarray:
        """Mean trajectory: ``n_steps + 1`` latent points starting at ``start_latent``
        (:meth:`nao_gpdm.online.LatentFilter.generate`, the predictor's generate mode).

        ``start_latent``: one latent point, or for ``dynamics_order`` 2 the last two
        (oldest first); one point for a second-order model starts at rest.
        """
        self._check_fitted()
        x, _ = self._as_latent(start_latent)
        if x.shape[0] > self.posterior_.dynamics_order:
            raise ValueError(
                f"rollout starts from at most {self.posterior_.dynamics_order} latent point(s)"
            )
        return self.latent_filter(horizon=1).generate(x, n_steps)[0]

    def infer_latent(
        self, pose: np.ndarray, previous_latent: np.ndarray | None = None
    ) -> np.ndarray:
        """Latent point of an observed pose (METHOD.md §3), by scipy's L-BFGS-B: the
        reference the online filter's Newton solver is tested against.

        ``previous_latent``: the last latent point, or for ``dynamics_order`` 2 the
        last two (oldest first).

        Without ``previous_latent``: the reconstruction likelihood alone, searched
        from the training latent whose pose is nearest. With it, a Gaussian prior
        centred on the dynamics prediction ``mu_X(previous_latent)`` is added, and
        the search runs from both that prediction and the nearest training latent,
        keeping the better optimum.

        The prior's variance is ``sigma_X^2(previous_latent)`` *plus* the mean
        squared training step per dimension: a deviation from METHOD.md §3, whose
        formula has ``sigma_X^2`` alone. MAP fitting drives the dynamics noise to
        its floor, so ``sigma_X^2`` alone claims the motion is deterministic and a
        filter trusting it cannot recover from one wrong step. The added term
        stands for the uncertainty of the previous latent itself, which the spec's
        formula leaves out.
        """
        self._check_fitted()
        pose = self._as_pose(pose)
        prior = None
        if previous_latent is not None:
            prev, _ = self._as_latent(previous_latent)
            prior = self.posterior_.dynamics_prior(self.posterior_.dynamics_state(prev))
        return self.posterior_.reference_infer(self.posterior_.target(pose), prior)

    def transform(self, poses: np.ndarray) -> np.ndarray:
        """Latent trajectory of an observed pose sequence, each point using the previous one.

        The same MAP problem as :meth:`infer_latent`, solved by the online filter's
        Newton solver (:class:`nao_gpdm.online.LatentFilter`, equal to 1e-6 in
        latent units, its tests compare the two).
        """
        self._check_fitted()
        poses = np.atleast_2d(np.asarray(poses, dtype=float))
        for pose in poses:
            self._as_pose(pose)  # the same errors as infer_latent, before any work
        latent_filter = self.latent_filter(horizon=1, min_observed=poses.shape[1])
        out = np.empty((poses.shape[0], self.n_components))
        for t, pose in enumerate(poses):
            out[t] = latent_filter.step(pose, horizon=1).latent
        return out

    def predict_horizons(
        self, poses: np.ndarray, horizons: Sequence[int], solver: str = "newton"
    ) -> dict[int, np.ndarray]:
        """For each k in ``horizons``, the array whose row t predicts frame t+k from
        frames <= t: one causal pass of :meth:`nao_gpdm.online.LatentFilter.step`
        over ``poses`` (the predictor node's computation, message by message).

        Each prediction is the observed pose plus the restored change,
        ``y_t + y(x_{t+k}) - y(x_t)`` (see :class:`nao_gpdm.online.FilterStep`), then
        the model's ``correction_`` if it has one (what the predictor publishes).
        ``solver`` is the filter's (``"newton"``, or ``"scipy"`` for the reference).
        """
        self._check_fitted()
        ks = [int(k) for k in horizons]
        if not ks or min(ks) < 1:
            raise ValueError(f"k must be >= 1, got {list(horizons)!r}")
        poses = np.atleast_2d(np.asarray(poses, dtype=float))
        for pose in poses:
            self._as_pose(pose)
        from nao_gpdm.online.filter import causal_pass

        latent_filter = self.latent_filter(
            horizon=max(ks), min_observed=poses.shape[1], solver=solver
        )
        return causal_pass(latent_filter, poses, ks)[0]

    def predict_ahead(self, poses: np.ndarray, k: int = 1, solver: str = "newton") -> np.ndarray:
        """Row t: the pose predicted for frame t+k from frames <= t (:meth:`predict_horizons`).

        Adding the restored change rather than the restored pose itself keeps what
        the model cannot represent about the current pose (a recording a little off
        the training manifold) instead of snapping it away;
        ``benchmarks/predict_quality.py`` measures both against the baselines.
        """
        if isinstance(k, bool) or not isinstance(k, int | np.integer) or k < 1:
            raise ValueError(f"k must be >= 1, got {k}")
        return self.predict_horizons(poses, [int(k)], solver=solver)[int(k)]

    def predict_next(self, poses: np.ndarray) -> np.ndarray:
        """Row t: the pose predicted for frame t+1 from frames <= t."""
        return self.predict_ahead(poses, 1)

    def reconstruct(self) -> np.ndarray:
        """Restored training poses y(x_t) (the paper's Fig. 16)."""
        self._check_fitted()
        pose, _ = self.posterior_.latent_to_pose(self.latent_)
        return pose
