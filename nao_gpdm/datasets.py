"""Recordings as data: the one road from a bag or motion file to a Motion and to training arrays.

Every command that reads a recording goes through here (``nao-gpdm fit``,
``train``, ``study``, ``demo``, the trainer node), so the same input gives the
same frames everywhere::

    motion = load_motion("bags/walk_forward")             # a Motion
    data = load_training_data(["bags/walk_forward"], config)  # training arrays

Inputs:

* a rosbag2 directory or ``.mcap`` file: its JointState topic (``topic``), each
  gap-free run of good messages resampled to ``rate_hz`` (0: the rate it was recorded
  at, :func:`nao_gpdm.bag.dataset.recorded_rate_hz`)
  (:func:`nao_gpdm.bag.dataset.load_joint_states`, the ``ros`` extra; its rules for
  bad messages and stamps are the live predictor's);
* a Webots ``.motion`` file: its keyframes played at ``rate_hz`` (0: the keyframes' own
  rate, one frame per keyframe interval);
* ``.npz`` / ``.csv`` motion files (as :func:`save_motion` writes them): already
  sampled, so they keep their own rate (``rate_hz`` does not resample them);
* a directory that is not a bag stands, for training, for the bags directly in it.

Bad messages: a bag's messages that cannot be used (undecodable, malformed, a
selected joint NaN/inf or out of its limits, a duplicate, outlier or zero stamp) are
dropped and reported, and the good ones around them stay one segment wherever their
stamps are continuous (steps up to 0.1 s are bridged by the resampling), so a live
stream that had some bad messages trains on its good ones (steps up to 0.1 s, or three
frames when that is longer, are bridged). ``strict`` (``--strict``,
the trainer's ``strict``) refuses instead a recording with more than
``MAX_BAD_FRACTION`` bad messages (:class:`NaNRecordingError` when the NaN/inf ones
alone are that many, else :class:`BadMessagesError`), or one whose bad messages cut
the first segment short of the window.

Segment rule: a bag whose messages have gaps or jumps of their stamps (or runs of
bad messages too long to bridge) splits into several gap-free segments; the road
always uses **the first one**, for every command (``nao-gpdm fit`` used the longest
one until the two were merged). The first, because ``start_frame`` then counts from the start of
the recording, as the paper's "first 500 frames" do, and because a later segment
after a dropout need not be the same motion. The other segments are reported,
not used.

Checks, before any fitting, each a :class:`TrainingInputError` subclass (a
:class:`~nao_gpdm.exceptions.DataError`, so a ``ValueError``) whose message says
what to fix: :class:`BagNotFoundError`, :class:`NotABagError`,
:class:`TopicNotFoundError`, :class:`JointNotInBagError`,
:class:`BadMessagesError` and :class:`NaNRecordingError` (``strict`` only, see above),
:class:`TooFewFramesError`.

Static joints: a joint whose standard deviation over the training frames is at
most :data:`STATIC_JOINT_STD` does not move; it is dropped (logged, listed in
``TrainingData.dropped_joints``, in the model file's metadata and, with the M
joints modelled, in every report). :func:`moving_joints` is that rule, for every
command, the study and every configuration.

This is a deviation from METHOD.md section 2, which keeps such a joint (centred,
not scaled by the reductions). Kept, its weight is not undefined: its centred
column is zero, so the closed form gives w_m = kappa sqrt(N) (the W prior's bound:
1e4 for N = 100 and the default kappa = 1e3), more than ten times any moving
joint's. Without ``joint_noise_floor`` (the paper's model, the study's) the latent
inference then treats that joint as noise-free, and a joint that was still in
training but moves by one encoder count (0.0015 rad) at run time shifts the
one-step prediction of the other joints by more than fifty times what a
one-count change of a moving joint does (``test_datasets.py``, the synthetic walk;
the README has the benchmark cases). With ``joint_noise_floor`` the cap
sqrt(beta3) / floor makes the kept joint harmless, but on the benchmark cases
keeping it did not predict better either (README), and it would still count in M
(in M/2 ln|K_Y| and in B-GPDM's lambda = M/d) with nothing to model. So the rule
is one for all configurations: drop.

Problems report: every message of a bag that is not used is counted by kind in
``SourceInfo.problems`` (recorded in the model file's metadata) and summarised in
a logged warning (:meth:`nao_gpdm.bag.dataset.BagDataset.summary`).
"""

