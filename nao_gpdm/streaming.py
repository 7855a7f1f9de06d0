"""A live JointState stream in, predictions out: the predictor node's ROS-free core.

:class:`PredictorSettings` holds what the predictor node's parameters say (the same
names and defaults), checked once when it is made. :class:`StreamPredictor`
takes a model and those settings, then what a JointState message carries
(names, positions, a stamp), and returns either a :class:`Prediction` or a
:class:`Rejection` saying why the message was not used. It never raises on a bad
message: a live robot sends reordered or extra names, drops a joint, glitches a
NaN, repeats or reorders stamps, and one such message must not stop the stream.
Its counters and rolling statistics feed the node's diagnostics. In generate mode
it steps the model's mean rollout instead (:meth:`StreamPredictor.generate_next`).
"""

from __future__ import annotations

import time
from collections import Counter, deque
from collections.abc import Sequence
from dataclasses import dataclass
from enum import StrEnum

import numpy as np

from nao_gpdm.exceptions import ModelMismatchError
from nao_gpdm.gpdm import GPDM
from nao_gpdm.joints import JOINT_LIMITS, JointMapper, limits_arrays
from nao_gpdm.online import FilterStep, LatentFilter
from nao_gpdm.ros_params import NodeParameterError, check_at_least
from nao_gpdm.validation import check_bool, check_choice, check_real, is_real

__all__ = [
    "MODES",
    "RELIABILITIES",
    "ModelMismatchError",  # re-exported: it used to live here
    "Prediction",
    "PredictorSettings",
    "RejectReason",
    "Rejection",
    "RollingStats",
    "StreamPredictor",
]

_NS_PER_S = 1_000_000_000
MODES = ("filter", "generate")
RELIABILITIES = ("reliable", "best_effort")


@dataclass(frozen=True)
class PredictorSettings:
    """What the predictor does: its node parameters but the model and topic names.

    Every field is the node parameter of that name, with its default; the
    constructor checks them all, so a node that built one has nothing left to check.

    Attributes
    ----------
    mode : ``"filter"`` (predict each input) or ``"generate"`` (publish the model's
        mean rollout, no input).
    horizon : poses predicted ahead (>= 1).
    rate_hz : the model's step rate; 0: the rate recorded in the model file.
    reset_gap_s : a stamp gap longer than this restarts the filter without a prior
        (the robot paused, a bag looped); the latent of before says nothing then.
    clamp : clip outputs to the NAO joint limits (needs every model joint in the NAO
        joint table).
    min_observed : fewest finite model joints an input needs; 0: the filter's
        default (half the model's joints).
    start_latent : generate mode's start, one value per latent dimension; empty:
        the first training latent.
    generate_steps : generate mode's poses; 0: forever.
    wait_for_subscribers : generate mode starts once the joint commands have this
        many subscribers; 0: at once.
    input_reliability : ``"reliable"`` or ``"best_effort"`` subscription to the input.
    qos_depth : history depth of the input and the outputs (>= 1); deep, so that
        bursts wait instead of being dropped.
    markers_period_s, diagnostics_period_s : s between RViz markers and between
        diagnostics; 0: none.
    frame_id : the frame of the latent outputs.

    Raises:
        NodeParameterError: a field with a bad value (``field`` names it).
    """

    mode: str = "filter"
    horizon: int = 10
    rate_hz: float = 0.0
    reset_gap_s: float = 0.5
    clamp: bool = True
    min_observed: int = 0
    start_latent: tuple[float, ...] = ()
    generate_steps: int = 0
    wait_for_subscribers: int = 0
    input_reliability: str = "reliable"
    qos_depth: int = 1000
    markers_period_s: float = 1.0
    diagnostics_period_s: float = 1.0
    frame_id: str = "nao_gpdm_latent"

    def __post_init__(self) -> None:
        error = NodeParameterError
        check_choice("mode", self.mode, MODES, error=error)
        check_at_least("horizon", self.horizon, 1)
        rate_hz = check_real("rate_hz", self.rate_hz, minimum=0.0, error=error)
        if not (is_real(self.reset_gap_s) and self.reset_gap_s > 0):
            raise error("reset_gap_s", f"must be positive, got {self.reset_gap_s!r}")
        check_bool("clamp", self.clamp, error=error)
        check_at_least("min_observed", self.min_observed, 0)
        start = tuple(self.start_latent)
        if not all(is_real(value) for value in start):
            raise error("start_latent", f"must be finite numbers, got {list(start)}")
        check_at_least("generate_steps", self.generate_steps, 0)
        check_at_least("wait_for_subscribers", self.wait_for_subscribers, 0)
        check_choice("input_reliability", self.input_reliability, RELIABILITIES, error=error)
        check_at_least("qos_depth", self.qos_depth, 1)
        markers = check_real("markers_period_s", self.markers_period_s, minimum=0.0, error=error)
        diagnostics = check_real(
            "diagnostics_period_s", self.diagnostics_period_s, minimum=0.0, error=error
        )
        if not isinstance(self.frame_id, str):
            raise error("frame_id", f"must be a string, got {self.frame_id!r}")
        # Plain Python values, whatever numeric types they came as.
        for name, value in (
            ("rate_hz", rate_hz),
            ("reset_gap_s", float(self.reset_gap_s)),
            ("start_latent", tuple(float(value) for value in start)),
            ("markers_period_s", markers),
            ("diagnostics_period_s", diagnostics),
        ):
            object.__setattr__(self, name, value)


