"""Training a model from recordings: the one path behind ``nao-gpdm train``/``fit``, the
trainer node and the demo.

Three steps, each usable alone::

    config = TrainingConfig(n_outer=50)                    # validated on creation
    data = load_training_data(["bags/walk_forward"], config)   # nao_gpdm.datasets
    model = train(data, config, progress=print)            # a fitted GPDM
    report = write_training_report(model, data, "walk.npz")    # nao_gpdm.training_report

This module holds the configuration (:class:`TrainingConfig`, checked on
creation; a bad field is a :class:`TrainingConfigError` naming it), the progress
reported after each outer iteration (:class:`TrainingProgress`) and the fit
(:func:`train`). Reading recordings into training arrays - which frames, which
joints, which errors - is :mod:`nao_gpdm.datasets`; scoring the fit and writing
the model file with its report is :mod:`nao_gpdm.training_report`.
"""

from __future__ import annotations

import logging
import time
from collections import Counter
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

from nao_gpdm.correction import DEFAULT_N_FOLDS, fit_correction
from nao_gpdm.cycle import judge_cycle
from nao_gpdm.exceptions import ParameterError
from nao_gpdm.gpdm import (
    DYNAMICS_ORDERS,
    DYNAMICS_SCHEDULES,
    FIXED_DYNAMICS,
    GPDM,
    OPTIMIZERS,
    FitProgress,
)
from nao_gpdm.joints import DEFAULT_JOINT_NAMES
from nao_gpdm.latent_kernels import DynamicsKernel
from nao_gpdm.posterior import APPROXIMATIONS
from nao_gpdm.reduction import REDUCTION_NAMES
from nao_gpdm.reporting import format_duration
from nao_gpdm.validation import check_bool, check_choice, check_int, check_real, is_real

if TYPE_CHECKING:
    from nao_gpdm.datasets import TrainingData

__all__ = [
    "TrainingConfig",
    "TrainingConfigError",
    "TrainingProgress",
    "every_fold_step",
    "parse_reduction_params",
    "train",
]


class TrainingConfigError(ParameterError):
    """A bad training parameter; ``field`` names it (as in :class:`TrainingConfig`)."""


# -- configuration -----------------------------------------------------------------------------


#: The product's defaults where it departs from the paper (see :class:`TrainingConfig`):
#: the reductions' parameters (``standardize`` may set a scale floor, rad), the joint
#: noise floor and how the dynamics hyper-parameters are fitted.
PRODUCT_REDUCTION_PARAMS: dict[str, Any] = {"standardize": 0.01}
#: PCA's instead: the centred angles unscaled (Wang's initialisation), so a joint moves
#: the latent space by how far it moves (:func:`product_reduction_params`).
PRODUCT_PCA_PARAMS: dict[str, Any] = {"standardize": False}
PRODUCT_JOINT_NOISE_FLOOR: float | None = 0.01
PRODUCT_DYNAMICS_SCHEDULE = "anneal"
PRODUCT_REDUCTION = "pca"
PRODUCT_DYNAMICS_ORDER = 2
#: ``TrainingConfig.correction``: the stacked joint-space correction of
#: :mod:`nao_gpdm.correction` (fitted by five blocked folds of the same configuration),
#: or none (the GPDM's own predictions, the paper's).
CORRECTIONS = ("stacked", "none")
#: Folds of the stacked correction's blocked cross-validation (each one more fit).
CORRECTION_FOLDS = DEFAULT_N_FOLDS
#: The dynamics noise variances (alpha4) the cycle check's refits start from and, with
#: the anneal or fixed schedule, hold (instead of Wang, Fleet & Hertzmann's 2e-6), in
#: this order; the first whose rollout keeps the cycle is kept (:func:`train`).
CYCLE_REFIT_NOISES: tuple[float, ...] = (1e-4, 3e-4, 1e-3)

log = logging.getLogger(__name__)