from __future__ import annotations

import csv
import logging
import math
import os
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from nao_gpdm.exceptions import DataError, ParameterError
from nao_gpdm.joints import DEFAULT_JOINT_NAMES, JointMapper, MissingJointError
from nao_gpdm.motion import Motion

if TYPE_CHECKING:
    from nao_gpdm.bag.dataset import BagDataset, Problem
    from nao_gpdm.training import TrainingConfig

log = logging.getLogger(__name__)

__all__ = [
    "MAX_BAD_FRACTION",
    "MAX_NAN_FRACTION",
    "MOTION_SUFFIXES",
    "STATIC_JOINT_STD",
    "BadMessagesError",
    "BagNotFoundError",
    "JointNotInBagError",
    "NaNRecordingError",
    "NotABagError",
    "SourceInfo",
    "TooFewFramesError",
    "TopicNotFoundError",
    "TrainingData",
    "TrainingInputError",
    "expand_inputs",
    "is_bag",
    "load_motion",
    "load_training_data",
    "moving_joints",
    "parse_joint_spec",
    "prepare_training_data",
    "recorded_joint_names",
    "save_motion",
    "select_joints",
]

#: Motion files (not bags) the road reads; ``.npz``/``.csv`` are also what :func:`save_motion` writes.
MOTION_SUFFIXES = (".npz", ".csv", ".motion")
#: With ``strict``, more bad messages than this fraction of a bag's messages is an error
#: (without, they are dropped, reported and bridged by the resampling).
MAX_BAD_FRACTION = 0.01
#: The same for the messages with NaN/inf in a selected joint (``strict``): the refusal
#: :class:`NaNRecordingError` names the joints and messages.
MAX_NAN_FRACTION = MAX_BAD_FRACTION
#: A joint whose standard deviation (rad) over the training frames is at most this does not move.
STATIC_JOINT_STD = 1e-8


# -- errors ------------------------------------------------------------------------------------


class TrainingInputError(DataError):
    """Recordings that cannot be trained on; subclasses say why."""


class BagNotFoundError(TrainingInputError):
    """An input path that does not exist."""


class NotABagError(TrainingInputError):
    """An input that is neither a bag, a motion file nor a directory of them, or is unreadable."""


class TopicNotFoundError(TrainingInputError):
    """The bag has no JointState topic of the configured name."""


class TooFewFramesError(TrainingInputError):
    """The recording is shorter than the frame window."""


class JointNotInBagError(TrainingInputError):
    """A selected joint is not in the recording; ``missing`` and ``available`` name them."""

    def __init__(self, message: str, missing: Sequence[str], available: Sequence[str]) -> None:
        self.missing = tuple(missing)
        self.available = tuple(available)
        super().__init__(message)

    def __reduce__(self) -> tuple[Any, ...]:
        # Picklable, so the error survives a worker process (the demo trains in a pool).
        return (type(self), (str(self), self.missing, self.available))


class BadMessagesError(TrainingInputError):
    """(``strict``) Too many messages dropped as bad, or bad messages that cut the
    first segment short of the window."""


class NaNRecordingError(BadMessagesError):
    """(``strict``) Too many messages with NaN/inf positions in the selected joints."""


# -- joints ------------------------------------------------------------------------------------


