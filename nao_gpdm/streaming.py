"""A live JointState stream in, predictions out: the predictor node's ROS-free core.

:class:`PredictorSettings` holds what the predictor node's parameters say (the same
names and defaults), checked once when it is made. :class:`StreamPredictor`
takes a model and those settings, then what a JointState message carries
(names, positions, a stamp), and returns either a :class:`Prediction` or a
:class:`Rejection` saying why the message was not used. It never raises on a bad
message: a live robot sends reordered or extra names, drops a joint, glitches a
NaN, repeats or reorders stamps, a bag loops without restamping, and one such message
must not stop the stream (the rules: :meth:`StreamPredictor.process`,
:func:`position_bounds`, :class:`StampTimeline`).
Its counters and rolling statistics feed the node's diagnostics. In generate mode
it steps the model's mean rollout instead (:meth:`StreamPredictor.generate_next`),
and in continue mode it filters the input until told to take over
(:meth:`StreamPredictor.take_over`) and keep the motion going; both blend from the
live pose in and into a held pose out, within the NAO's velocity limits.
"""

from __future__ import annotations

import math
import time
from collections import Counter, OrderedDict, deque
from collections.abc import Sequence
from dataclasses import dataclass
from enum import StrEnum

import numpy as np

from nao_gpdm.exceptions import ModelMismatchError
from nao_gpdm.gpdm import GPDM
from nao_gpdm.joints import JOINT_LIMITS, JointMapper, limits_arrays

# generation stops once the rollout's latent runs off: rollout_report's own rule
from nao_gpdm.metrics import LATENT_BOUND_FACTOR
from nao_gpdm.online import FilterStep
from nao_gpdm.ros_params import NodeParameterError, check_at_least
from nao_gpdm.validation import check_bool, check_choice, check_real, is_real

__all__ = [
    "MODES",
    "RELIABILITIES",
    "CONTINUE_STARTS",
    "GenerateError",
    "GeneratePhase",
    "GeneratedStep",
    "ModelMismatchError",  # re-exported: it used to live here
    "Prediction",
    "PredictorSettings",
    "RejectReason",
    "Rejection",
    "RollingStats",
    "StampTimeline",
    "StampVerdict",
    "StreamPredictor",
    "LIMIT_MARGIN_RAD",
    "MAX_ABS_POSITION",
    "MAX_JOINT_NAMES",
    "position_bounds",
]

_NS_PER_S = 1_000_000_000
MODES = ("filter", "generate", "continue")
CONTINUE_STARTS = ("training", "filtered")
#: A message naming more joints than this is malformed: the work per message stays
#: bounded (a NAO names 26; mapping 5,000 names took 1.4 ms here, more than a good
#: message's p50 of ~0.7 ms, and refusing them by their count 0.02 ms).
MAX_JOINT_NAMES = 256
#: The bound on a joint the NAO joint table does not know (any unit): 1e308 is finite
#: but overflows the solver.
MAX_ABS_POSITION = 1e3
#: The default of ``limit_margin_rad`` (:func:`position_bounds`), for the predictor and
#: the bag reader alike.
LIMIT_MARGIN_RAD = 0.25
_MAPPERS_KEPT = 8
#: Every this many steps between accepted messages, their median is held against the
#: model's step; one shorter by more than ``RATE_MISMATCH`` of it is said once (a message
#: closer than a model step to the last is still one model step: a 20 Hz model fed 100 Hz
#: input runs five times too fast; a slower stream is stepped by its stamps).
RATE_CHECK_MESSAGES = 100
RATE_MISMATCH = 0.3
_MISSING_SETS_KEPT = 64
RELIABILITIES = ("reliable", "best_effort")