#: ``TrainingConfig.reduction_params`` when not given, resolved on creation to
#: :func:`product_reduction_params` of the configuration's reduction.
_PRODUCT_PARAMS: Mapping[str, Any] = MappingProxyType({})
#: The paper's values of the fields where the product's defaults depart from it
#: (:meth:`TrainingConfig.paper`, ``--paper``).
PAPER_FIELDS: Mapping[str, Any] = MappingProxyType(
    {
        "reduction": "rbf_ht_a",
        "reduction_params": {},
        "dynamics_order": 1,
        "dynamics_schedule": "free",
        "joint_noise_floor": None,
        "correction": "none",
        "optimizer": "L-BFGS-B-bounded",
        "n_restarts": 2,
        "cycle_check": False,
    }
)


@dataclass(frozen=True)
class TrainingConfig:
    """Everything that decides a trained model, checked on creation.

    ``joint_names`` empty means every joint of the first input, in its order.
    ``rate_hz`` is the rate bags (and Webots ``.motion`` files) are resampled to
    and so the model's time step; 0 (the default): the first input's own rate, so a
    recording made at 10-30 Hz through NAOqi is modelled at the rate a stream of it
    arrives at, not interpolated up to 100 Hz (the DCM's 100 Hz recordings read 100);
    ``.npz``/``.csv`` motion files keep their own (:mod:`nao_gpdm.datasets`).
    ``reduction_params`` are keyword arguments of
    :func:`nao_gpdm.reduction.make_reduction` (kernel parameters such as
    ``sigma``, ``xi2``, ``degree``; ``standardize``); what it leaves out keeps the
    reduction's defaults (RBF-HT set A for ``rbf_ht_a``). ``dynamics_schedule`` is
    :class:`~nao_gpdm.gpdm.GPDM`'s: ``"free"`` (the paper's) or ``"fixed"`` /
    ``"anneal"``, which hold the dynamics hyper-parameters at Wang, Fleet & Hertzmann's
    fixed values for the whole fit / its first half. ``approximation`` is ``"exact"``
    (METHOD.md §3) or ``"sparse"``, both GPs through ``inducing_points`` inducing
    inputs (:mod:`nao_gpdm.sparse`: O(N M^2) instead of O(N^3), for long recordings).

    The defaults are the paper's model (B-GPDM, 3-D, I=50, L=10) with the product's
    departures, each measured (:data:`PAPER_FIELDS` are the paper's values,
    :meth:`paper` its configuration; it fits with ``optimizer="L-BFGS-B-bounded"``, the
    noise variances as logarithms bounded at their floor, and from three starts
    (``n_restarts=2``, the lowest L kept), with which the paper's model reaches the L of
    Wang's own code on the shipped walk; the product's fits keep plain L-BFGS-B, which
    fitted the hand wave better at the same budget and gained nothing in prediction, and
    one start (a lower L is not a better rollout: :class:`~nao_gpdm.gpdm.GPDM`'s
    ``dynamics_schedule``); the study runs :class:`~nao_gpdm.gpdm.GPDM`'s defaults, the paper's model
    with plain L-BFGS-B):

    - ``reduction="pca"`` of the unscaled centred angles (``standardize=False``; Wang's
      initialisation) instead of RBF-HT set A kernel PCA, and ``dynamics_order=2``
      (x_t from x_{t-1} and x_{t-2}: the dynamics carry velocity, so phases that pass one
      pose in opposite directions do not collide);
    - a 0.01 rad noise floor on each joint (``joint_noise_floor``, about 6.5 encoder
      counts; kernel reductions also get a 0.01 rad floor on their per-joint scale,
      ``{"standardize": 0.01}``), so joints that hold still within a few counts do not
      take the latent space (METHOD.md section 2);
    - ``dynamics_schedule="anneal"``: the dynamics hyper-parameters held at Wang, Fleet &
      Hertzmann's values for the first half of the fit;
    - ``correction="stacked"``: the published predictions are the stacked correction of
      :mod:`nao_gpdm.correction` (five more fits, on blocked folds of the training frames);
    - ``cycle_check=True``: where the fit's mean rollout (what generate mode publishes)
      does not keep the training cycle (:func:`nao_gpdm.cycle.judge_cycle`), up to three
      refits with more dynamics noise (:data:`CYCLE_REFIT_NOISES`), the first whose
      rollout does kept (:func:`train`). Of the six recordings of
      ``benchmarks/generate.py`` only the shipped lateral walk's fit fails the check; its
      first refit keeps the cycle. Of the four sim-recorded ones, at I=50, the hand wave's
      third refit keeps it, the Webots walk's and side step's refits do not (the first
      fits stay).

    Measured with ``benchmarks/predict_quality.py --sim --n-outer 30`` on the ten
    recordings the project has, at 1-10 steps, the (recording, horizon) pairs where the
    predictions beat every simple predictor, the geometric-mean skill and the worst: the
    defaults 39 of 40, 0.81, 1.06 before the cycle check, 32 of 40, 0.82, 1.33 with it (at
    I=30 the sim walk's fit fails the check and its refit predicts worse; at the
    defaults' I=50 that fit keeps its cycle, and the defaults get 38 of 40, 0.80, 1.06
    with the check and without it, 52 and 50 of 60 pairs at 1-50 steps); the same GPDM
    without the correction 25 of 40, 0.92, 1.45; the previous defaults (kernel PCA, first
    order, floors, anneal) 18 of 40, 1.10, 3.3, with the correction 36 of 40, 0.86; the
    paper's model 5 of 40, 2.15, 14.5. The
    mean rollout (``benchmarks/generate.py``) keeps the recorded cycle (period within 5 %,
    amplitude at least 0.8 of one recorded cycle's) on 6 of 6 recordings (the shipped
    lateral walk's after the cycle check's refit; without it the rollout dies after
    3.6 s) against 2 of 6 for the previous defaults.
    :data:`PRODUCT_REDUCTION_PARAMS`, :data:`PRODUCT_PCA_PARAMS` and
    :data:`PRODUCT_JOINT_NOISE_FLOOR` are the defaults the command line and the trainer
    node merge their options into (:func:`with_product_floors`).

    Raises:
        TrainingConfigError: a field with a bad value (``field`` names it).
    """

    topic: str = "/joint_states"
    joint_names: tuple[str, ...] = DEFAULT_JOINT_NAMES
    rate_hz: float = 0.0
    start_frame: int = 0
    n_frames: int = 500
    reduction: str = PRODUCT_REDUCTION
    reduction_params: Mapping[str, Any] = field(default_factory=lambda: _PRODUCT_PARAMS)
    n_components: int = 3
    balanced: bool = True
    dynamics_order: int = PRODUCT_DYNAMICS_ORDER
    dynamics_schedule: str = PRODUCT_DYNAMICS_SCHEDULE
    joint_noise_floor: float | None = PRODUCT_JOINT_NOISE_FLOOR
    n_outer: int = 50
    n_inner: int = 10
    optimizer: str = "L-BFGS-B"
    seed: int = 0
    n_restarts: int = 0
    approximation: str = "exact"
    inducing_points: int = 100
    correction: str = "stacked"
    cycle_check: bool = True

    def __post_init__(self) -> None:
        def fail(name: str, message: str) -> None:
            raise TrainingConfigError(name, message)

        if self.correction not in CORRECTIONS:
            fail("correction", f"must be one of {CORRECTIONS}, got {self.correction!r}")

        def set_(name: str, value: Any) -> None:
            object.__setattr__(self, name, value)

        if not isinstance(self.topic, str) or not self.topic.strip():
            fail("topic", f"must be a topic name, got {self.topic!r}")
        set_("topic", self.topic.strip())
        if isinstance(self.joint_names, str):
            fail(
                "joint_names", f"must be a list of joint names, got the string {self.joint_names!r}"
            )
        names = tuple(self.joint_names)
        if not all(isinstance(n, str) and n.strip() for n in names):
            fail("joint_names", f"every entry must be a non-empty name, got {list(names)!r}")
        names = tuple(n.strip() for n in names)
        repeated = sorted(n for n, c in Counter(names).items() if c > 1)
        if repeated:
            fail("joint_names", f"repeated: {', '.join(repeated)}")
        set_("joint_names", names)
        if not (is_real(self.rate_hz) and self.rate_hz >= 0):
            fail(
                "rate_hz",
                f"must be a positive number (Hz), or 0 for the recording's own, "
                f"got {self.rate_hz!r}",
            )
        set_("rate_hz", float(self.rate_hz))
        for name, minimum in (
            ("n_components", 1),
            ("start_frame", 0),
            ("n_outer", 1),
            ("n_inner", 0),
            ("seed", 0),
            ("n_restarts", 0),
            ("inducing_points", 1),
        ):
            set_(name, check_int(name, getattr(self, name), minimum, error=TrainingConfigError))
        # A dynamics model needs a few steps, and more frames than latent dimensions.
        least = max(3, self.n_components + 1)
        set_("n_frames", check_int("n_frames", self.n_frames, least, error=TrainingConfigError))
        set_("balanced", check_bool("balanced", self.balanced, error=TrainingConfigError))
        set_("cycle_check", check_bool("cycle_check", self.cycle_check, error=TrainingConfigError))
        set_(
            "joint_noise_floor",
            check_real(
                "joint_noise_floor",
                self.joint_noise_floor,
                positive=True,
                optional=True,
                error=TrainingConfigError,
            ),
        )
        if self.dynamics_order not in DYNAMICS_ORDERS or isinstance(self.dynamics_order, bool):
            fail(
                "dynamics_order",
                f"must be one of {', '.join(map(str, DYNAMICS_ORDERS))}, got {self.dynamics_order!r}",
            )
        check_choice("optimizer", self.optimizer, OPTIMIZERS, error=TrainingConfigError)
        check_choice(
            "dynamics_schedule",
            self.dynamics_schedule,
            DYNAMICS_SCHEDULES,
            error=TrainingConfigError,
        )
        check_choice("reduction", self.reduction, REDUCTION_NAMES, error=TrainingConfigError)
        check_choice("approximation", self.approximation, APPROXIMATIONS, error=TrainingConfigError)
        if self.reduction_params is _PRODUCT_PARAMS:  # not given: the product's
            set_("reduction_params", product_reduction_params(self.reduction))
        if not isinstance(self.reduction_params, Mapping) or not all(
            isinstance(k, str) for k in self.reduction_params
        ):
            fail("reduction_params", f"must map names to values, got {self.reduction_params!r}")
        params = dict(self.reduction_params)
        set_("reduction_params", params)
        from nao_gpdm.reduction import make_reduction

        try:
            make_reduction(self.reduction, n_components=self.n_components, **params)
        except (ValueError, TypeError) as exc:
            # A parameter the caller passed (sigma) stays named; the reduction's own name
            # for the whole set (kernel_params) means nothing here, where it is reduction_params.
            if isinstance(exc, ParameterError) and exc.field not in params:
                reason = exc.reason
            else:
                reason = str(exc)
            fail("reduction_params", f"{reason} (reduction {self.reduction!r})")

    @classmethod
    def paper(cls, **changes: Any) -> TrainingConfig:
        """The paper's configuration: the defaults without the product's departures
        (:data:`PAPER_FIELDS`)."""
        return cls(**{**PAPER_FIELDS, **changes})

    def to_dict(self) -> dict[str, Any]:
        """JSON-able, and ``TrainingConfig(**config.to_dict())`` gives the same config."""
        out = asdict(self)
        out["joint_names"] = list(self.joint_names)
        out["reduction_params"] = dict(self.reduction_params)
        return out

    def make_model(self, callback: Callable[[FitProgress], None] | None = None) -> GPDM:
        """The unfitted estimator this configuration describes."""
        return GPDM(
            n_components=self.n_components,
            reduction=self.reduction,
            reduction_params=dict(self.reduction_params) or None,
            balanced=self.balanced,
            dynamics_order=self.dynamics_order,
            dynamics_schedule=self.dynamics_schedule,
            joint_noise_floor=self.joint_noise_floor,
            n_outer=self.n_outer,
            n_inner=self.n_inner,
            optimizer=self.optimizer,
            seed=self.seed,
            n_restarts=self.n_restarts,
            callback=callback,
            approximation=self.approximation,
            inducing_points=self.inducing_points,
        )