def parse_joint_spec(spec: str) -> tuple[str, ...]:
    """A joint selection as the command line and the study write it.

    ``'default'`` -> the 23 joints of METHOD.md §1, ``'all'`` -> ``()`` (every joint
    of the input), else the comma-separated names.

    Raises:
        ParameterError: ``spec`` names no joint (``field`` is ``--joints``).
    """
    if spec == "default":
        return DEFAULT_JOINT_NAMES
    if spec == "all":
        return ()
    names = tuple(n.strip() for n in spec.split(",") if n.strip())
    if not names:
        raise ParameterError("--joints", f"{spec!r} names no joint")
    return names


def select_joints(motion: Motion | Sequence[str], spec: str) -> tuple[str, ...]:
    """The joints ``spec`` (:func:`parse_joint_spec`) selects from a motion or a list of names.

    Unlike :func:`parse_joint_spec`, ``'default'`` keeps only those of the 23 the
    input has (a recording of the arms alone is fine), and ``'all'`` lists them.
    """
    names = motion.joint_names if isinstance(motion, Motion) else tuple(motion)
    if spec == "all":
        return tuple(names)
    if spec == "default":
        # The two hip yaw-pitch joints are one motor: either name stands for both.
        present = set(names) | ({"LHipYawPitch"} if "RHipYawPitch" in names else set())
        chosen = tuple(n for n in DEFAULT_JOINT_NAMES if n in present)
        if len(chosen) < len(DEFAULT_JOINT_NAMES):
            source = motion.source if isinstance(motion, Motion) else "the input"
            log.info("using the %d of the 23 default joints present in %s", len(chosen), source)
        return chosen
    return parse_joint_spec(spec)


def moving_joints(poses: np.ndarray) -> np.ndarray:
    """Which columns of ``poses`` (frames x joints) move: std above :data:`STATIC_JOINT_STD`."""
    return np.asarray(poses).std(axis=0) > STATIC_JOINT_STD


def _check_joints(source: str | Path, available: Sequence[str], wanted: Sequence[str]) -> None:
    try:
        JointMapper(available, wanted)
    except MissingJointError as exc:
        raise JointNotInBagError(
            f"{source}: joint(s) {', '.join(exc.missing)} not in the recording; it has "
            f"{', '.join(available)}. Choose joints it has (joint_names / --joints).",
            exc.missing,
            available,
        ) from None


# -- inputs ------------------------------------------------------------------------------------


def _is_bag_dir(path: Path) -> bool:
    return path.is_dir() and ((path / "metadata.yaml").is_file() or any(path.glob("*.mcap")))


def is_bag(path: str | os.PathLike) -> bool:
    """A rosbag2 directory (``metadata.yaml`` or ``.mcap`` files in it) or one ``.mcap`` file."""
    path = Path(path)
    return _is_bag_dir(path) or (path.is_file() and path.suffix == ".mcap")


def expand_inputs(inputs: str | os.PathLike | Sequence[str | os.PathLike]) -> list[Path]:
    """Bags and motion files named by ``inputs``; a directory that is not a bag stands for
    the bags directly inside it (sorted by name; motion files count only when named, as
    a model file is an ``.npz`` too). Repeats are dropped.

    Raises:
        BagNotFoundError: no input, or one that does not exist.
        NotABagError: an input that is neither a bag, a motion file nor holds a bag.
    """
    if isinstance(inputs, str | os.PathLike):
        inputs = [inputs]
    paths = [Path(p) for p in inputs]
    if not paths:
        raise BagNotFoundError("no input given: name at least one bag, motion file or directory")
    found: list[Path] = []
    for path in paths:
        if not path.exists():
            raise BagNotFoundError(f"{path}: no such bag, file or directory")
        if is_bag(path) or (path.is_file() and path.suffix in MOTION_SUFFIXES):
            found.append(path)
        elif path.is_dir():
            inside = sorted(p for p in path.iterdir() if is_bag(p))
            if not inside:
                raise NotABagError(
                    f"{path}: not a bag (no metadata.yaml or .mcap file) and holds no bag"
                )
            found.extend(inside)
        else:
            raise NotABagError(
                f"{path}: not a bag (a directory or .mcap file) nor a motion file "
                f"({', '.join(MOTION_SUFFIXES)})"
            )
    unique: list[Path] = []
    seen: set[Path] = set()
    for path in found:
        key = path.resolve()
        if key not in seen:
            seen.add(key)
            unique.append(path)
    return unique