class RejectReason(StrEnum):
    MALFORMED = "malformed"  # names and positions differ in length, repeated names
    TOO_FEW_JOINTS = "too_few_joints"  # fewer finite model joints than the filter needs
    DUPLICATE_STAMP = "duplicate_stamp"
    OUT_OF_ORDER = "out_of_order"
    FAILED = "failed"  # the filter raised (should not happen; counted, not fatal)


@dataclass(frozen=True)
class Rejection:
    reason: RejectReason
    detail: str
    first_of_kind: bool  # the first rejection for this reason: log it (later ones are counted)


@dataclass(frozen=True)
class Prediction:
    """One input's outputs; poses in :attr:`StreamPredictor.joint_names` order, clamped."""

    stamp_ns: int  # the input's stamp
    next_stamp_ns: int  # stamp + one model step
    step: FilterStep  # the unclamped filter output
    next_pose: np.ndarray  # (M,) clamped to the joint limits
    horizon: np.ndarray  # (k, M) clamped
    missing: tuple[str, ...]  # model joints the message did not carry (or NaN)
    compute_s: float


class RollingStats:
    """Percentiles over the last ``size`` samples (a deque; numpy on demand)."""

    def __init__(self, size: int = 1000) -> None:
        self._values: deque[float] = deque(maxlen=size)

    def add(self, value: float) -> None:
        self._values.append(value)

    def __len__(self) -> int:
        return len(self._values)

    def percentile(self, q: float) -> float:
        return float(np.percentile(self._values, q)) if self._values else float("nan")