def product_reduction_params(reduction: str) -> dict[str, Any]:
    """The product's parameters of ``reduction``: PCA of the unscaled centred angles
    (:data:`PRODUCT_PCA_PARAMS`, measured best), the kernel reductions (whose kernel
    parameters are the paper's, for z-scored poses) with the 0.01 rad scale floor
    (:data:`PRODUCT_REDUCTION_PARAMS`)."""
    return dict(PRODUCT_PCA_PARAMS if reduction == "pca" else PRODUCT_REDUCTION_PARAMS)


def with_product_floors(
    reduction_params: Mapping[str, Any], joint_noise_floor: float | None, reduction: str
) -> dict[str, Any]:
    """The ``reduction_params`` and ``joint_noise_floor`` fields of a configuration whose
    options were given on a command line or as node parameters: merged into the
    product's defaults for ``reduction``, and a joint noise floor of 0 meaning none."""
    return {
        "reduction_params": {**product_reduction_params(reduction), **reduction_params},
        "joint_noise_floor": joint_noise_floor or None,
    }


def parse_reduction_params(items: Sequence[str]) -> dict[str, Any]:
    """``["sigma=3.5", "degree=2", "sigma=null"]`` -> ``{"sigma": None, "degree": 2}``.

    Values are read as YAML scalars (numbers, ``true``/``false``, ``null``); the
    last of a repeated name wins.

    Raises:
        TrainingConfigError: an item that is not ``name=scalar`` (``field`` is
            ``reduction_params``).
    """
    import yaml

    params: dict[str, Any] = {}
    for item in items:
        name, sep, text = str(item).partition("=")
        name = name.strip()
        if not sep or not name.isidentifier():
            raise TrainingConfigError(
                "reduction_params", f"{item!r} is not of the form name=value (e.g. sigma=3.5)"
            )
        try:
            value = yaml.safe_load(text) if text.strip() else None
        except yaml.YAMLError as exc:
            raise TrainingConfigError("reduction_params", f"{item!r}: {exc}") from None
        if isinstance(value, (dict, list)):
            raise TrainingConfigError("reduction_params", f"{item!r}: the value must be a scalar")
        if isinstance(value, str):
            # YAML 1.1 reads 1e-2 (no dot) as a string; a number is what was meant.
            try:
                value = float(value)
            except ValueError:
                pass
        params[name] = value
    return params