@dataclass(frozen=True)
class PredictorSettings:
    """What the predictor does: its node parameters but the model and topic names.

    Every field is the node parameter of that name, with its default; the
    constructor checks them all, so a node that built one has nothing left to check.

    Attributes
    ----------
    mode : ``"filter"`` (predict each input), ``"generate"`` (publish the model's
        mean rollout from a chosen start, no input needed) or ``"continue"`` (filter
        the input, and on :meth:`StreamPredictor.take_over` generate from the
        current filtered latent).
    horizon : poses predicted ahead (>= 1).
    rate_hz : the model's step rate; 0: the rate recorded in the model file.
    reset_gap_s : a stamp gap longer than this restarts the filter without a prior
        (the robot paused, a bag looped); the latent of before says nothing then.
    clamp : clip outputs to the NAO joint limits (needs every model joint in the NAO
        joint table).
    min_observed : fewest usable model joints an input needs; 0: the filter's
        default (half the model's joints).
    limit_margin_rad : a position further than this outside its joint's limits (the
        NAO joint table; joints it does not know: +-MAX_ABS_POSITION) counts as
        missing, as a NaN does. Generous on purpose: it keeps garbage (1e308, degrees
        for radians) out of the solver, it does not judge a calibration (the Webots
        motions and the shipped bags reach the limits, never pass them).
    start_latent : generate mode's start, one value per latent dimension (a
        second-order model starts from it at rest); empty: ``start_frame`` or
        ``start_phase``.
    start_frame : generate mode's start, a training frame (sequences stacked; a
        second-order model starts from it and the frame before); -1: ``start_phase``.
    start_phase : generate mode's start, a fraction in [0, 1) of the first training
        sequence (0: its first frame). Give one of the three starts.
    generate_steps : generate and continue modes' poses from a start; 0: forever.
    blend_s : s over which a start fades from the live pose into the generated
        motion, and a stop from the motion into holding the last command (raised
        cosine: no velocity jump); 0: at once, still within the velocity limits.
    max_velocity_fraction : generated commands move each joint at most this
        fraction (0, 1] of its NAO velocity limit (with ``clamp``).
    continue_from : continue mode's start: ``"training"`` (the training frame whose
        latent is nearest the filtered one) or ``"filtered"`` (the filtered latent
        itself). See :meth:`StreamPredictor.take_over` for why the default snaps.
    live_pose_wait_s : generate mode waits at most this long (s) for a live pose to
        blend from before it starts without one; 0: it does not wait.
    wait_for_subscribers : generate mode starts once the joint commands have this
        many subscribers; 0: at once.
    input_reliability : ``"reliable"`` or ``"best_effort"`` subscription to the input.
    qos_depth : history depth of the input and the outputs (>= 1); deep, so that
        bursts wait instead of being dropped.
    coalesce_backlog : when more than this many inputs wait at once, the node is
        behind (overloaded, or stalled for that many input periods): all but the
        newest are skipped unprocessed, counted as ``coalesced`` (not as dropped),
        so the lag stays bounded and no input is lost uncounted in a full DDS queue.
        0: never; else below ``qos_depth`` (a queue of ``qos_depth`` loses its
        oldest silently first).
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
    limit_margin_rad: float = LIMIT_MARGIN_RAD
    start_latent: tuple[float, ...] = ()
    start_frame: int = -1
    start_phase: float = 0.0
    generate_steps: int = 0
    blend_s: float = 1.0
    max_velocity_fraction: float = 1.0
    continue_from: str = "training"
    live_pose_wait_s: float = 1.0
    wait_for_subscribers: int = 0
    input_reliability: str = "reliable"
    qos_depth: int = 1000
    coalesce_backlog: int = 200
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
        margin = check_real("limit_margin_rad", self.limit_margin_rad, minimum=0.0, error=error)
        start = tuple(self.start_latent)
        if not all(is_real(value) for value in start):
            raise error("start_latent", f"must be finite numbers, got {list(start)}")
        check_at_least("start_frame", self.start_frame, -1)
        # (check_real is typed float | None for its optional mode; these are not optional)
        phase = check_real("start_phase", self.start_phase, minimum=0.0, error=error) or 0.0
        if phase >= 1.0:
            raise error(
                "start_phase", f"must be below 1 (a fraction of the sequence), got {phase!r}"
            )
        given = [
            name
            for name, is_given in (
                ("start_latent", bool(start)),
                ("start_frame", self.start_frame >= 0),
                ("start_phase", phase > 0.0),
            )
            if is_given
        ]
        if len(given) > 1:
            raise error(given[0], f"and {' and '.join(given[1:])} are given together: give one")
        check_at_least("generate_steps", self.generate_steps, 0)
        blend_s = check_real("blend_s", self.blend_s, minimum=0.0, error=error) or 0.0
        fraction = (
            check_real(
                "max_velocity_fraction", self.max_velocity_fraction, positive=True, error=error
            )
            or 0.0
        )
        if fraction > 1.0:
            raise error("max_velocity_fraction", f"must be at most 1, got {fraction!r}")
        check_choice("continue_from", self.continue_from, CONTINUE_STARTS, error=error)
        live_wait = (
            check_real("live_pose_wait_s", self.live_pose_wait_s, minimum=0.0, error=error) or 0.0
        )
        check_at_least("wait_for_subscribers", self.wait_for_subscribers, 0)
        check_choice("input_reliability", self.input_reliability, RELIABILITIES, error=error)
        check_at_least("qos_depth", self.qos_depth, 1)
        check_at_least("coalesce_backlog", self.coalesce_backlog, 0)
        if self.coalesce_backlog >= self.qos_depth:
            raise error(
                "coalesce_backlog",
                f"must be 0 (never) or below qos_depth ({self.qos_depth}), "
                f"got {self.coalesce_backlog}",
            )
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
            ("limit_margin_rad", margin),
            ("start_latent", tuple(float(value) for value in start)),
            ("start_phase", phase),
            ("blend_s", blend_s),
            ("max_velocity_fraction", fraction),
            ("live_pose_wait_s", live_wait),
            ("markers_period_s", markers),
            ("diagnostics_period_s", diagnostics),
        ):
            object.__setattr__(self, name, value)


class RejectReason(StrEnum):
    # names and positions differ in length, repeated names, more than MAX_JOINT_NAMES names
    MALFORMED = "malformed"
    # fewer usable model joints (finite, within the limits' margin) than the filter needs
    TOO_FEW_JOINTS = "too_few_joints"
    DUPLICATE_STAMP = "duplicate_stamp"
    OUT_OF_ORDER = "out_of_order"  # earlier than the previous stamp by at most reset_gap_s
    OUTLIER_STAMP = "outlier_stamp"  # off the stream's timeline (StampTimeline)
    ZERO_STAMP = "zero_stamp"  # unstamped in a stamped stream (StampTimeline)
    FAILED = "failed"  # the filter raised (should not happen; counted, not fatal)


@dataclass(frozen=True)
class Rejection:
    reason: RejectReason
    detail: str
    first_of_kind: bool  # the first rejection for this reason: log it (later ones are counted)


@dataclass(frozen=True)
class Prediction:
    """One input's outputs; poses in :attr:`StreamPredictor.joint_names` order, clamped."""

    stamp_ns: int  # the input's time: its stamp (unstamped: its arrival, StampTimeline)
    next_stamp_ns: int  # stamp + one model step
    step: FilterStep  # the unclamped filter output
    next_pose: np.ndarray  # (M,) clamped to the joint limits
    horizon: np.ndarray  # (k, M) clamped
    missing: tuple[str, ...]  # model joints not carried, NaN/inf or out of range
    compute_s: float


class GeneratePhase(StrEnum):
    """Where a generated command is: fading in, the motion itself, or easing out."""

    BLENDING = "blending"  # fading from the live pose into the rollout (blend_s)
    GENERATING = "generating"  # the rollout itself
    STOPPING = "stopping"  # fading from the rollout into holding the last command