# -- motion files ------------------------------------------------------------------------------


def save_motion(motion: Motion, path: str | os.PathLike) -> Path:
    """Write ``motion`` as ``.npz`` (arrays + names) or ``.csv`` (``time`` then one column a joint).

    Raises:
        ValueError: ``path`` ends in neither ``.npz`` nor ``.csv``.
    """
    path = Path(path)
    if path.suffix == ".npz":
        np.savez(
            path,
            joint_names=np.array(motion.joint_names),
            positions=motion.positions,
            times=motion.times,
            source=np.array(motion.source),
        )
    elif path.suffix == ".csv":
        with path.open("w", newline="") as handle:
            writer = csv.writer(handle)
            writer.writerow(["time", *motion.joint_names])
            for t, row in zip(motion.times, motion.positions):
                writer.writerow([repr(float(t)), *(repr(float(v)) for v in row)])
    else:
        raise ValueError(f"{path}: unknown motion file type {path.suffix!r}; use .npz or .csv")
    return path


def _read_npz(path: Path) -> Motion:
    try:
        with np.load(path, allow_pickle=False) as data:
            return Motion(
                joint_names=tuple(str(n) for n in data["joint_names"]),
                positions=data["positions"],
                times=data["times"],
                source=str(data["source"]) if "source" in data else str(path),
            )
    except KeyError as exc:
        raise NotABagError(f"{path}: not a motion file (missing {exc})") from None
    except (OSError, ValueError) as exc:
        raise NotABagError(f"{path}: cannot read the motion file: {exc}") from None


def _read_csv(path: Path) -> Motion:
    with path.open(newline="") as handle:
        rows = list(csv.reader(handle))
    if not rows or rows[0][:1] != ["time"]:
        raise NotABagError(f"{path}: a motion CSV starts with a header 'time,<joint>,...'")
    try:
        values = np.array([[float(v) for v in row] for row in rows[1:]])
    except ValueError as exc:
        raise NotABagError(f"{path}: {exc}") from None
    if values.ndim != 2 or values.shape[1] != len(rows[0]):
        raise NotABagError(f"{path}: every row needs {len(rows[0])} values")
    try:
        return Motion(tuple(rows[0][1:]), values[:, 1:], values[:, 0], source=str(path))
    except ValueError as exc:
        raise NotABagError(f"{path}: {exc}") from None


def _read_motion_file(path: Path, rate_hz: float) -> Motion:
    if path.suffix == ".npz":
        return _read_npz(path)
    if path.suffix == ".csv":
        return _read_csv(path)
    if path.suffix == ".motion":
        from nao_gpdm.webots import read_webots_motion

        try:
            motion = read_webots_motion(path)
            return motion.to_motion(rate_hz=rate_hz or motion.keyframe_rate_hz())
        except ValueError as exc:
            text = str(exc)
            raise NotABagError(text if text.startswith(str(path)) else f"{path}: {text}") from None
    raise NotABagError(
        f"{path}: unknown motion file type; expected {MOTION_SUFFIXES} or a bag directory"
    )


# -- bags --------------------------------------------------------------------------------------


def _check_topic(path: Path, topic: str) -> None:
    """Check that ``topic`` of the bag holds JointState messages."""
    from nao_gpdm.bag.dataset import JOINT_STATE_TYPE, checked_bag_info

    topics = {t.name: t.type for t in checked_bag_info(path).topics}
    listed = ", ".join(f"{name} [{kind}]" for name, kind in topics.items()) or "none"
    kind = topics.get(topic)
    if kind is None:
        raise TopicNotFoundError(
            f"{path}: no topic {topic}; the bag has {listed}. "
            "Set topic (--topic) to its JointState topic."
        )
    if kind != JOINT_STATE_TYPE:
        raise TopicNotFoundError(
            f"{path}: topic {topic} is {kind}, not {JOINT_STATE_TYPE}; the bag has "
            f"{listed}. Set topic (--topic) to its JointState topic."
        )