# -- progress ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class TrainingProgress:
    """After each outer iteration: where the fit is and how long the rest should take.

    ``elapsed_s`` counts from the start of :func:`train` (reduction included);
    ``eta_s`` extrapolates the mean time per outer iteration so far.
    """

    iteration: int
    n_iterations: int
    objective: float
    elapsed_s: float
    eta_s: float
    evaluations: int
    #: which fit: ``"fit"`` (the model), or ``"correction fold j/n"`` (a fold of the
    #: stacked correction's cross-validation, after it; ``eta_s`` is that fold's)
    stage: str = "fit"

    def __str__(self) -> str:
        where = "" if self.stage == "fit" else f"{self.stage}, "
        return (
            f"{where}iteration {self.iteration}/{self.n_iterations}: "
            f"objective {self.objective:.6g}, "
            f"{self.evaluations} evaluations, elapsed {format_duration(self.elapsed_s)}, "
            f"ETA {format_duration(self.eta_s)}"
        )


def every_fold_step(
    progress: Callable[[TrainingProgress], None], every: int = 10
) -> Callable[[TrainingProgress], None]:
    """``progress`` for every step of the model's fit but only every ``every``-th (and the
    last) outer iteration of each correction fold: what a terminal wants to read (five
    folds would print five times the fit's lines), where a log or a monitor keeps all."""

    def thinned(step: TrainingProgress) -> None:
        if step.stage == "fit" or step.iteration % every == 0:
            progress(step)
        elif step.iteration == step.n_iterations:
            progress(step)

    return thinned


