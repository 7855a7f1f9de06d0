"""Online latent filtering and next-state prediction for a fitted GPDM (ROS-free).

The predictor node is a thin adapter over :class:`LatentFilter`: each incoming
pose (radians, in the model's joint order, NaN for a joint the message did not
carry) goes through :meth:`LatentFilter.step`, which infers the current latent
(METHOD.md §3, the previous latent as prior), moves it one and ``horizon`` steps
with the dynamics mean, and restores the poses. :meth:`GPDM.predict_ahead
<nao_gpdm.gpdm.GPDM.predict_ahead>`, the evaluation, the study and the demo
predict through the same method, so every reported error is the predictor's.

Joints that are not observed drop out of the likelihood: the sum runs over the
observed joints and the ``M/2 ln s`` term uses their count.

If the Newton solver (:class:`nao_gpdm.online.fast.FastPosterior`) fails
(non-finite values, no convergence) the frame is solved by the scipy reference
(:meth:`GPDMPosterior.reference_infer <nao_gpdm.posterior.GPDMPosterior.reference_infer>`)
instead and ``fallbacks_`` counts it. A filter never returns a non-finite latent.

With a :class:`~nao_gpdm.correction.StackedCorrection`, the published horizon is the
correction's mix of the model's prediction and the simple predictors' (last pose,
constant velocity, the ridge AR) from the recent poses; the model's own stays in
:attr:`FilterStep.gpdm_horizon`. :func:`causal_pass` is one pass over a recording.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from nao_gpdm.correction import StackedCorrection
from nao_gpdm.online.fast import FastPosterior
from nao_gpdm.posterior import GPDMPosterior, InferenceTarget, LatentPrior

__all__ = ["PRIORS", "PULL_CHECK", "SOLVERS", "FilterStep", "LatentFilter", "causal_pass"]

SOLVERS = ("newton", "scipy")
#: With a prior, a frame whose optimum lies more than this many prior standard
#: deviations from the prediction is searched from the best training latent too (see
#: ``check_training``). On benchmarks/scale.py's 500-frame exact model (4 held-out
#: walks) it takes the Newton filter's 1- and 10-step RMSE from 0.0038 / 0.0243 to
#: 0.0024 / 0.0202, at most the scipy reference's, searching on ~12 % of the frames
#: (~+10 % CPU per message); 1.5 was already worse than the reference at 10 steps.
PULL_CHECK = 1.25
PRIORS = ("widened", "spec")


@dataclass(frozen=True)
class FilterStep:
    """What one observed pose gives (poses in the model's joint order, radians).

    ``next_pose`` and ``horizon`` are the observed pose plus the restored change
    (see :meth:`nao_gpdm.gpdm.GPDM.predict_ahead`); joints that were not observed get the
    restored pose itself. ``horizon[i]`` is the pose ``i + 1`` steps ahead, so
    ``horizon[0] == next_pose``. With a correction, ``horizon`` (and so
    ``next_pose``) is the corrected prediction and ``gpdm_horizon`` the model's own;
    without one they are the same array. Nothing is clamped here: the joint limits
    are the adapter's business.
    """

    latent: np.ndarray  # (d,)
    next_latent: np.ndarray  # (d,)
    next_latent_variance: float  # sigma_X^2 of the dynamics prediction
    next_pose: np.ndarray  # (M,)
    next_pose_variance: np.ndarray  # (M,) restored-pose variance at next_latent
    horizon: np.ndarray  # (horizon, M), corrected when the filter has a correction
    observed: np.ndarray  # (M,) bool, the joints the pose carried
    gpdm_horizon: np.ndarray  # (horizon, M), the model's prediction before any correction


class LatentFilter:
    """Filter observed poses into latent points and predict ahead.

    Not thread-safe (the solver reuses work buffers): one filter per stream.

    Parameters
    ----------
    model : a fitted :class:`~nao_gpdm.gpdm.GPDM`, or its
        :class:`~nao_gpdm.posterior.GPDMPosterior`.
    horizon : number of poses predicted ahead (>= 1).
    min_observed : fewest observed (finite) joints a pose needs; fewer raises ValueError.
    solver : ``"newton"`` (the fast solver) or ``"scipy"`` (the reference:
        :meth:`GPDMPosterior.reference_infer` and the posterior's own predictive
        equations; for comparisons and benchmarks).
    check_training : with a prior, also evaluate the objective at every training
        latent (cheap: their restored poses and variances are fixed) and search from
        the best of them too when it beats the optimum found from the prediction or
        that optimum is more than :data:`PULL_CHECK` prior standard deviations from
        the prediction, so a filter on a wrong branch of the trajectory (a push, a
        skipped stretch) finds the motion again. The reference searches from the
        single training latent whose pose is nearest on every frame.
    n_starts : without a prior (first pose, after :meth:`reset`), how many starts to
        search from: the training latents with the lowest objective, keeping only
        those more than one length-scale apart.
    prior : the variance of the dynamics prior on the next latent. ``"widened"``
        (default): ``sigma_X^2(x_prev)`` plus the mean squared training step, a
        deviation from METHOD.md §3 (see :meth:`nao_gpdm.gpdm.GPDM.infer_latent`
        for why); ``"spec"``: ``sigma_X^2(x_prev)`` alone, the spec's formula.
    fast : a :class:`FastPosterior` of the same posterior to share (its arrays take
        a fraction of a second to build); None builds one.
    correction : a fitted :class:`~nao_gpdm.correction.StackedCorrection` of the
        model's joints, applied to every horizon :meth:`step` predicts; None (default)
        publishes the model's prediction.

    Attributes
    ----------
    correction : the correction given (None: the model's predictions are published).
    latent_ : the last inferred latent (None before the first pose / after reset).
    fallbacks_ : frames the Newton solver could not solve, solved by the scipy path.
    checks_ : frames searched from a training latent as well (see ``check_training``).
    n_steps_ : poses processed.
    iterations_ : objective evaluations of the last :meth:`infer`.
    """

    def __init__(
        self,
        model: GPDMPosterior | object,
        horizon: int = 10,
        min_observed: int | None = None,
        solver: str = "newton",
        check_training: bool = True,
        n_starts: int = 3,
        prior: str = "widened",
        fast: FastPosterior | None = None,
        correction: StackedCorrection | None = None,
    ) -> None:
        # A GPDM is taken by its posterior: the filter depends on the fitted state only.
        posterior = getattr(model, "posterior_", model)
        if not isinstance(posterior, GPDMPosterior):
            raise ValueError("the model is not fitted")
        if not (isinstance(horizon, int | np.integer) and horizon >= 1):
            raise ValueError(f"horizon must be an integer >= 1, got {horizon!r}")
        if solver not in SOLVERS:
            raise ValueError(f"solver must be one of {SOLVERS}, got {solver!r}")
        if not (isinstance(n_starts, int | np.integer) and n_starts >= 1):
            raise ValueError(f"n_starts must be an integer >= 1, got {n_starts!r}")
        if prior not in PRIORS:
            raise ValueError(f"prior must be one of {PRIORS}, got {prior!r}")
        if fast is not None and fast.posterior is not posterior:
            raise ValueError("fast was built for another posterior")
        if correction is not None:
            if not isinstance(correction, StackedCorrection) or not hasattr(correction, "weights_"):
                raise ValueError("correction must be a fitted StackedCorrection")
            if correction.n_features_in_ != posterior.n_joints:
                raise ValueError(
                    f"the correction was fitted for {correction.n_features_in_} joints, "
                    f"the model has {posterior.n_joints}"
                )
        self.correction = correction
        self.posterior = posterior
        self.horizon = int(horizon)
        n_joints = posterior.n_joints
        self.n_joints = n_joints
        self.min_observed = (
            max(1, (n_joints + 1) // 2) if min_observed is None else int(min_observed)
        )
        if not 1 <= self.min_observed <= n_joints:
            raise ValueError(f"min_observed must be between 1 and {n_joints}, got {min_observed!r}")
        self.solver = solver
        self.check_training = bool(check_training)
        self.n_starts = int(n_starts)
        self.fast_ = fast if fast is not None else FastPosterior(posterior)
        self.prior = prior
        self._prior_widening = posterior.step_variance if prior == "widened" else 0.0
        self.latent_: np.ndarray | None = None
        # the latent before latent_ (a second-order model's prior needs both)
        self._previous: np.ndarray | None = None
        self.fallbacks_ = 0
        self.checks_ = 0
        self.n_steps_ = 0
        self.iterations_ = 0
        # (latent it was computed from, dynamics mean, prior variance) of the last step.
        self._prior_cache: tuple[np.ndarray, np.ndarray, float] | None = None
        self._hessian: list[list[float]] | None = None
        # the correction's recent poses, oldest first (unobserved joints: restored)
        self._recent_poses: np.ndarray | None = None

    def reset(self) -> None:
        """Forget the previous latent (the next pose is inferred without a prior) and
        the recent poses (the correction's history starts again)."""
        self.latent_ = None
        self._previous = None
        self._prior_cache = None
        self._hessian = None
        self._recent_poses = None

    def _published(
        self,
        pose: np.ndarray,
        observed: np.ndarray,
        restored: np.ndarray,
        ahead: np.ndarray,
        steps: int = 1,
    ) -> np.ndarray:
        """``ahead`` corrected from the recent poses (``ahead`` itself without a
        correction). ``restored``, the model's pose at the current latent, stands in
        for the joints ``pose`` did not carry; the ``steps - 1`` frames no message came
        for are the straight line to it, as a bag's are resampled for training."""
        if self.correction is None:
            return ahead
        current = np.where(observed, pose, restored)
        recent = self._recent_poses
        if recent is None:
            recent = self._recent_poses = np.repeat(current[None], self.correction.window_, 0)
            return self.correction.combine(ahead, recent)
        if steps == 1:  # shifted in place: one row in, the oldest out
            recent[:-1] = recent[1:]
            recent[-1] = current
            return self.correction.combine(ahead, recent)
        last = recent[-1].copy()
        n = min(steps, len(recent))
        recent[: len(recent) - n] = recent[n:]
        fractions = np.arange(steps - n + 1, steps + 1) / steps
        recent[len(recent) - n :] = last + fractions[:, None] * (current - last)
        return self.correction.combine(ahead, recent)

    # -- input checks -----------------------------------------------------------------
    def _observed(self, pose: np.ndarray) -> np.ndarray:
        pose = np.asarray(pose, dtype=float)
        if pose.shape != (self.n_joints,):
            raise ValueError(f"a pose must have {self.n_joints} joints, got shape {pose.shape}")
        observed = np.isfinite(pose)
        if int(observed.sum()) < self.min_observed:
            raise ValueError(
                f"only {int(observed.sum())} of {self.n_joints} joints are finite; "
                f"at least {self.min_observed} are needed"
            )
        return observed

    def _check_observed(self, pose: np.ndarray, observed: np.ndarray) -> np.ndarray:
        observed = np.asarray(observed)
        if observed.shape != (self.n_joints,) or observed.dtype != bool:
            raise ValueError(
                f"observed must be a boolean array of {self.n_joints} joints, got "
                f"{observed.dtype} of shape {observed.shape}"
            )
        if not np.all(np.isfinite(pose[observed])):
            raise ValueError("a joint marked observed is NaN or inf")
        if int(observed.sum()) < self.min_observed:
            raise ValueError(
                f"only {int(observed.sum())} of {self.n_joints} joints are observed; "
                f"at least {self.min_observed} are needed"
            )
        return observed

    def _check_latent(self, latent: np.ndarray) -> np.ndarray:
        latent = np.asarray(latent, dtype=float)
        dim = self.posterior.n_components
        if latent.shape != (dim,):
            raise ValueError(
                f"a latent point must have {dim} coordinates, got shape {latent.shape}"
            )
        if not np.all(np.isfinite(latent)):
            raise ValueError("the previous latent contains NaN or inf")
        return latent

    # -- inference ----------------------------------------------------------------------
    def infer(
        self,
        pose: np.ndarray,
        previous_latent: np.ndarray | None = None,
        observed: np.ndarray | None = None,
    ) -> np.ndarray:
        """MAP latent of ``pose`` (METHOD.md §3); with ``previous_latent`` the prior
        is ``N(mu_X(previous), sigma_X^2(previous) + step variance)`` as in
        :meth:`nao_gpdm.gpdm.GPDM.infer_latent`. Unobserved joints (NaN, or False in ``observed``)
        drop out of the likelihood."""
        pose = np.asarray(pose, dtype=float)
        if pose.shape != (self.n_joints,):
            raise ValueError(f"a pose must have {self.n_joints} joints, got shape {pose.shape}")
        observed = (
            self._observed(pose) if observed is None else self._check_observed(pose, observed)
        )
        prior = None
        if previous_latent is not None:
            state = self._state(previous_latent)
            mean, var = self.fast_.dynamics(state)
            prior = (mean, var + self._prior_widening)
        return self._infer(pose, observed, prior)

    def _state(self, recent: np.ndarray) -> np.ndarray:
        """The dynamics state from the last latent point(s), oldest first (checked)."""
        recent = np.atleast_2d(np.asarray(recent, dtype=float))
        if recent.ndim != 2 or not 1 <= len(recent) <= self.posterior.dynamics_order:
            raise ValueError(
                f"give the last 1 to {self.posterior.dynamics_order} latent point(s), "
                f"got shape {recent.shape}"
            )
        for row in recent:
            self._check_latent(row)
        return self.posterior.dynamics_state(recent)

    def _recent(self) -> np.ndarray:
        """latent_ and, if known, the latent before it (oldest first)."""
        assert self.latent_ is not None  # called with a previous latent only
        if self._previous is None or self.posterior.dynamics_order == 1:
            return self.latent_[None]
        return np.vstack([self._previous, self.latent_])

    def _infer(
        self, pose: np.ndarray, observed: np.ndarray, prior: LatentPrior | None
    ) -> np.ndarray:
        fast = self.fast_
        if self.solver == "scipy":
            self.iterations_ = 0
            return self._scipy_infer(pose, self.posterior.target(pose, observed), prior)
        target = InferenceTarget(pose, observed, fast.mean, fast.w2)
        best: tuple[np.ndarray, float, int] | None = None
        evaluations = 0
        if prior is not None:
            # First step with the previous frame's Hessian: it moved little since.
            best = fast.newton(prior[0], target, prior, hessian=self._hessian)
            self._hessian = fast.last_hessian
            if best is not None:
                evaluations += best[2]
                if self.check_training:
                    # Another basin? The objective at every training latent is cheap.
                    # A training latent's value is not its basin's optimum (s is small
                    # there, so the residual term is large): on the synthetic walk's
                    # held-out frames the reference found a lower optimum than the
                    # prediction's on 73 frames, and on none of them did a training
                    # latent's value beat it. On nine in ten of them the pose had
                    # pulled the optimum more than 1.3 prior standard deviations from
                    # the prediction (median 2.1; 0.37 on the others), so a pull
                    # beyond PULL_CHECK is searched too.
                    values = fast.training_values(target, prior)
                    index = int(np.argmin(values))
                    pull = float(np.sum((best[0] - prior[0]) ** 2))
                    if values[index] < best[1] or pull > PULL_CHECK**2 * prior[1]:
                        self.checks_ += 1
                        other = fast.newton(fast.X[index], target, prior, avoid=best[:2])
                        evaluations += fast.last_evaluations
                        if other is not None and other[1] < best[1]:
                            best = other
        else:
            values = fast.training_values(target, None)
            candidates = np.argsort(values)[: max(10, 4 * self.n_starts)]
            starts: list[np.ndarray] = []
            for index in candidates:
                x = fast.X[index]
                if all(float(np.sum((x - s) ** 2)) > fast.rec_lengthscale**2 for s in starts):
                    starts.append(x)
                    if len(starts) == self.n_starts:
                        break
            for start in starts:
                result = fast.newton(start, target, None)
                if result is None:
                    best = None  # a start that fails: let the reference decide
                    break
                evaluations += result[2]
                if best is None or result[1] < best[1]:
                    best = result
        self.iterations_ = evaluations
        if best is None or not np.all(np.isfinite(best[0])):
            self.fallbacks_ += 1
            return self._scipy_infer(pose, target, prior)
        return best[0]

    def _scipy_infer(
        self, pose: np.ndarray, target: InferenceTarget, prior: LatentPrior | None
    ) -> np.ndarray:
        return self.posterior.reference_infer(target, prior)

    # -- one message --------------------------------------------------------------------
    def step(self, pose: np.ndarray, horizon: int | None = None, steps: int = 1) -> FilterStep:
        """Infer the latent of ``pose`` (using the previous one) and predict ahead.

        ``horizon`` (default :attr:`horizon`) poses are predicted; 1 gives the next
        pose only, which a caller with nobody to send the horizon to can ask for
        (each further pose costs a dynamics step and a restored pose). ``steps``: the
        model steps since the previous pose (a message lost between them, or a stream
        slower than the model): the prior is the dynamics mean that many steps on, its
        variance the steps' variances summed.
        """
        pose = np.asarray(pose, dtype=float)
        observed = self._observed(pose)
        n_ahead = self.horizon if horizon is None else int(horizon)
        if n_ahead < 1:
            raise ValueError(f"horizon must be >= 1, got {horizon!r}")
        if not (isinstance(steps, int | np.integer) and steps >= 1):
            raise ValueError(f"steps must be an integer >= 1, got {steps!r}")
        fast = self.fast_
        if self.solver == "scipy":
            return self._step_reference(pose, observed, n_ahead, steps)
        prior = None
        if self.latent_ is not None:
            cache = self._prior_cache
            if cache is not None and cache[0] is self.latent_:
                prior = (cache[1], cache[2])
            else:  # latent_ was set from outside
                self._previous = None
                mean, var = fast.dynamics(self._state(self.latent_))
                prior = (mean, var + self._prior_widening)
        before = self.latent_  # the latent one model step before this pose's
        if prior is not None and steps > 1:
            assert before is not None
            for _ in range(steps - 1):
                mean, var = prior
                following, step_var = fast.dynamics(
                    self.posterior.dynamics_state(np.vstack([before, mean]))
                )
                before, prior = mean, (following, var + step_var)
        latent = self._infer(pose, observed, prior)
        path = np.empty((n_ahead + 1, fast.dim))
        path[0] = latent
        recent = latent[None] if before is None else np.vstack([before, latent])
        path[1], variance = fast.dynamics(self.posterior.dynamics_state(recent))
        fast.rollout(path[1:], previous=latent)
        if not math.isfinite(float(path.sum())):  # not with finite inputs; never emit it
            raise np.linalg.LinAlgError("the dynamics produced a non-finite latent")
        k = fast.rec_kernel_rows(path)
        restored = fast.poses_of(k)
        pose_variance = fast.latent_variance(k[1]) / fast.w2
        # what the model does not represent about this pose, on the observed joints
        base = pose - restored[0]
        if not observed.all():
            base[~observed] = 0.0
        ahead = restored[1:]
        ahead += base
        published = self._published(pose, observed, restored[0], ahead, steps)
        self._previous = before
        self.latent_ = latent
        self._prior_cache = (latent, path[1].copy(), variance + self._prior_widening)
        self.n_steps_ += 1
        return FilterStep(
            latent=latent,
            next_latent=path[1],
            next_latent_variance=variance,
            next_pose=published[0],
            next_pose_variance=pose_variance,
            horizon=published,
            observed=observed,
            gpdm_horizon=ahead,
        )

    def _step_reference(
        self, pose: np.ndarray, observed: np.ndarray, n_ahead: int, steps: int = 1
    ) -> FilterStep:
        """The scipy reference with the posterior's own predictive equations."""
        posterior = self.posterior
        prior = None
        previous = self.latent_
        if self.latent_ is not None:
            recent = self._recent()
            total = self._prior_widening
            for _ in range(steps):
                mean, var = posterior.predict_next_latent(posterior.dynamics_state(recent)[None])
                total += float(var[0])
                recent = np.vstack([recent[-1], mean[0]])
            previous = recent[-2]
            prior = (recent[-1], total)
        latent = self._infer(pose, observed, prior)
        before = latent if previous is None else previous
        self._previous, self.latent_ = previous, latent
        path = np.empty((n_ahead + 1, latent.shape[0]))
        path[0] = latent
        variance = 0.0
        for i in range(n_ahead):
            recent = np.vstack([path[i - 1] if i > 0 else before, path[i]])
            state = posterior.dynamics_state(recent)
            mean, var = posterior.predict_next_latent(state[None])
            path[i + 1] = mean[0]
            if i == 0:
                variance = float(var[0])
        restored, restored_var = posterior.latent_to_pose(path)
        base = np.where(observed, pose - restored[0], 0.0)
        ahead = restored[1:] + base
        published = self._published(pose, observed, restored[0], ahead, steps)
        self.n_steps_ += 1
        return FilterStep(
            latent=latent,
            next_latent=path[1],
            next_latent_variance=variance,
            next_pose=published[0],
            next_pose_variance=restored_var[1],
            horizon=published,
            observed=observed,
            gpdm_horizon=ahead,
        )

    # -- generation ---------------------------------------------------------------------
    def generate(self, start_latent: np.ndarray, n_steps: int) -> tuple[np.ndarray, np.ndarray]:
        """The dynamics' mean rollout from ``start_latent`` (``n_steps + 1`` latents,
        as :meth:`nao_gpdm.gpdm.GPDM.rollout`) and the restored poses (unclamped).

        ``start_latent``: one latent point, or for a second-order model the last two
        (oldest first; one point starts at rest).
        """
        if not (isinstance(n_steps, int | np.integer) and n_steps >= 0):
            raise ValueError(f"n_steps must be a non-negative integer, got {n_steps!r}")
        recent = np.atleast_2d(np.asarray(start_latent, dtype=float))
        self._state(recent)  # checks
        fast = self.fast_
        path = np.empty((int(n_steps) + 1, fast.dim))
        path[0] = recent[-1]
        fast.rollout(path, previous=recent[-2] if len(recent) > 1 else None)
        return path, fast.poses_of(fast.rec_kernel_rows(path))


def causal_pass(
    latent_filter: LatentFilter, poses: np.ndarray, horizons: Sequence[int]
) -> tuple[dict[int, np.ndarray], dict[int, np.ndarray]]:
    """One causal pass of ``latent_filter`` over ``poses`` (``N x M``, from a reset).

    Returns ``(published, gpdm)``: for each ``k`` in ``horizons`` the ``N x M`` array
    whose row ``t`` predicts frame ``t + k`` from frames ``<= t``, as the filter
    publishes it (:attr:`FilterStep.horizon`) and as the model alone predicts it
    (:attr:`FilterStep.gpdm_horizon`); the same arrays without a correction.

    Raises:
        ValueError: a horizon < 1 or beyond the filter's ``horizon``; a pose the
            filter rejects (see :meth:`LatentFilter.step`).
    """
    ks = [int(k) for k in horizons]
    if not ks or min(ks) < 1 or max(ks) > latent_filter.horizon:
        raise ValueError(
            f"horizons must be in 1 .. {latent_filter.horizon} (the filter's), got {list(horizons)!r}"
        )
    poses = np.atleast_2d(np.asarray(poses, dtype=float))
    latent_filter.reset()
    published = {k: np.empty_like(poses) for k in ks}
    gpdm = published if latent_filter.correction is None else {k: np.empty_like(poses) for k in ks}
    for t, pose in enumerate(poses):
        step = latent_filter.step(pose)
        for k in ks:
            published[k][t] = step.horizon[k - 1]
            gpdm[k][t] = step.gpdm_horizon[k - 1]
    return published, gpdm