#: Messages looked at for the joint names a bag records.
_NAME_VOTES = 200


def _bag_joint_names(path: Path, topic: str) -> tuple[str, ...]:
    """The joint names the bag's ``topic`` records: the most common name list among its
    first well-formed messages (they decode, name as many joints as they give positions,
    each once), so that bad messages interleaved at its start do not decide it.

    Raises:
        TrainingInputError: no message on the topic decodes and names a joint.
    """
    from nao_gpdm.bag.dataset import JOINT_STATE_TYPE, read_topic_messages
    from nao_gpdm.bag.msgdefs import deserialize_cdr

    votes: Counter[tuple[str, ...]] = Counter()
    for message in read_topic_messages(path, topic):
        try:
            decoded = deserialize_cdr(message.data, JOINT_STATE_TYPE)
        except Exception:  # noqa: BLE001 - load_joint_states reports undecodable messages
            continue
        names = tuple(decoded.name)
        if names and len(names) == len(decoded.position) and len(set(names)) == len(names):
            votes[names] += 1  # ties: the first seen wins (Counter keeps insertion order)
            if votes.total() >= _NAME_VOTES:
                break
    if not votes:
        raise TrainingInputError(f"{path}: no message on {topic} decodes and names a joint")
    return votes.most_common(1)[0][0]


def _nan_error(path: Path, topic: str, nan_problems: Sequence[Problem], message_count: int) -> str:
    per_joint: Counter[str] = Counter()
    for problem in nan_problems:
        for item in problem.detail.removeprefix("non-finite ").split(", "):
            per_joint[item.split("=")[0]] += 1
    joints = ", ".join(f"{name} in {count}" for name, count in per_joint.most_common())
    first = ", ".join(str(p.index) for p in nan_problems[:10])
    more = ", ..." if len(nan_problems) > 10 else ""
    return (
        f"{path}: {len(nan_problems)} of {message_count} messages on {topic} have NaN/inf "
        f"positions ({joints}), messages {first}{more}. Fix or re-record it, leave those "
        "joints out (joint_names / --joints), or train without --strict (the trainer's "
        "strict) to drop those messages."
    )


def _bad_error(path: Path, topic: str, bad: Sequence[Problem], message_count: int) -> str:
    counts = Counter(p.kind.value for p in bad)
    kinds = ", ".join(f"{n} {kind}" for kind, n in counts.most_common())
    first = ", ".join(str(p.index) for p in bad[:10])
    more = ", ..." if len(bad) > 10 else ""
    return (
        f"{path}: {len(bad)} of {message_count} messages on {topic} are bad ({kinds}), "
        f"messages {first}{more}. Without --strict (the trainer's strict) they are dropped "
        "and the good messages around them used."
    )