class GenerateError(RuntimeError):
    """Generation cannot start now: the wrong mode, or (continue mode) no recent input."""


@dataclass(frozen=True)
class GeneratedStep:
    """One generated command; poses in :attr:`StreamPredictor.joint_names` order.

    ``pose_variance`` is the model's predictive variance of the pose at the
    generated latent, ``sigma_Y^2(x) / w_m^2`` (METHOD.md §3): small on the training
    latents, large where the rollout has left them (a warning that the motion is no
    longer one the model saw). The dynamics' own uncertainty, summed along the mean
    rollout, would grow without bound and say nothing about one step; it is
    ``latent_variance`` per step instead.
    """

    latent: np.ndarray  # (d,) the rollout's latent point
    pose: np.ndarray  # (M,) the command: blended, velocity-limited, clamped
    rollout_pose: np.ndarray  # (M,) the rollout's own restored pose, clamped
    pose_variance: np.ndarray  # (M,) sigma_Y^2(latent) / w_m^2
    latent_variance: float  # sigma_X^2 of the dynamics step to ``latent``
    phase: GeneratePhase
    final: bool  # the last command of a stop: the pose is held from here on


def _eased(step: int, steps: int) -> float:
    """Raised-cosine weight 0 -> 1 over ``steps`` (1 at and after the last; 1 for 0 steps).

    Its slope is 0 at both ends, so a fade starts and ends without a velocity jump.
    """
    if step >= steps:
        return 1.0
    return 0.5 - 0.5 * math.cos(math.pi * step / steps)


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


# -- value and time rules of a JointState stream -------------------------------------------


def position_bounds(joint_names: Sequence[str], margin: float) -> tuple[np.ndarray, np.ndarray]:
    """``(lower, upper)``: where a reading of each joint can lie. A NAO joint's limits
    (:data:`nao_gpdm.joints.JOINT_LIMITS`) widened by ``margin``; a joint the table does
    not know, +-:data:`MAX_ABS_POSITION`. A position outside (or NaN) is no reading.

    Raises:
        ValueError: ``margin`` is negative or not finite.
    """
    if not (is_real(margin) and margin >= 0):
        raise ValueError(f"margin must be a finite number >= 0, got {margin!r}")
    lower = np.full(len(joint_names), -MAX_ABS_POSITION)
    upper = np.full(len(joint_names), MAX_ABS_POSITION)
    for i, name in enumerate(joint_names):
        limit = JOINT_LIMITS.get(name)
        if limit is not None:
            lower[i], upper[i] = limit.lower - margin, limit.upper + margin
    return lower, upper


class StampVerdict(StrEnum):
    """What :meth:`StampTimeline.classify` made of one message's time."""

    FIRST = "first"  # the first message: it starts the timeline
    NEXT = "next"  # later than the reference by at most the gap: the stream goes on
    PAUSE = "pause"  # later by more than the gap, and the arrival clock moved as far: restart
    JUMP = "jump"  # continues a held outlier: the stream's clock jumped there; restart
    DUPLICATE = "duplicate"  # the reference's time again
    OUT_OF_ORDER = "out_of_order"  # earlier than the reference by at most the gap
    OUTLIER = "outlier"  # off the timeline (far earlier, or far later than the arrival says)
    ZERO = "zero"  # unstamped (stamp 0) in a stamped stream, or with no arrival time

    @property
    def usable(self) -> bool:
        """The message is used (``restarts``: without what came before)."""
        return self in _USABLE

    @property
    def restarts(self) -> bool:
        return self in (StampVerdict.PAUSE, StampVerdict.JUMP)


_USABLE = frozenset((StampVerdict.FIRST, StampVerdict.NEXT, StampVerdict.PAUSE, StampVerdict.JUMP))


@dataclass(frozen=True)
class _Instant:
    time_ns: int  # the stamp, or (unstamped) the arrival time
    arrival_ns: int | None
    unstamped: bool