# -- fitting -----------------------------------------------------------------------------------


def train(
    data: TrainingData,
    config: TrainingConfig | None = None,
    progress: Callable[[TrainingProgress], None] | None = None,
    threads: int | None = None,
) -> GPDM:
    """Fit the (B-)GPDM of ``config`` (default ``data.config``) to ``data.sequences``;
    with ``config.cycle_check``, where its mean rollout does not keep the training cycle,
    refit with more dynamics noise (:func:`_keep_the_cycle`); then
    (``config.correction == "stacked"``) the kept model's stacked correction
    (:func:`nao_gpdm.correction.fit_correction`, :data:`CORRECTION_FOLDS` more fits of
    the kept model's configuration).

    ``progress`` is called after each outer iteration of every fit with a
    :class:`TrainingProgress` (its ``stage`` says which fit); an exception it raises
    stops the training and propagates. ``threads`` sets every fit's
    :class:`~nao_gpdm.gpdm.GPDM` ``threads`` (None: the estimator's default; a
    process-pool worker wants 1).
    """
    config = config or data.config
    start = time.perf_counter()

    def reporter(stage: str) -> Callable[[FitProgress], None] | None:
        if progress is None:
            return None

        def report(step: FitProgress) -> None:
            per_iteration = step.elapsed_s / step.iteration
            progress(
                TrainingProgress(
                    iteration=step.iteration,
                    n_iterations=step.n_iterations,
                    objective=step.objective,
                    elapsed_s=time.perf_counter() - start,
                    eta_s=per_iteration * (step.n_iterations - step.iteration),
                    evaluations=step.evaluations,
                    stage=stage,
                )
            )

        return report

    def make_model(stage: str) -> GPDM:
        model = config.make_model(callback=reporter(stage))
        if threads is not None:
            model.set_params(threads=threads)
        return model

    def fitted(stage: str, dynamics: DynamicsKernel | None = None) -> GPDM:
        model = make_model(stage)
        model.set_params(dynamics_kernel=dynamics)
        model.fit(data.sequences, data.joint_names)
        # The callback is for this run only; a saved or reused model must not call it.
        model.callback = None
        return model

    model = fitted("fit")
    if config.cycle_check:
        model = _keep_the_cycle(model, data, fitted)
    if config.correction == "stacked":
        folds = iter(range(1, CORRECTION_FOLDS + 1))
        dynamics = model.dynamics_kernel  # the folds fit what was kept

        def fold_model() -> GPDM:
            fold = make_model(f"correction fold {next(folds)}/{CORRECTION_FOLDS}")
            fold.set_params(dynamics_kernel=dynamics)
            return fold

        # the weights are fitted on passes over frames each fold's model never saw
        model.correction_ = fit_correction(
            data.sequences, fold_model, data.joint_names, n_folds=CORRECTION_FOLDS
        )
    return model