def _read_bag(
    path: Path,
    topic: str,
    rate_hz: float,
    joint_names: Sequence[str] = (),
    needed_frames: int = 0,
    strict: bool = False,
) -> tuple[Motion, BagDataset]:
    """The first gap-free segment of the bag's ``topic`` (the segment rule) and what was read.

    ``joint_names`` empty: every joint the bag records (:func:`_bag_joint_names`).
    ``needed_frames``: the frames the caller will use, to tell (``strict``) a recording
    whose bad messages cut it short from one that is merely short.
    """
    from nao_gpdm.bag.dataset import BAD_MESSAGE_KINDS, ProblemKind, load_joint_states
    from nao_gpdm.bag.reader import BagReadError
    from nao_gpdm.streaming import LIMIT_MARGIN_RAD

    try:
        _check_topic(path, topic)
        available = _bag_joint_names(path, topic)
        wanted = tuple(joint_names) or available
        _check_joints(path, available, wanted)
        dataset = load_joint_states(
            path,
            topic=topic,
            joint_names=wanted,
            rate_hz=rate_hz,
            limit_margin_rad=LIMIT_MARGIN_RAD,
        )
    except BagReadError as exc:
        raise NotABagError(f"{path}: cannot read the bag: {exc}") from None
    nan_problems = dataset.problems_of(ProblemKind.NAN)
    bad = [p for p in dataset.problems if p.kind in BAD_MESSAGE_KINDS]
    limit = MAX_BAD_FRACTION * dataset.message_count
    if strict and len(nan_problems) > limit:
        raise NaNRecordingError(_nan_error(path, topic, nan_problems, dataset.message_count))
    if strict and len(bad) > limit:
        raise BadMessagesError(_bad_error(path, topic, bad, dataset.message_count))
    if not dataset.segments:
        missing = dataset.problems_of(ProblemKind.MISSING_JOINT)
        if missing:
            raise JointNotInBagError(
                f"{path}: no usable message on {topic}; {missing[0]}", [], available
            )
        raise TrainingInputError(f"{path}: no usable message on {topic}\n{dataset.summary()}")
    if dataset.problems:
        log.warning("%s", dataset.summary(max_listed=5))
    segment = dataset.segments[0]
    if strict and segment.n_frames < needed_frames and bad:
        # Dropped messages split the recording before the window was complete.
        if nan_problems:
            raise NaNRecordingError(_nan_error(path, topic, nan_problems, dataset.message_count))
        raise BadMessagesError(_bad_error(path, topic, bad, dataset.message_count))
    if len(dataset.segments) > 1:
        log.warning(
            "%s: %d gap-free segments; using the first (%s)",
            path,
            len(dataset.segments),
            segment.source,
        )
    return segment, dataset


def _problem_counts(dataset: BagDataset) -> dict[str, int]:
    return dict(Counter(p.kind.value for p in dataset.problems))


# -- one input ---------------------------------------------------------------------------------


def load_motion(
    path: str | os.PathLike,
    topic: str = "/joint_states",
    rate_hz: float = 100.0,
    *,
    strict: bool = False,
) -> Motion:
    """A motion from a bag (its first gap-free segment of ``topic``, resampled to
    ``rate_hz``; bad messages dropped, or with ``strict`` refused as the module says), a
    Webots ``.motion`` file (played at ``rate_hz``) or an ``.npz``/``.csv`` file (as
    :func:`save_motion` writes it, at its own rate). ``rate_hz`` 0: a bag's or a motion
    file's own rate (the module says how).

    Raises:
        TrainingInputError: a subclass saying what is wrong with the input (see the module).
    """
    path = Path(path)
    if not path.exists():
        raise BagNotFoundError(f"{path}: no such file or bag directory")
    if is_bag(path):
        return _read_bag(path, topic, rate_hz, strict=strict)[0]
    if path.is_dir():
        raise NotABagError(f"{path}: not a bag (no metadata.yaml or .mcap file)")
    return _read_motion_file(path, rate_hz)


def recorded_joint_names(path: str | os.PathLike, topic: str = "/joint_states") -> tuple[str, ...]:
    """The joints an input records, in its order (a bag: those its first message names).

    Raises:
        TrainingInputError: as :func:`load_motion`.
    """
    path = Path(path)
    if not path.exists():
        raise BagNotFoundError(f"{path}: no such file or bag directory")
    if is_bag(path):
        from nao_gpdm.bag.reader import BagReadError

        try:
            _check_topic(path, topic)
            return _bag_joint_names(path, topic)
        except BagReadError as exc:
            raise NotABagError(f"{path}: cannot read the bag: {exc}") from None
    return load_motion(path, topic=topic).joint_names


# -- training data -----------------------------------------------------------------------------


