"""Bags as training data: JointState messages -> uniformly resampled, gap-free segments.

:func:`load_joint_states` reads one topic of one or more bags, maps each
message's positions by joint name (:class:`nao_gpdm.joints.JointMapper`, so the
Hip-YawPitch pair folds), and resamples every gap-free run of good messages
onto a uniform grid by linear interpolation. Nothing is dropped silently: each
message that is not used, and each gap or jump that splits a run, is a
:class:`Problem`. The rules are the live predictor's
(:meth:`nao_gpdm.streaming.StreamPredictor.process`), with the log (receive)
time as the arrival time and ``max_gap_s`` as the gap, so a bag trains on the
messages the predictor would have used.

Content, checked first and in this order (the message is dropped at the first
failure; a bad message never touches the timing): decode_error, empty,
length_mismatch (``name`` vs ``position``), duplicate_joint, missing_joint, nan
(NaN/inf in a selected joint), out_of_range (with ``limit_margin_rad`` given, as the
data road gives it: a selected joint more than that outside its limits,
:func:`nao_gpdm.streaming.position_bounds`).

Time (:class:`nao_gpdm.streaming.StampTimeline`): a message's time is its
``header.stamp``; a bag whose messages are all unstamped (stamp 0) is timed by
the log time. A message at the time of the previous used one is a
duplicate_stamp, one earlier by at most ``max_gap_s`` non_monotonic. A step
longer than ``max_gap_s`` that the log time shows too is a ``gap`` (nothing
dropped; the run ends). A zero stamp in a stamped bag (zero_stamp) and any other
stamp off the timeline (outlier_stamp: far earlier, or far later than the log
time says) are dropped without moving the timeline, unless the next message
continues from it: then the stamps jumped there (a loop without restamping, a
simulator restart), a ``time_jump`` ends the run (nothing dropped) and the new
run starts with that message. So the good messages stay one run wherever their
stamps are continuous, whatever is interleaved.

A run too short for ``min_frames`` grid points is a ``short_segment`` (its
messages dropped). Segments never span two bags.

Each segment is a :class:`nao_gpdm.motion.Motion` whose ``times`` are seconds
since ``BagDataset.origin_ns`` (the time of the first used message), on the grid
``t0 + k / rate_hz`` from the segment's first message to its last.

:func:`read_stamped` is the raw side: every message of a topic decoded, with its
header stamp and log time, for code that matches messages by stamp (the replay
score of :mod:`nao_gpdm.pipeline`). Which segment of a bag is trained on is
:mod:`nao_gpdm.datasets`' rule, not this module's.
"""

from __future__ import annotations

import os
from collections import Counter
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from enum import StrEnum
from pathlib import Path
from typing import Any

import numpy as np

from nao_gpdm.bag.errors import BagReadError, MetadataError
from nao_gpdm.bag.msgdefs import deserialize_cdr
from nao_gpdm.bag.reader import BagInfo, BagMessage, bag_info, read_messages
from nao_gpdm.joints import JointMapper, MissingJointError
from nao_gpdm.motion import Motion, rate_of_steps
from nao_gpdm.streaming import StampTimeline, StampVerdict, position_bounds

JOINT_STATE_TYPE = "sensor_msgs/msg/JointState"
_NS = 1_000_000_000


class ProblemKind(StrEnum):
    """Why a message was not used (or, for ``gap``, why a segment ends)."""

    DECODE_ERROR = "decode_error"
    EMPTY = "empty"
    LENGTH_MISMATCH = "length_mismatch"
    DUPLICATE_JOINT = "duplicate_joint"
    MISSING_JOINT = "missing_joint"
    NAN = "nan"
    OUT_OF_RANGE = "out_of_range"
    DUPLICATE_STAMP = "duplicate_stamp"
    NON_MONOTONIC = "non_monotonic"
    ZERO_STAMP = "zero_stamp"
    OUTLIER_STAMP = "outlier_stamp"
    GAP = "gap"
    TIME_JUMP = "time_jump"
    SHORT_SEGMENT = "short_segment"