def _keep_the_cycle(
    model: GPDM, data: TrainingData, fitted: Callable[[str, DynamicsKernel | None], GPDM]
) -> GPDM:
    """``model``, or where its mean rollout does not keep the training cycle (the first
    sequence's, :func:`nao_gpdm.cycle.judge_cycle`) the first refit from the dynamics
    noises :data:`CYCLE_REFIT_NOISES` whose rollout does; ``model`` when none does or
    the training frames show no period.

    Why: generate mode publishes this rollout, and a fit whose latent nearly stops
    where the motion pauses (the shipped lateral walk stops in double support twice a
    cycle) has a mean map that cannot set off again, so the robot is driven into a
    held pose. A larger dynamics noise held through the anneal keeps the latent moving
    there. As a default for every fit it lost other recordings (README), so it is only
    tried where the default fails, and judged by the same test.
    """
    first = judge_cycle(model, data.sequences[0], data.rate_hz)
    if not first.periodic or first.keeps_cycle:
        return model
    log.info("the fit's mean rollout %s; refitting with more dynamics noise", first.summary())
    held = FIXED_DYNAMICS
    for index, noise in enumerate(CYCLE_REFIT_NOISES, 1):
        dynamics = DynamicsKernel(
            held["alpha1"], held["alpha2"], held["alpha3"], noise, noise_floor=model.noise_floor
        )
        stage = f"cycle refit {index}/{len(CYCLE_REFIT_NOISES)}"
        candidate = fitted(stage, dynamics)
        verdict = judge_cycle(candidate, data.sequences[0], data.rate_hz)
        log.info("%s (dynamics noise %g): the rollout %s", stage, noise, verdict.summary())
        if verdict.keeps_cycle:
            return candidate
    log.warning(
        "no refit's mean rollout keeps the training cycle either: keeping the first fit "
        "(generate mode will hold a pose where its rollout dies)"
    )
    return model