@dataclass(frozen=True)
class SourceInfo:
    """Where one training sequence came from and which of its frames were used."""

    path: str
    segment: str  # the segment read (bag:topic[first:last message]) or the motion's source
    available_frames: int
    start: int
    stop: int
    problems: dict[str, int] = field(default_factory=dict)  # dropped messages by kind

    @property
    def held_out_frames(self) -> int:
        return self.available_frames - self.stop

    def to_dict(self) -> dict[str, Any]:
        return {
            "path": self.path,
            "segment": self.segment,
            "available_frames": self.available_frames,
            "start": self.start,
            "stop": self.stop,
            "held_out_frames": self.held_out_frames,
            "problems": dict(self.problems),
        }


@dataclass
class TrainingData:
    """Training sequences (one per input) and what each input held out.

    Columns of every array follow ``joint_names`` (selected joints minus the
    dropped ones); ``rate_hz`` is the frame rate of every sequence (the model step).
    """

    sequences: list[np.ndarray]
    held_out: list[np.ndarray]
    joint_names: tuple[str, ...]
    dropped_joints: tuple[str, ...]
    sources: list[SourceInfo]
    rate_hz: float
    config: TrainingConfig
    #: The angle each dropped joint held in the training frames (rad), so a robot
    #: driven by the model can hold it there too.
    dropped_joint_values: dict[str, float] = field(default_factory=dict)

    @property
    def n_frames(self) -> int:
        return int(sum(len(s) for s in self.sequences))


def _frame_rate(motions: Sequence[Motion], paths: Sequence[Path], rate_hz: float) -> float:
    """The one frame rate of the motions read: ``rate_hz`` unless motion files say otherwise."""
    rates = []
    for motion, path in zip(motions, paths):
        if is_bag(path) or path.suffix == ".motion" or motion.n_frames < 2:
            rates.append(rate_hz)  # resampled (or played) at rate_hz by the road
        elif math.isclose(motion.rate_hz, rate_hz, rel_tol=1e-6):
            rates.append(rate_hz)
        else:
            rates.append(motion.rate_hz)
    if any(not math.isclose(r, rates[0], rel_tol=1e-6) for r in rates):
        listed = ", ".join(f"{p} at {r:g} Hz" for p, r in zip(paths, rates))
        raise TrainingInputError(
            f"the inputs are at different frame rates ({listed}); one model has one time "
            "step: resample the motion files to one rate"
        )
    return rates[0]


def load_training_data(
    inputs: str | os.PathLike | Sequence[str | os.PathLike],
    config: TrainingConfig,
    *,
    strict: bool = False,
) -> TrainingData:
    """Read the bags / motion files / directories ``inputs`` into training sequences.

    Each input gives one sequence: its motion (:func:`load_motion`'s rule: a bag's
    first gap-free segment of ``config.topic`` at ``config.rate_hz``), frames
    ``start_frame`` to ``start_frame + n_frames``; the rest is held out. A bag is
    read with the selected joints only, so a bad value in a joint that is not
    modelled does not cost a message. A bag's bad messages are dropped and reported
    (``SourceInfo.problems``); ``strict`` refuses too many of them instead (the module
    says how).

    Raises:
        BagNotFoundError: no such input.
        NotABagError: not a bag nor a motion file, or unreadable.
        TopicNotFoundError: no JointState topic ``config.topic``.
        JointNotInBagError: a selected joint is not recorded.
        NaNRecordingError: (``strict``) too many NaN messages.
        BadMessagesError: (``strict``) too many bad messages, or ones that cut the
            first segment short of the window.
        TooFewFramesError: fewer frames than the window.
        TrainingInputError: no usable message, nothing moves, or inputs at different rates.
    """
    paths = expand_inputs(inputs)
    # Empty means every joint of the first input; later inputs must have them too.
    joint_names = tuple(config.joint_names)
    stop = config.start_frame + config.n_frames
    # 0: the first input's own rate, which the others are then resampled to
    rate_hz = config.rate_hz
    motions: list[Motion] = []
    problems: list[dict[str, int]] = []
    for path in paths:
        if is_bag(path):
            motion, dataset = _read_bag(
                path, config.topic, rate_hz, joint_names, stop, strict=strict
            )
            problems.append(_problem_counts(dataset))
            rate_hz = rate_hz or dataset.rate_hz
        else:
            motion = load_motion(path, topic=config.topic, rate_hz=rate_hz)
            problems.append({})
            if not rate_hz and motion.n_frames > 1:
                rate_hz = motion.rate_hz
        joint_names = joint_names or motion.joint_names
        motions.append(motion)
    if not config.rate_hz:
        log.info("training at %g Hz, the rate of %s", rate_hz, paths[0])
    return prepare_training_data(
        motions,
        config,
        joint_names,
        sources=[str(p) for p in paths],
        problems=problems,
        rate_hz=_frame_rate(motions, paths, rate_hz),
    )