#: The kinds that drop a message for what it holds or how it is stamped (not gaps,
#: jumps or short segments): what ``--strict`` counts.
BAD_MESSAGE_KINDS = frozenset(ProblemKind) - {
    ProblemKind.GAP,
    ProblemKind.TIME_JUMP,
    ProblemKind.SHORT_SEGMENT,
}


@dataclass(frozen=True)
class Problem:
    """One finding: ``index`` is the message's position on the topic in its bag (0-based).

    ``dropped`` is how many messages it cost (1 for a bad message, 0 for a gap,
    the run length for a short segment); ``time_ns`` is the message's time
    (stamp, else log time; log time when it could not be decoded).
    """

    kind: ProblemKind
    bag: str
    topic: str
    index: int
    time_ns: int
    detail: str
    dropped: int = 1

    def __str__(self) -> str:
        seconds, nanos = divmod(self.time_ns, _NS)
        return (
            f"{self.kind.value}: {self.bag} {self.topic} message {self.index} "
            f"at {seconds}.{nanos:09d}: {self.detail}"
        )


@dataclass
class BagDataset:
    """The usable segments of the bags and everything that was left out, and why."""

    segments: list[Motion]
    problems: list[Problem]
    joint_names: tuple[str, ...]
    topic: str
    rate_hz: float
    message_count: int
    used_count: int
    origin_ns: int
    bags: list[str] = field(default_factory=list)

    @property
    def dropped_count(self) -> int:
        return sum(p.dropped for p in self.problems)

    def problems_of(self, kind: ProblemKind | str) -> list[Problem]:
        kind = ProblemKind(kind)
        return [p for p in self.problems if p.kind is kind]

    def summary(self, max_listed: int = 20) -> str:
        frames = sum(s.n_frames for s in self.segments)
        lines = [
            f"{self.topic} from {len(self.bags)} bag(s): {self.message_count} messages, "
            f"{self.used_count} used, {self.dropped_count} dropped; "
            f"{len(self.segments)} segment(s), {frames} frames at {self.rate_hz:g} Hz"
        ]
        for k, segment in enumerate(self.segments):
            lines.append(
                f"  segment {k}: {segment.n_frames} frames, {segment.duration:.3f} s "
                f"from t={segment.times[0]:.3f} s ({segment.source})"
            )
        if self.problems:
            counts = Counter(p.kind.value for p in self.problems)
            lines.append("problems: " + ", ".join(f"{n} {k}" for k, n in sorted(counts.items())))
            for problem in self.problems[:max_listed]:
                lines.append(f"  {problem}")
            if len(self.problems) > max_listed:
                lines.append(f"  ... and {len(self.problems) - max_listed} more")
        else:
            lines.append("problems: none")
        return "\n".join(lines)


@dataclass
class _Run:
    first_index: int
    indices: list[int] = field(default_factory=list)
    times_ns: list[int] = field(default_factory=list)
    values: list[np.ndarray] = field(default_factory=list)


def _header_stamp_ns(message: Any) -> int:
    stamp = message.header.stamp
    return int(stamp.sec) * _NS + int(stamp.nanosec)


@dataclass(frozen=True)
class StampedMessage:
    """A decoded message with its ``header.stamp`` (as recorded, 0 stays 0) and log time."""

    stamp_ns: int
    log_time_ns: int
    message: Any


def _unreadable(path: str | os.PathLike[str], exc: Exception) -> BagReadError:
    return BagReadError(f"{path} is corrupt or unreadable: {type(exc).__name__}: {exc}")