class StampTimeline:
    """The time rules of a JointState stream, for the predictor and the bag reader alike.

    Each message has a stamp and, when known, an arrival time (the receiver's clock:
    the node's clock, which follows ``use_sim_time``; in a bag, the log time). The
    *reference* is the time of the last message used. :meth:`classify` says, for
    the next message:

    - stamp 0 means unstamped: in a stream of unstamped messages it is timed on
      arrival; in a stamped stream it is an outlier (``ZERO``). Without an arrival
      time it cannot be timed (``ZERO`` too).
    - later than the reference by at most ``gap_ns``: ``NEXT``; by the same time:
      ``DUPLICATE``; earlier by at most ``gap_ns``: ``OUT_OF_ORDER`` (reordered
      delivery; a stream that stepped back that little resumes once it passes the
      reference, so it loses at most ``gap_ns`` of messages).
    - later by more than ``gap_ns``: ``PAUSE`` when the arrival clock moved by at
      least half as much (the sender paused; or no arrival time is known), else an
      outlier; earlier by more than ``gap_ns``: an outlier.
    - an outlier (``OUTLIER``, ``ZERO``) never moves the reference: it is *held*.
      A message that continues the held one (same kind of time, later by at most
      ``gap_ns``) and not the reference is a ``JUMP``: the stream's clock moved
      there (a bag looped without restamping, a simulator restarted, a publisher
      stopped stamping), and it becomes the reference. So a lone outlier costs
      itself only, and a jump costs one message (the held one).

    ``PAUSE`` and ``JUMP`` start a new run (a filter without its prior, a new
    segment). Not thread-safe; plain integers (ns), no allocation per message
    beyond one small object.

    Raises:
        ValueError: ``gap_ns`` is not a positive integer.
    """

    def __init__(self, gap_ns: int) -> None:
        if isinstance(gap_ns, bool) or not isinstance(gap_ns, int | np.integer) or gap_ns <= 0:
            raise ValueError(f"gap_ns must be a positive integer, got {gap_ns!r}")
        self.gap_ns = int(gap_ns)
        self.reference: _Instant | None = None
        self.held: _Instant | None = None

    def reset(self) -> None:
        """Forget the reference and any held outlier (the next message is ``FIRST``)."""
        self.reference = self.held = None

    @property
    def reference_ns(self) -> int | None:
        """The time of the last message used (None before the first)."""
        return None if self.reference is None else self.reference.time_ns

    def classify(self, stamp_ns: int, arrival_ns: int | None = None) -> tuple[StampVerdict, int]:
        """The verdict on a message stamped ``stamp_ns`` that arrived at ``arrival_ns``
        (None or <= 0: unknown), and its time (the stamp; unstamped, the arrival time).

        A usable verdict makes the message the reference; the others leave it.
        """
        arrival = int(arrival_ns) if arrival_ns is not None and arrival_ns > 0 else None
        stamp = int(stamp_ns)
        unstamped = stamp == 0
        if unstamped and arrival is None:
            return StampVerdict.ZERO, 0
        when = stamp if not unstamped or arrival is None else arrival
        now = _Instant(when, arrival, unstamped)
        reference = self.reference
        if reference is None:
            return self._use(now, StampVerdict.FIRST)
        if now.unstamped == reference.unstamped:
            step = now.time_ns - reference.time_ns
            if 0 < step <= self.gap_ns:
                return self._use(now, StampVerdict.NEXT)
            if step == 0:
                return StampVerdict.DUPLICATE, now.time_ns
            if step > 0 and (
                arrival is None
                or reference.arrival_ns is None
                or 2 * (arrival - reference.arrival_ns) >= step
            ):
                return self._use(now, StampVerdict.PAUSE)
            if -self.gap_ns <= step < 0:
                return StampVerdict.OUT_OF_ORDER, now.time_ns
        if self._continues_held(now):
            return self._use(now, StampVerdict.JUMP)
        self.held = now
        kind = StampVerdict.ZERO if unstamped and not reference.unstamped else StampVerdict.OUTLIER
        return kind, now.time_ns

    def _continues_held(self, now: _Instant) -> bool:
        held = self.held
        return (
            held is not None
            and held.unstamped == now.unstamped
            and 0 < now.time_ns - held.time_ns <= self.gap_ns
        )

    def _use(self, now: _Instant, verdict: StampVerdict) -> tuple[StampVerdict, int]:
        self.reference = now
        self.held = None
        return verdict, now.time_ns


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
    filter : the :class:`~nao_gpdm.online.LatentFilter` run on the inputs.
    latent_ : the current latent point: the last prediction's, or the last generated
        one (in generate mode the start before the first); None before any.
    generated : poses generated since the last start.
    phase_ : the :class:`GeneratePhase` of the next command; None when not generating.

    Raises:
        ModelMismatchError: the model has no joint names, or (with ``clamp``) joints
            the NAO does not have.
        NodeParameterError: ``rate_hz`` is 0 and the model records no rate, or
            (generate mode) ``start_latent`` does not match the latent dimension or
            ``start_frame`` is not a training frame.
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
        # through the model, so the filter applies the model's correction
        self.filter = model.latent_filter(
            horizon=settings.horizon, min_observed=settings.min_observed or None
        )
        self.step_ns = int(round(1.0 / rate_hz * _NS_PER_S))
        self.reset_gap_ns = int(round(settings.reset_gap_s * _NS_PER_S))
        self.latent_: np.ndarray | None = None
        self._init_generation()
        # Mappers of the last few name lists (a stream that alternates between two
        # publishers, or foreign names now and then, does not rebuild one per message).
        self._mappers: OrderedDict[tuple[str, ...], JointMapper] = OrderedDict()
        self._valid_lower, self._valid_upper = position_bounds(
            self.joint_names, settings.limit_margin_rad
        )
        self.timeline = StampTimeline(self.reset_gap_ns)
        self.stamp_jumps = 0
        self.values_out_of_range = 0
        self._notices: list[str] = []
        self._noticed: set[str] = set()
        self.inputs = 0
        self.outputs = 0
        self.coalesced = 0
        self.rejected: Counter[RejectReason] = Counter()
        self.resets = 0
        self.compute_s = RollingStats()
        self.input_age_s = RollingStats()
        self.uncertainty = RollingStats(100)
        self._arrivals: deque[float] = deque(maxlen=200)
        self._steps_ns: deque[int] = deque(maxlen=RATE_CHECK_MESSAGES)
        self._last_time_ns: int | None = None
        self._missing_seen: set[tuple[str, ...]] = set()

    def _init_generation(self) -> None:
        """The generate path's state; in generate mode, armed at the configured start."""
        settings = self.settings
        self.generated = 0
        self.phase_: GeneratePhase | None = None
        self._order = self.filter.posterior.dynamics_order
        self._fade_steps = int(round(settings.blend_s * self.rate_hz))
        # The most a command may move a joint in one model step (no limits unclamped).
        self._max_step: np.ndarray | None = None
        if settings.clamp:
            _, _, max_velocity = limits_arrays(self.joint_names)
            self._max_step = settings.max_velocity_fraction * max_velocity / self.rate_hz
        self._recent = np.empty((0, self.filter.posterior.n_components))
        # (latent, sigma_X^2) the first step gives as it is (continue mode), or None.
        self._first: tuple[np.ndarray, float] | None = None
        self._offset: np.ndarray | None = None  # live pose - rollout pose, fading out
        self._faded_in = 0
        self._hold: np.ndarray | None = None  # the pose a stop eases into
        self._faded_out = 0
        self._command: np.ndarray | None = None  # the last command (NaN: unknown)
        latent = self.filter.posterior.latent
        margin = LATENT_BOUND_FACTOR * np.ptp(latent, axis=0)
        self._latent_low = latent.min(axis=0) - margin
        self._latent_high = latent.max(axis=0) + margin
        # (latent, sigma_X^2, pose, pose variance) of the last step inside the box; a
        # rollout that left it eases out from there (frozen).
        self._inside: tuple[np.ndarray, float, np.ndarray, np.ndarray] | None = None
        self._frozen = False
        self.left_latents_ = False
        self.start_state_: np.ndarray | None = None
        if settings.mode == "generate":
            self.start_state_ = self._start_state()
            self._begin(self.start_state_, None, None)

    def _start_state(self) -> np.ndarray:
        """Generate mode's start: the last one or two latent points, oldest first."""
        settings = self.settings
        posterior = self.filter.posterior
        n_components = posterior.n_components
        if settings.start_latent:
            latent = np.asarray(settings.start_latent, dtype=float)
            if latent.shape != (n_components,):
                raise NodeParameterError(
                    "start_latent",
                    f"must be {n_components} finite numbers, got {latent.tolist()}",
                )
            return latent[None]
        lengths = np.asarray(posterior.sequence_lengths)
        if settings.start_frame >= 0:
            frame = settings.start_frame
            if frame >= posterior.n_frames:
                raise NodeParameterError(
                    "start_frame",
                    f"must be below {posterior.n_frames} (the model's training frames), "
                    f"got {frame}",
                )
        else:
            frame = int(settings.start_phase * lengths[0])
        return self._frame_state(frame)

    def _frame_state(self, frame: int) -> np.ndarray:
        """Training frame ``frame``'s latent, and for a second-order model the frame
        before it in the same sequence (none before a sequence's first), oldest first."""
        posterior = self.filter.posterior
        lengths = np.asarray(posterior.sequence_lengths)
        ends = np.cumsum(lengths)
        sequence = int(np.searchsorted(ends, frame, side="right"))
        first_of_sequence = int(ends[sequence] - lengths[sequence])
        earliest = max(first_of_sequence, frame - self._order + 1)
        return np.array(posterior.latent[earliest : frame + 1])

    def _clamped(self, pose: np.ndarray) -> np.ndarray:
        return np.clip(pose, self._lower, self._upper) if self.settings.clamp else pose

    def _restored(self, latent: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The restored pose at ``latent`` (clamped) and its per-joint variance."""
        pose, variance = self.filter.posterior.latent_to_pose(latent[None])
        return self._clamped(pose[0]), variance[0]

    def _begin(
        self,
        recent: np.ndarray,
        offset: np.ndarray | None,
        command: np.ndarray | None,
        first_variance: float | None = None,
    ) -> None:
        """Generate from the latent point(s) ``recent`` (oldest first); ``offset`` (live
        pose minus the rollout's) fades out over ``blend_s``; ``command`` is where the
        joints are. With ``first_variance`` (its sigma_X^2) the first command is the
        pose of ``recent[-1]`` itself, not a step on."""
        recent = np.array(recent, dtype=float)
        self._first = None
        if first_variance is not None:
            self._first = (recent[-1], float(first_variance))
            recent = recent[:-1]
        self._recent = recent
        self._offset = offset
        self._faded_in = 0
        self._hold = None
        self._faded_out = 0
        self._command = command
        self._inside = None
        self._frozen = False
        self.left_latents_ = False
        self.generated = 0
        if len(self._recent):
            self.latent_ = self._recent[-1]
        blending = offset is not None and self._fade_steps > 0
        self.phase_ = GeneratePhase.BLENDING if blending else GeneratePhase.GENERATING

    def _live_pose(
        self, names: Sequence[str] | None, positions: Sequence[float] | None
    ) -> np.ndarray | None:
        """A JointState's positions in model order, clamped (NaN: not carried); None if
        there is none, or it cannot be read."""
        if names is None or positions is None:
            return None
        try:
            pose = JointMapper(tuple(names), self.joint_names, allow_missing=True)(positions)
        except ValueError:
            return None
        pose = np.where(np.isfinite(pose), self._clamped(np.nan_to_num(pose)), np.nan)
        return pose if np.isfinite(pose).any() else None

    # -- inputs ------------------------------------------------------------------------
    def _reject(self, reason: RejectReason, detail: str) -> Rejection:
        self.rejected[reason] += 1
        return Rejection(reason, detail, self.rejected[reason] == 1)

    def _notice(self, kind: str, text: str, counted: bool = True) -> None:
        if kind not in self._noticed:
            self._noticed.add(kind)
            suffix = "; later ones are only counted in the diagnostics" if counted else ""
            self._notices.append(text + suffix)

    def _check_rate(self, since_ns: int | None) -> None:
        """Keep the step since the last accepted message (None: none before, or a
        restart); every :data:`RATE_CHECK_MESSAGES` of them, say once if the input comes
        faster than the model steps."""
        if since_ns is None or "rate" in self._noticed:
            return
        self._steps_ns.append(since_ns)
        if len(self._steps_ns) < RATE_CHECK_MESSAGES or self.outputs % RATE_CHECK_MESSAGES:
            return
        step_ns = float(np.median(self._steps_ns))
        if step_ns < (1.0 - RATE_MISMATCH) * self.step_ns:
            self._notice(
                "rate",
                f"the input comes every {step_ns / 1e6:.3g} ms ({1e9 / step_ns:.3g} Hz) but "
                f"the model steps {self.step_ns / 1e6:.3g} ms ({self.rate_hz:g} Hz): each "
                "message is taken as one model step, so the predictions run too fast; "
                "train on a recording at the input's rate (the trainer's rate_hz 0 takes "
                "a recording's own)",
                counted=False,
            )

    def take_notices(self) -> list[str]:
        """What to log since the last call: the first restart of each kind, the first
        value out of range (each kind once per stream; rejections say it themselves)."""
        notices, self._notices = self._notices, []
        return notices

    def _map(self, names: Sequence[str], positions: Sequence[float]) -> np.ndarray:
        # Lengths first: a message's cost must not grow with what it claims to hold.
        if len(names) > MAX_JOINT_NAMES:
            raise ValueError(f"{len(names)} joint names, more than {MAX_JOINT_NAMES}")
        if len(positions) != len(names):
            raise ValueError(f"{len(names)} names but {len(positions)} positions")
        key = tuple(names)
        mapper = self._mappers.get(key)
        if mapper is None:
            mapper = JointMapper(key, self.joint_names, allow_missing=True)
            self._mappers[key] = mapper
            if len(self._mappers) > _MAPPERS_KEPT:
                self._mappers.popitem(last=False)
        return mapper(positions)

    def new_missing(self, missing: tuple[str, ...]) -> bool:
        """True the first time this set of missing joints is seen (log it once)."""
        seen = self._missing_seen
        # Bounded over a long run: after that many sets, new ones are not logged.
        if not missing or missing in seen or len(seen) >= _MISSING_SETS_KEPT:
            return False
        seen.add(missing)
        return True

    def _time_rejection(self, verdict: StampVerdict, time_ns: int) -> Rejection:
        reference = self.timeline.reference_ns
        if verdict is StampVerdict.DUPLICATE:
            return self._reject(RejectReason.DUPLICATE_STAMP, f"stamp {time_ns} ns repeated")
        if verdict is StampVerdict.OUT_OF_ORDER:
            assert reference is not None
            return self._reject(
                RejectReason.OUT_OF_ORDER,
                f"stamp {time_ns} ns is {(reference - time_ns) / 1e6:.3f} ms before the previous",
            )
        if verdict is StampVerdict.ZERO:
            detail = (
                "stamp 0 (unset) and no receive time to time it by"
                if time_ns == 0
                else "stamp 0 (unset) in a stamped stream"
            )
            return self._reject(RejectReason.ZERO_STAMP, detail + "; the timeline is kept")
        offset = "" if reference is None else f" ({(time_ns - reference) / 1e9:+.3f} s)"
        return self._reject(
            RejectReason.OUTLIER_STAMP,
            f"stamp {time_ns} ns is off the stream's timeline{offset}; dropped, the timeline "
            "kept (if the next message continues from it, the filter restarts there)",
        )

    def process(
        self,
        names: Sequence[str],
        positions: Sequence[float],
        stamp_ns: int,
        received_ns: int | None = None,
        horizon: int | None = None,
    ) -> Prediction | Rejection:
        """One JointState's worth; never raises on what the message contains.

        Content first (a message dropped for it leaves the timeline alone): more than
        :data:`MAX_JOINT_NAMES` names, names and positions of different lengths, or a
        repeated name is ``MALFORMED``; a position that is not finite or lies more than
        ``limit_margin_rad`` outside its joint's limits (:func:`position_bounds`) counts
        as missing, and fewer usable model joints than ``min_observed`` is
        ``TOO_FEW_JOINTS``. Then the time: :class:`StampTimeline` with ``reset_gap_s``
        (a repeated stamp, a slightly earlier one, an outlier, a zero stamp in a stamped
        stream are dropped; a pause or a confirmed jump restarts the filter).

        ``received_ns`` is the receive time on the node's clock (which follows
        ``use_sim_time``); None or 0: unknown. It times unstamped messages, tells a
        pause from a stamp far ahead, and feeds the input-age statistic. ``horizon``
        overrides the filter's for this message (1: the next pose only).
        """
        started = time.perf_counter()
        self.inputs += 1
        self._arrivals.append(time.monotonic())
        try:
            pose = self._map(names, positions)
        except (ValueError, TypeError) as exc:
            return self._reject(RejectReason.MALFORMED, str(exc))
        # NaN compares False: not finite and out of range are one test.
        observed = (pose >= self._valid_lower) & (pose <= self._valid_upper)
        all_observed = bool(observed.all())
        if not all_observed:
            out_of_range = np.isfinite(pose) & ~observed
            if out_of_range.any():
                self.values_out_of_range += int(out_of_range.sum())
                joint = int(np.argmax(out_of_range))
                self._notice(
                    "out_of_range",
                    f"{self.joint_names[joint]} = {pose[joint]:.6g} is more than "
                    f"{self.settings.limit_margin_rad:g} outside its limits: treated as missing",
                )
            pose = np.where(observed, pose, np.nan)
        if int(observed.sum()) < self.filter.min_observed:
            bad = [n for n, ok in zip(self.joint_names, observed) if not ok]
            return self._reject(
                RejectReason.TOO_FEW_JOINTS,
                f"{len(bad)} of {len(self.joint_names)} model joints missing, not finite or "
                f"out of range ({', '.join(bad)}); at least {self.filter.min_observed} are needed",
            )
        reference = self.timeline.reference_ns
        verdict, time_ns = self.timeline.classify(stamp_ns, received_ns)
        if not verdict.usable:
            return self._time_rejection(verdict, time_ns)
        if verdict.restarts:
            assert reference is not None
            if verdict is StampVerdict.JUMP:
                self.stamp_jumps += 1
                self._notice(
                    "jump",
                    f"the stream's stamps jumped {(time_ns - reference) / 1e9:+.3f} s (two "
                    "messages agree): the filter restarts there",
                )
            else:
                self._notice(
                    "pause",
                    f"a pause of {(time_ns - reference) / 1e9:.3f} s (beyond reset_gap_s="
                    f"{self.settings.reset_gap_s:g}): the filter restarts",
                )
            if self.filter.latent_ is not None:
                self.filter.reset()
                self.resets += 1
        # Model steps since the last message used: a lost message, or a stream slower
        # than the model, advances the prior that far (a faster one's are one step each).
        since_ns = None
        if self._last_time_ns is not None and not verdict.restarts:
            since_ns = time_ns - self._last_time_ns
        steps = 1 if since_ns is None else max(1, round(since_ns / self.step_ns))
        try:
            step = self.filter.step(pose, horizon, steps)
        except (ValueError, np.linalg.LinAlgError) as exc:
            self.filter.reset()
            return self._reject(RejectReason.FAILED, str(exc))
        self.latent_ = step.latent
        self._last_time_ns = time_ns
        self._check_rate(since_ns)
        next_pose, ahead = step.next_pose, step.horizon
        if self.settings.clamp:
            # the ufuncs themselves (np.clip's Python wrapper costs more than the work);
            # next_pose is horizon[0] (FilterStep)
            ahead = np.minimum(np.maximum(ahead, self._lower), self._upper)
            next_pose = ahead[0]
        missing = (
            () if all_observed else tuple(n for n, ok in zip(self.joint_names, observed) if not ok)
        )
        self.outputs += 1
        variance = step.next_pose_variance
        self.uncertainty.add(math.sqrt(float(variance.sum()) / len(variance)))
        elapsed = time.perf_counter() - started
        self.compute_s.add(elapsed)
        if received_ns is not None and received_ns > 0:
            self.input_age_s.add((received_ns - time_ns) / _NS_PER_S + elapsed)
        return Prediction(
            stamp_ns=time_ns,
            next_stamp_ns=time_ns + self.step_ns,
            step=step,
            next_pose=next_pose,
            horizon=ahead,
            missing=missing,
            compute_s=elapsed,
        )

    # -- generation: the model's rollout as joint commands -------------------------------
    def generate(self, start_latent: np.ndarray, n_steps: int) -> tuple[np.ndarray, np.ndarray]:
        """The dynamics' mean rollout from ``start_latent``: latents and clamped poses."""
        latent = self.model.rollout(np.asarray(start_latent, dtype=float), n_steps)
        poses = np.asarray(self.model.latent_to_pose(latent))
        if self.settings.clamp:
            poses = np.clip(poses, self._lower, self._upper)
        return latent, poses

    @property
    def generating(self) -> bool:
        """Whether :meth:`generate_next` gives commands (started, not stopped)."""
        return self.phase_ is not None

    def start(
        self, live_names: Sequence[str] | None = None, live_positions: Sequence[float] | None = None
    ) -> None:
        """Generate mode: (re)start the rollout at the configured start.

        ``live_names`` / ``live_positions``: the robot's JointState now; the commands
        fade from it into the rollout over ``blend_s`` (a joint it does not carry
        starts at the rollout's pose). None, or a message that cannot be read: no
        blend. The constructor has already armed a start without a live pose.

        Raises:
            GenerateError: not in generate mode (continue mode takes over instead).
        """
        if self.settings.mode != "generate":
            raise GenerateError(
                f"start() is generate mode's; in {self.settings.mode} mode use take_over()"
            )
        assert self.start_state_ is not None  # set by the constructor in generate mode
        live = self._live_pose(live_names, live_positions)
        offset = None
        if live is not None:
            start_pose, _ = self._restored(self.start_state_[-1])
            offset = np.where(np.isfinite(live), live - start_pose, 0.0)
        self._begin(self.start_state_, offset, live)

    def take_over(self, prediction: Prediction | None, age_s: float = 0.0) -> None:
        """Continue mode: keep the filtered motion going from its last prediction.

        ``continue_from="filtered"``: the first command is the filter's own next pose
        (``prediction.next_pose``), and the rollout goes on from the prediction's
        latent and next latent (a second-order model needs both).
        ``continue_from="training"`` (the default): it goes on from the training frame
        whose latent is nearest the predicted next one (and the frame before it),
        the first command that frame's pose. Either way the live pose's offset from
        the rollout's pose fades out over ``blend_s``. Why the default snaps: on the
        Webots walk (the trainer's defaults, 31 take-overs 0.1 s apart) 7 rollouts
        from the filtered latent ran 0.52-0.74 of the latent's extent beyond it
        before coming back to the cycle (the guard stops those), none from the
        nearest training frame. ``age_s``: how long ago the input of ``prediction``
        arrived.

        Raises:
            GenerateError: not in continue mode; no prediction yet; or one older than
                ``reset_gap_s`` (the motion it saw may have stopped since).
        """
        if self.settings.mode != "continue":
            raise GenerateError(f"take_over() is continue mode's, not {self.settings.mode}'s")
        if prediction is None:
            raise GenerateError(
                "nothing to continue: no input has been filtered yet "
                "(is anything publishing the joint states?)"
            )
        if not age_s <= self.settings.reset_gap_s:
            raise GenerateError(
                f"nothing to continue: the last input arrived {age_s:.2f} s ago, more than "
                f"reset_gap_s ({self.settings.reset_gap_s:g} s)"
            )
        step = prediction.step
        now_pose, _ = self._restored(step.latent)
        next_pose, _ = self._restored(step.next_latent)
        observed = step.observed
        # What the model does not represent of the live pose, on the observed joints.
        base = np.where(observed, prediction.next_pose - next_pose, 0.0)
        live = np.where(observed, self._clamped(now_pose + base), np.nan)
        if self.settings.continue_from == "filtered":
            recent = np.vstack([step.latent, step.next_latent])[-self._order :]
            offset = base
        else:
            X = self.filter.posterior.latent
            frame = int(np.argmin(np.sum((X - step.next_latent) ** 2, axis=1)))
            recent = self._frame_state(frame)
            offset = np.where(observed, prediction.next_pose - self._restored(X[frame])[0], 0.0)
        self._begin(recent, offset, live, first_variance=step.next_latent_variance)

    def stop(self) -> bool:
        """Ease out: over ``blend_s`` the commands fade into holding the last one,
        then :meth:`generate_next` gives the final command and None after it.

        Returns False when not generating (nothing to stop).
        """
        if self.phase_ is None:
            return False
        if self._command is None or not np.all(np.isfinite(self._command)):
            # Nothing commanded yet (or not every joint): nothing to ease out of.
            self.phase_ = None
            return True
        if self._hold is None:
            self._hold = self._command.copy()
            self._faded_out = 0
            self.phase_ = GeneratePhase.STOPPING
        return True

    def generate_next(self) -> GeneratedStep | None:
        """The next command: the rollout's next pose, blended and velocity-limited.

        In order: the dynamics mean gives the next latent (:meth:`LatentFilter.generate
        <nao_gpdm.online.LatentFilter.generate>`, from the last one or two); its pose is
        restored and clamped; during a start the live offset fades out, during a stop
        the pose fades into the held one (raised cosine over ``blend_s``); the change
        from the last command is limited to ``max_velocity_fraction`` of each joint's
        NAO velocity limit per model step; the result is clamped.

        A rollout that leaves the training latents (:data:`LATENT_BOUND_FACTOR`; a
        diverging model) stops: ``left_latents_`` is set and the commands ease out
        from the last pose inside, as :meth:`stop` does.

        None when not generating: before a start, after a stop's final command, once
        ``generate_steps`` poses are generated (never with 0: forever), or when the
        very first step leaves the training latents and nothing was commanded yet.
        """
        if self.phase_ is None:
            return None
        steps = self.settings.generate_steps
        if steps and self.generated >= steps:
            self.phase_ = None
            return None
        step = self._inside if self._frozen else self._rollout_step()
        if step is None:  # left the latents at once, with nothing commanded to ease from
            self.phase_ = None
            return None
        latent, latent_variance, rollout_pose, pose_variance = step
        target, phase = rollout_pose, GeneratePhase.GENERATING
        if self._offset is not None:
            self._faded_in += 1
            remaining = 1.0 - _eased(self._faded_in, self._fade_steps)
            target = rollout_pose + remaining * self._offset
            phase = GeneratePhase.BLENDING
            if remaining == 0.0:
                self._offset = None
        final = False
        if self._hold is not None:
            self._faded_out += 1
            kept = 1.0 - _eased(self._faded_out, self._fade_steps)
            target = self._hold + kept * (target - self._hold)
            phase, final = GeneratePhase.STOPPING, kept == 0.0
        command = self._within_velocity(self._clamped(target))
        self.generated += 1
        self.latent_ = latent
        if final:
            self.phase_ = None
            self.filter.reset()  # continue mode filters again, without the old prior
        elif self._hold is None:
            self.phase_ = GeneratePhase.BLENDING if self._offset is not None else phase
        return GeneratedStep(
            latent=latent,
            pose=command,
            rollout_pose=rollout_pose,
            pose_variance=pose_variance,
            latent_variance=latent_variance,
            phase=phase,
            final=final,
        )

    def _rollout_step(self) -> tuple[np.ndarray, float, np.ndarray, np.ndarray] | None:
        """The rollout's next latent, its sigma_X^2, pose and pose variance; after leaving
        the training latents, the last step inside (and a stop begun)."""
        if self._first is not None:
            latent, latent_variance = self._first
            self._first = None
        else:
            posterior = self.filter.posterior
            _, variance = posterior.predict_next_latent(
                posterior.dynamics_state(self._recent)[None]
            )
            latent = self.filter.generate(self._recent, 1)[0][1]
            latent_variance = float(variance[0])
        inside = bool(np.all((latent >= self._latent_low) & (latent <= self._latent_high)))
        if not inside:
            self.left_latents_ = True
            self._frozen = True
            self.stop()
            if self._inside is None and self._hold is None:
                return None
            if self._inside is None:  # the first step: ease out from where it is
                self._inside = (latent, latent_variance, *self._restored(latent))
            return self._inside
        self._recent = np.vstack([self._recent, latent])[-self._order :]
        self._inside = (latent, latent_variance, *self._restored(latent))
        return self._inside

    def _within_velocity(self, target: np.ndarray) -> np.ndarray:
        """``target`` moved toward from the last command by at most one step's limit."""
        previous, max_step = self._command, self._max_step
        command = target
        if previous is not None and max_step is not None:
            known = np.isfinite(previous)
            moved = previous + np.clip(target - previous, -max_step, max_step)
            command = np.where(known, moved, target)
        self._command = command
        return command

    # -- statistics --------------------------------------------------------------------
    def skip_inputs(self, count: int) -> None:
        """``count`` inputs were skipped unprocessed for a newer one (the node's
        ``coalesce_backlog``): counted as ``coalesced`` (neither inputs nor drops), and
        the next input restarts the timeline and the filter, as a pause does (the
        latent of before is that many steps stale, and the next stamp's leap ahead is
        the node's doing, not an outlier)."""
        if count <= 0:
            return
        self.coalesced += count
        self.timeline.reset()
        if self.filter.latent_ is not None:
            self.filter.reset()
            self.resets += 1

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
            "coalesced": self.coalesced,
            **{f"dropped_{reason.value}": self.rejected[reason] for reason in RejectReason},
            "filter_resets": self.resets,
            "stamp_jumps": self.stamp_jumps,
            "values_out_of_range": self.values_out_of_range,
            "input_rate_hz": self.input_rate_hz(),
            "compute_p50_ms": 1e3 * self.compute_s.percentile(50),
            "compute_p99_ms": 1e3 * self.compute_s.percentile(99),
            "input_age_p50_ms": 1e3 * self.input_age_s.percentile(50),
            "input_age_p99_ms": 1e3 * self.input_age_s.percentile(99),
            "pose_std_rad": self.uncertainty.percentile(50),
        }