class StreamPredictor:
    """Map, check and filter JointState inputs with a fitted model.

    Parameters
    ----------
    model : a fitted :class:`GPDM` with ``joint_names_`` (and, unless
        ``settings.rate_hz`` is given, ``metadata_["rate_hz"]`` as a model file has).
    settings : what to do (:class:`PredictorSettings`; its defaults when left out).

    Attributes
    ----------
    joint_names : the model's joints, the order of every pose out.
    rate_hz, step_ns : the model's step rate, and its step in ns.
    filter : the :class:`LatentFilter` run on the inputs.
    latent_ : the current latent point: the last prediction's, or in generate mode
        the last generated one (the start before the first); None before any.
    generated : poses generated so far (generate mode).

    Raises:
        ModelMismatchError: the model has no joint names, or (with ``clamp``) joints
            the NAO does not have.
        NodeParameterError: ``rate_hz`` is 0 and the model records no rate, or
            (generate mode) ``start_latent`` does not match the latent dimension.
    """

    def __init__(self, model: GPDM, settings: PredictorSettings | None = None) -> None:
        settings = PredictorSettings() if settings is None else settings
        names = getattr(model, "joint_names_", None)
        if not names:
            raise ModelMismatchError(
                "the model has no joint names; fit it with joint_names to use it live"
            )
        self.joint_names: tuple[str, ...] = tuple(names)
        metadata = getattr(model, "metadata_", None) or {}
        rate_hz = settings.rate_hz or float(metadata.get("rate_hz", 0.0))
        if not rate_hz > 0:
            raise NodeParameterError(
                "rate_hz",
                "is 0 (the model file's rate), but the model does not record its rate: "
                "set rate_hz to the rate it was fitted at",
            )
        if settings.clamp:
            unknown = [name for name in self.joint_names if name not in JOINT_LIMITS]
            if unknown:
                raise ModelMismatchError(
                    f"the model's joints {unknown} are not NAO joints, so their limits are "
                    "unknown; set clamp off to use it"
                )
            self._lower, self._upper, _ = limits_arrays(self.joint_names)
        self.settings = settings
        self.model = model
        self.rate_hz = rate_hz
        self.filter = LatentFilter(
            model, horizon=settings.horizon, min_observed=settings.min_observed or None
        )
        self.step_ns = int(round(1.0 / rate_hz * _NS_PER_S))
        self.reset_gap_ns = int(round(settings.reset_gap_s * _NS_PER_S))
        self.latent_: np.ndarray | None = None
        self.generated = 0
        if settings.mode == "generate":
            self.latent_ = self._start_latent(settings.start_latent)
        self._mapper: JointMapper | None = None
        self._last_stamp_ns: int | None = None
        self.inputs = 0
        self.outputs = 0
        self.rejected: Counter[RejectReason] = Counter()
        self.resets = 0
        self.compute_s = RollingStats()
        self.input_age_s = RollingStats()
        self.uncertainty = RollingStats(100)
        self._arrivals: deque[float] = deque(maxlen=200)
        self._missing_seen: set[tuple[str, ...]] = set()

    def _start_latent(self, start: Sequence[float]) -> np.ndarray:
        n_components = self.model.n_components
        latent = np.asarray(start if start else self.model.latent_[0], dtype=float)
        if latent.shape != (n_components,) or not np.all(np.isfinite(latent)):
            raise NodeParameterError(
                "start_latent", f"must be {n_components} finite numbers, got {latent.tolist()}"
            )
        return latent

    # -- inputs ------------------------------------------------------------------------
    def _reject(self, reason: RejectReason, detail: str) -> Rejection:
        self.rejected[reason] += 1
        return Rejection(reason, detail, self.rejected[reason] == 1)

    def _map(self, names: Sequence[str], positions: Sequence[float]) -> np.ndarray:
        names = tuple(names)
        if self._mapper is None or self._mapper.source_names != names:
            self._mapper = JointMapper(names, self.joint_names, allow_missing=True)
        if len(positions) != len(names):
            raise ValueError(f"{len(names)} names but {len(positions)} positions")
        return self._mapper(positions)

    def new_missing(self, missing: tuple[str, ...]) -> bool:
        """True the first time this set of missing joints is seen (log it once)."""
        if not missing or missing in self._missing_seen:
            return False
        self._missing_seen.add(missing)
        return True

    def process(
        self,
        names: Sequence[str],
        positions: Sequence[float],
        stamp_ns: int,
        received_ns: int | None = None,
        horizon: int | None = None,
    ) -> Prediction | Rejection:
        """One JointState's worth; never raises on what the message contains.

        ``received_ns`` (the receive time, on the stamps' clock) feeds the input-age
        statistic: how old a message is when its prediction is made. ``horizon``
        overrides the filter's for this message (1: the next pose only).
        """
        started = time.perf_counter()
        self.inputs += 1
        self._arrivals.append(time.monotonic())
        try:
            pose = self._map(names, positions)
        except ValueError as exc:
            return self._reject(RejectReason.MALFORMED, str(exc))
        last = self._last_stamp_ns
        if last is not None:
            if stamp_ns == last:
                return self._reject(RejectReason.DUPLICATE_STAMP, f"stamp {stamp_ns} ns repeated")
            if stamp_ns < last:
                return self._reject(
                    RejectReason.OUT_OF_ORDER,
                    f"stamp {stamp_ns} ns is {(last - stamp_ns) / 1e6:.3f} ms before the previous",
                )
            if stamp_ns - last > self.reset_gap_ns and self.filter.latent_ is not None:
                self.filter.reset()
                self.resets += 1
        observed = np.isfinite(pose)
        if int(observed.sum()) < self.filter.min_observed:
            bad = [n for n, ok in zip(self.joint_names, observed) if not ok]
            return self._reject(
                RejectReason.TOO_FEW_JOINTS,
                f"{len(bad)} of {len(self.joint_names)} model joints missing or not finite "
                f"({', '.join(bad)}); at least {self.filter.min_observed} are needed",
            )
        try:
            step = self.filter.step(pose, horizon)
        except (ValueError, np.linalg.LinAlgError) as exc:
            self.filter.reset()
            return self._reject(RejectReason.FAILED, str(exc))
        self._last_stamp_ns = stamp_ns
        self.latent_ = step.latent
        next_pose, horizon = step.next_pose, step.horizon
        if self.settings.clamp:
            next_pose = np.clip(next_pose, self._lower, self._upper)
            horizon = np.clip(horizon, self._lower, self._upper)
        missing = tuple(n for n, ok in zip(self.joint_names, observed) if not ok)
        self.outputs += 1
        self.uncertainty.add(float(np.sqrt(np.mean(step.next_pose_variance))))
        elapsed = time.perf_counter() - started
        self.compute_s.add(elapsed)
        if received_ns is not None:
            self.input_age_s.add((received_ns - stamp_ns) / _NS_PER_S + elapsed)
        return Prediction(
            stamp_ns=stamp_ns,
            next_stamp_ns=stamp_ns + self.step_ns,
            step=step,
            next_pose=next_pose,
            horizon=horizon,
            missing=missing,
            compute_s=elapsed,
        )

    # -- generation (no input) -----------------------------------------------------------
    def generate(self, start_latent: np.ndarray, n_steps: int) -> tuple[np.ndarray, np.ndarray]:
        """The dynamics' mean rollout from ``start_latent``: latents and clamped poses."""
        latent = self.model.rollout(np.asarray(start_latent, dtype=float), n_steps)
        poses = self.model.latent_to_pose(latent)
        if self.settings.clamp:
            poses = np.clip(poses, self._lower, self._upper)
        return latent, poses

    def generate_next(self) -> tuple[np.ndarray, np.ndarray] | None:
        """Generate mode's next step of the mean rollout: its latent and clamped pose.

        None once ``generate_steps`` poses are generated (never with 0: forever).
        """
        steps = self.settings.generate_steps
        if self.latent_ is None or (steps and self.generated >= steps):
            return None
        latent, pose = self.generate(self.latent_, 1)
        self.latent_ = latent[1]
        self.generated += 1
        return latent[1], pose[1]

    # -- statistics --------------------------------------------------------------------
    def input_rate_hz(self) -> float:
        """Arrival rate over the last (up to 200) inputs."""
        if len(self._arrivals) < 2:
            return 0.0
        span = self._arrivals[-1] - self._arrivals[0]
        return (len(self._arrivals) - 1) / span if span > 0 else float("inf")

    def status(self) -> dict[str, float | int]:
        """Counters and rolling statistics, for diagnostics."""
        return {
            "inputs": self.inputs,
            "outputs": self.outputs,
            "dropped": sum(self.rejected.values()),
            **{f"dropped_{reason.value}": self.rejected[reason] for reason in RejectReason},
            "filter_resets": self.resets,
            "input_rate_hz": self.input_rate_hz(),
            "compute_p50_ms": 1e3 * self.compute_s.percentile(50),
            "compute_p99_ms": 1e3 * self.compute_s.percentile(99),
            "input_age_p50_ms": 1e3 * self.input_age_s.percentile(50),
            "input_age_p99_ms": 1e3 * self.input_age_s.percentile(99),
            "pose_std_rad": self.uncertainty.percentile(50),
        }