def checked_bag_info(path: str | os.PathLike[str]) -> BagInfo:
    """:func:`nao_gpdm.bag.reader.bag_info`, where whatever a corrupt bag makes the parsers
    raise is a :class:`~nao_gpdm.bag.errors.BagReadError` (or its MetadataError).

    Raises:
        nao_gpdm.bag.errors.BagReadError: the bag cannot be read.
        nao_gpdm.bag.errors.MetadataError: its metadata.yaml is unusable.
    """
    try:
        return bag_info(path)
    except (BagReadError, MetadataError):
        raise
    except Exception as exc:  # noqa: BLE001 - yaml, mcap and the decompressors raise many kinds
        raise _unreadable(path, exc) from exc


def read_topic_messages(path: str | os.PathLike[str], topic: str) -> Iterator[BagMessage]:
    """The messages of ``topic`` in file order (:func:`nao_gpdm.bag.reader.read_messages`),
    where whatever a corrupt file makes the MCAP parser or a decompressor raise (measured
    by bit flips: ZstdError, lz4's RuntimeError, KeyError, MemoryError, OSError) is a
    :class:`~nao_gpdm.bag.errors.BagReadError`.

    Raises:
        nao_gpdm.bag.errors.BagReadError: a file of the bag cannot be read.
    """
    try:
        yield from read_messages(path, topics=[topic])
    except BagReadError:
        raise
    except Exception as exc:  # noqa: BLE001 - see the docstring
        raise _unreadable(path, exc) from exc


def read_stamped(path: str | os.PathLike[str], topic: str, msgtype: str) -> list[StampedMessage]:
    """Every message on ``topic`` of the bag, decoded as ``msgtype`` (which has a header), in
    the bag's order.

    Raises:
        nao_gpdm.bag.reader.BagReadError: the bag cannot be read.
        Exception: from the decoder, for a message that is not ``msgtype``.
    """
    out = []
    for item in read_messages(Path(path), [topic]):
        message = deserialize_cdr(item.data, msgtype)
        out.append(StampedMessage(_header_stamp_ns(message), item.log_time_ns, message))
    return out


def _resample(run: _Run, origin_ns: int, rate_hz: float) -> tuple[np.ndarray, np.ndarray]:
    # Integer nanoseconds relative to the origin keep full precision before the float step.
    times = (np.asarray(run.times_ns, dtype=np.int64) - origin_ns) / _NS
    values = np.vstack(run.values)
    n_out = int(np.floor((times[-1] - times[0]) * rate_hz + 1e-9)) + 1
    grid = times[0] + np.arange(n_out) / rate_hz
    out = np.empty((n_out, values.shape[1]))
    for j in range(values.shape[1]):
        out[:, j] = np.interp(grid, times, values[:, j])
    return grid, out


# Verdicts after which a held outlier may still start a run (the timeline keeps it).
_KEEPS_HELD = (StampVerdict.JUMP, StampVerdict.DUPLICATE, StampVerdict.OUT_OF_ORDER)


@dataclass(frozen=True)
class _Held:
    """A message held as an outlier stamp: reported, or the start of a run after a jump."""

    index: int
    time_ns: int
    values: np.ndarray
    kind: ProblemKind
    detail: str


def _decode_values(
    data: bytes, names: tuple[str, ...] | None, mappers: dict[tuple[str, ...], JointMapper]
) -> tuple[ProblemKind, str] | tuple[Any, tuple[str, ...], np.ndarray]:
    """A message's content checked: ``(kind, detail)`` of its problem, or ``(decoded,
    its names, the selected values)``."""
    try:
        decoded = deserialize_cdr(data, JOINT_STATE_TYPE)
    except Exception as exc:  # noqa: BLE001 - any undecodable payload is reported
        return ProblemKind.DECODE_ERROR, f"{len(data)} bytes do not decode as JointState: {exc}"
    source_names = tuple(decoded.name)
    positions = np.asarray(decoded.position, dtype=np.float64)
    if not source_names and positions.size == 0:
        return ProblemKind.EMPTY, "no names and no positions"
    if len(source_names) != positions.size:
        return (
            ProblemKind.LENGTH_MISMATCH,
            f"{len(source_names)} names but {positions.size} positions",
        )
    repeated = sorted(n for n, c in Counter(source_names).items() if c > 1)
    if repeated:
        return ProblemKind.DUPLICATE_JOINT, f"joint name(s) repeated: {', '.join(repeated)}"
    wanted = source_names if names is None else names
    mapper = mappers.get(source_names)
    if mapper is None:
        try:
            mapper = JointMapper(source_names, wanted)
        except MissingJointError as exc:
            return ProblemKind.MISSING_JOINT, f"missing joint(s): {', '.join(exc.missing)}"
        if len(mappers) < 64:  # a bag of random names must not fill memory
            mappers[source_names] = mapper
    return decoded, source_names, mapper(positions)