def prepare_training_data(
    motions: Sequence[Motion],
    config: TrainingConfig,
    joint_names: Sequence[str] | None = None,
    sources: Sequence[str] | None = None,
    problems: Sequence[dict[str, int]] | None = None,
    rate_hz: float | None = None,
) -> TrainingData:
    """Cut the frame window out of each motion and drop the joints that do not move.

    ``joint_names`` defaults to ``config.joint_names`` (empty: the first motion's);
    ``rate_hz`` (the motions' frame rate, recorded as the model step) to ``config.rate_hz``,
    and where that is 0, to the first motion's own.

    Raises:
        JointNotInBagError: a motion lacks a selected joint.
        TooFewFramesError: a motion is shorter than ``start_frame + n_frames``.
        TrainingInputError: no motion, or no selected joint moves.
    """
    if not motions:
        raise TrainingInputError("no recording to train on")
    names = tuple(joint_names or config.joint_names or motions[0].joint_names)
    sources = list(sources) if sources is not None else [m.source for m in motions]
    rate = float(rate_hz if rate_hz is not None else config.rate_hz)
    if rate == 0 and motions[0].n_frames > 1:
        rate = float(f"{motions[0].rate_hz:.9g}")  # 1 / median(diff(times)) less its float noise
    start, stop = config.start_frame, config.start_frame + config.n_frames
    trains, rests, infos = [], [], []
    for k, (motion, source) in enumerate(zip(motions, sources)):
        _check_joints(source, motion.joint_names, names)
        poses = motion.select(names)
        if len(poses) < stop:
            raise TooFewFramesError(
                f"{source}: {len(poses)} frames at {rate:g} Hz, but training needs "
                f"start_frame + n_frames = {config.start_frame} + {config.n_frames} = {stop}. "
                "Lower n_frames (--train-frames) or start_frame, or record longer."
            )
        trains.append(poses[start:stop])
        rests.append(poses[stop:])
        infos.append(
            SourceInfo(
                path=source,
                segment=motion.source,
                available_frames=len(poses),
                start=start,
                stop=stop,
                problems=dict(problems[k]) if problems else {},
            )
        )
    moving = moving_joints(np.vstack(trains))
    if not moving.any():
        raise TrainingInputError(
            f"none of the {len(names)} selected joints moves in training frames {start}-{stop}: "
            "nothing to model (check the recording and joint_names)"
        )
    dropped = tuple(n for n, m in zip(names, moving) if not m)
    held_values = np.vstack(trains).mean(axis=0)
    if dropped:
        log.info("dropping joints that do not move in the training frames: %s", ", ".join(dropped))
    return TrainingData(
        sequences=[t[:, moving] for t in trains],
        held_out=[r[:, moving] for r in rests],
        joint_names=tuple(n for n, m in zip(names, moving) if m),
        dropped_joints=dropped,
        sources=infos,
        rate_hz=rate,
        config=config,
        dropped_joint_values={n: float(v) for n, m, v in zip(names, moving, held_values) if not m},
    )