#: ``load_joint_states``' grid when a recording's own rate cannot be told (one message).
DEFAULT_RATE_HZ = 100.0
#: The shortest step that ends a segment (``max_gap_s=None``): longer ones at low rates.
DEFAULT_MAX_GAP_S = 0.1


def recorded_rate_hz(
    paths: str | os.PathLike[str] | Sequence[str | os.PathLike[str]], topic: str = "/joint_states"
) -> float | None:
    """The rate ``topic`` was recorded at (:func:`nao_gpdm.motion.rate_of_steps` of the
    steps between its messages' log times in each bag, which need no decoding), or None
    for fewer than two messages.

    Raises:
        nao_gpdm.bag.errors.BagReadError: a bag that cannot be read.
    """
    if isinstance(paths, (str, os.PathLike)):
        paths = [paths]
    steps_ns = [
        np.diff(np.array([m.log_time_ns for m in read_topic_messages(p, topic)], dtype=np.int64))
        for p in paths
    ]
    return rate_of_steps(np.concatenate([np.empty(0, np.int64), *steps_ns]) / _NS)


def load_joint_states(
    paths: str | os.PathLike[str] | Sequence[str | os.PathLike[str]],
    topic: str = "/joint_states",
    joint_names: Sequence[str] | None = None,
    rate_hz: float = 100.0,
    max_gap_s: float | None = None,
    min_frames: int = 2,
    limit_margin_rad: float | None = None,
) -> BagDataset:
    """Read ``topic`` (sensor_msgs/JointState) of the bags into uniformly sampled segments.

    ``rate_hz`` is the sampling grid's rate; 0: the recording's own
    (:func:`recorded_rate_hz`), so a recording made at 10-30 Hz through NAOqi is not
    interpolated up to a rate it never had. A step between two messages longer than
    ``max_gap_s`` ends a segment; None: 0.1 s, or three steps of the grid if longer (a
    10 Hz recording's jitter must not cut it at every message).
    ``joint_names`` None takes the names of the first usable message, in its order.
    ``limit_margin_rad`` None: any finite position is used (a plain reader, as ``nao-gpdm
    bag check`` wants it); a number: the predictor's value rule too (out_of_range), as
    :mod:`nao_gpdm.datasets` reads bags for training (with
    :data:`~nao_gpdm.streaming.LIMIT_MARGIN_RAD`).

    Raises:
        ValueError: a bad argument, or a bag that lacks the topic or holds another type on it.
        nao_gpdm.bag.errors.BagReadError: a bag that cannot be read (a subclass of
            ValueError; :class:`~nao_gpdm.bag.errors.IncompleteBagError` for one a killed
            recorder left).
    """
    rate_hz = float(rate_hz)
    if not np.isfinite(rate_hz) or rate_hz < 0:
        raise ValueError(f"rate_hz must be positive (or 0: the recording's own), got {rate_hz}")
    if max_gap_s is not None:
        max_gap_s = float(max_gap_s)
        if not np.isfinite(max_gap_s) or max_gap_s <= 0:
            raise ValueError(f"max_gap_s must be positive, got {max_gap_s}")
    if isinstance(min_frames, bool) or int(min_frames) != min_frames or min_frames < 1:
        raise ValueError(f"min_frames must be a positive integer, got {min_frames!r}")
    if isinstance(paths, (str, os.PathLike)):
        paths = [paths]
    bag_paths = [Path(p) for p in paths]
    if not bag_paths:
        raise ValueError("no bag given")
    if rate_hz == 0:
        rate_hz = recorded_rate_hz(bag_paths, topic) or DEFAULT_RATE_HZ
    if max_gap_s is None:
        max_gap_s = max(DEFAULT_MAX_GAP_S, 3.0 / rate_hz)
    names: tuple[str, ...] | None = tuple(joint_names) if joint_names is not None else None
    if names is not None and not names:
        raise ValueError("joint_names is empty")
    if names is not None:
        JointMapper(names, names)  # rejects duplicate names up front
    check_range = limit_margin_rad is not None
    margin = float(limit_margin_rad) if limit_margin_rad is not None else 0.0
    position_bounds((), margin)  # checks the margin
    bounds = None if names is None else position_bounds(names, margin)
    max_gap_ns = int(round(max_gap_s * _NS))

    problems: list[Problem] = []
    runs: list[tuple[str, _Run]] = []
    message_count = 0
    for bag in bag_paths:
        info = checked_bag_info(bag)
        try:
            entry = info.topic(topic)
        except KeyError as exc:
            raise ValueError(str(exc).strip("'\"")) from None
        if entry.type != JOINT_STATE_TYPE:
            raise ValueError(f"{bag}: topic {topic} has type {entry.type}, not {JOINT_STATE_TYPE}")
        bag_name = str(bag)
        mappers: dict[tuple[str, ...], JointMapper] = {}
        timeline = StampTimeline(max_gap_ns)
        run: _Run | None = None
        held: _Held | None = None
        last_values: np.ndarray | None = None

        def report(
            kind: ProblemKind, index: int, time_ns: int, detail: str, dropped: int = 1
        ) -> None:
            problems.append(Problem(kind, bag_name, topic, index, time_ns, detail, dropped))  # noqa: B023

        def extend(index: int, time_ns: int, values: np.ndarray) -> None:
            nonlocal run
            if run is None:
                run = _Run(first_index=index)
            run.indices.append(index)
            run.times_ns.append(time_ns)
            run.values.append(values)

        def end_run() -> None:
            nonlocal run
            if run is not None:
                runs.append((bag_name, run))  # noqa: B023
            run = None

        for index, message in enumerate(read_topic_messages(bag, topic)):
            message_count += 1
            checked = _decode_values(message.data, names, mappers)
            if len(checked) == 2:  # (ProblemKind, detail)
                kind, detail = checked
                report(kind, index, message.log_time_ns, detail)
                continue
            decoded, source_names, values = checked
            stamp_ns = _header_stamp_ns(decoded)
            time_ns = stamp_ns or message.log_time_ns
            if names is None:
                names = source_names
                bounds = position_bounds(names, margin)
            assert bounds is not None
            bad = ~np.isfinite(values)
            if bad.any():
                joints = [f"{n}={v}" for n, v, b in zip(names, values, bad) if b]
                report(ProblemKind.NAN, index, time_ns, "non-finite " + ", ".join(joints))
                continue
            outside = (values < bounds[0]) | (values > bounds[1])
            if check_range and outside.any():
                joints = [f"{n}={v:.6g}" for n, v, b in zip(names, values, outside) if b]
                detail = f"more than {limit_margin_rad:g} outside the limits: " + ", ".join(joints)
                report(ProblemKind.OUT_OF_RANGE, index, time_ns, detail)
                continue

            reference_ns = timeline.reference_ns
            verdict, time_ns = timeline.classify(stamp_ns, message.log_time_ns)
            if held is not None and verdict not in _KEEPS_HELD:
                # The held message was a lone outlier (or another one replaced it).
                report(held.kind, held.index, held.time_ns, held.detail)
                held = None
            if verdict is StampVerdict.DUPLICATE:
                same = last_values is not None and np.array_equal(values, last_values)
                detail = "same stamp as the previous message" + (
                    " (identical positions)" if same else " (different positions)"
                )
                report(ProblemKind.DUPLICATE_STAMP, index, time_ns, detail)
                continue
            if verdict is StampVerdict.OUT_OF_ORDER:
                assert reference_ns is not None
                detail = f"{(reference_ns - time_ns) / 1e6:.3f} ms before the previous message"
                report(ProblemKind.NON_MONOTONIC, index, time_ns, detail)
                continue
            if verdict in (StampVerdict.OUTLIER, StampVerdict.ZERO):
                assert reference_ns is not None
                if verdict is StampVerdict.ZERO:
                    kind, detail = ProblemKind.ZERO_STAMP, "stamp 0 (unset) in a stamped bag"
                else:
                    offset = (time_ns - reference_ns) / _NS
                    kind = ProblemKind.OUTLIER_STAMP
                    detail = f"stamp {offset:+.3f} s from the previous message, off the timeline"
                held = _Held(index, time_ns, values, kind, detail)
                continue
            if verdict is StampVerdict.PAUSE and run is not None:
                assert reference_ns is not None
                detail = (
                    f"{(time_ns - reference_ns) / 1e6:.3f} ms since the previous message "
                    f"(max_gap_s={max_gap_s:g})"
                )
                report(ProblemKind.GAP, index, time_ns, detail, dropped=0)
                end_run()
            if verdict is StampVerdict.JUMP:
                assert held is not None and reference_ns is not None
                detail = (
                    f"the stamps jumped {(held.time_ns - reference_ns) / 1e9:+.3f} s "
                    "(two messages agree); a new run starts"
                )
                report(ProblemKind.TIME_JUMP, held.index, held.time_ns, detail, dropped=0)
                end_run()
                extend(held.index, held.time_ns, held.values)
                held = None
            extend(index, time_ns, values)
            last_values = values
        if held is not None:
            report(held.kind, held.index, held.time_ns, held.detail)
        end_run()

    kept: list[tuple[str, _Run]] = []
    for bag_name, run in runs:
        span_s = (run.times_ns[-1] - run.times_ns[0]) / _NS
        n_frames = int(np.floor(span_s * rate_hz + 1e-9)) + 1
        if n_frames < min_frames:
            detail = (
                f"run of {len(run.indices)} message(s) over {span_s * 1e3:.3f} ms gives "
                f"{n_frames} frame(s) at {rate_hz:g} Hz (min_frames={min_frames})"
            )
            problems.append(
                Problem(
                    ProblemKind.SHORT_SEGMENT,
                    bag_name,
                    topic,
                    run.first_index,
                    run.times_ns[0],
                    detail,
                    dropped=len(run.indices),
                )
            )
            continue
        kept.append((bag_name, run))

    origin_ns = kept[0][1].times_ns[0] if kept else 0
    segments = []
    for bag_name, run in kept:
        grid, values = _resample(run, origin_ns, rate_hz)
        source = f"{bag_name}:{topic}[{run.indices[0]}:{run.indices[-1] + 1}]"
        segments.append(Motion(names or (), values, grid, source=source))
    order = {str(b): k for k, b in reversed(list(enumerate(bag_paths)))}
    problems.sort(key=lambda p: (order[p.bag], p.index))
    return BagDataset(
        segments=segments,
        problems=problems,
        joint_names=names or (),
        topic=topic,
        rate_hz=rate_hz,
        message_count=message_count,
        used_count=sum(len(run.indices) for _, run in kept),
        origin_ns=origin_ns,
        bags=[str(b) for b in bag_paths],
    )
