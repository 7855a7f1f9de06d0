"""Bad streams into the predictor core: every kind of bad message, and stamps that jump.

Each bad kind of issue #12 is sent between good messages; the predictions of the good
ones are checked against a separate :class:`LatentFilter` that never saw the bad one,
so "the stream goes on" means the same numbers, not just an answer. The time rules are
checked on :class:`StampTimeline` directly (a table of verdicts) and through the core
(a backward jump, a pause, an unstamped stream, a lone outlier). The bag reader applies
the same rules: the last test feeds one stream to both and compares what they used.

:func:`bad_message` is the catalogue of bad kinds the process test, the dataset tests
and ``benchmarks/robustness.py`` share.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from nao_gpdm.gpdm import GPDM
from nao_gpdm.joints import DEFAULT_JOINT_NAMES, JOINT_LIMITS
from nao_gpdm.model_io import load_model
from nao_gpdm.online import LatentFilter
from nao_gpdm.streaming import (
    LIMIT_MARGIN_RAD,
    MAX_ABS_POSITION,
    MAX_JOINT_NAMES,
    Prediction,
    PredictorSettings,
    Rejection,
    RejectReason,
    StampTimeline,
    StampVerdict,
    StreamPredictor,
    position_bounds,
)

NAMES = list(DEFAULT_JOINT_NAMES)
STEP_NS = 10_000_000
T0 = 1_700_000_000_000_000_000
LATENCY_NS = 300_000  # receive time - stamp
HORIZON = 5
FAR_NS = 10**6 * 10**9  # 11.6 days

#: The bad kinds of issue #12 that a JointState can carry (random bytes and a CDR cut
#: in half never decode, so they exist only on the wire and in bags).
BAD_KINDS = (
    "mismatch",
    "all_nan",
    "one_inf",
    "huge",
    "empty",
    "repeated_names",
    "foreign_names",
    "many_joints",
    "zero_stamp",
    "far_past",
    "far_future",
)
#: What the core makes of each: the rejection reason, or None (predicted, a joint missing).
EXPECTED_REASON: dict[str, RejectReason | None] = {
    "mismatch": RejectReason.MALFORMED,
    "all_nan": RejectReason.TOO_FEW_JOINTS,
    "one_inf": None,
    "huge": RejectReason.TOO_FEW_JOINTS,
    "empty": RejectReason.TOO_FEW_JOINTS,
    "repeated_names": RejectReason.MALFORMED,
    "foreign_names": RejectReason.TOO_FEW_JOINTS,
    "many_joints": RejectReason.MALFORMED,
    "zero_stamp": RejectReason.ZERO_STAMP,
    "far_past": RejectReason.OUTLIER_STAMP,
    "far_future": RejectReason.OUTLIER_STAMP,
}
INF_JOINT = 3  # the joint "one_inf" spoils


def bad_message(
    kind: str, pose: np.ndarray, stamp_ns: int, names: list[str] = NAMES
) -> tuple[list[str], np.ndarray, int]:
    """``(names, positions, stamp_ns)`` of a bad message of ``kind`` built from a good one."""
    pose = np.asarray(pose, dtype=float)
    if kind == "mismatch":
        return names, pose[: len(pose) - 3], stamp_ns
    if kind == "all_nan":
        return names, np.full(len(pose), np.nan), stamp_ns
    if kind == "one_inf":
        spoilt = pose.copy()
        spoilt[INF_JOINT] = np.inf
        return names, spoilt, stamp_ns
    if kind == "huge":
        return names, np.full(len(pose), 1e308), stamp_ns
    if kind == "empty":
        return [], np.zeros(0), stamp_ns
    if kind == "repeated_names":
        return [*names[:-1], names[0]], pose, stamp_ns
    if kind == "foreign_names":
        return [f"Foreign{i}" for i in range(len(pose))], pose, stamp_ns
    if kind == "many_joints":
        return [f"J{i}" for i in range(5000)], np.zeros(5000), stamp_ns
    if kind == "zero_stamp":
        return names, pose, 0
    if kind == "far_past":
        return names, pose, stamp_ns - FAR_NS
    if kind == "far_future":
        return names, pose, stamp_ns + FAR_NS
    raise ValueError(f"unknown bad kind {kind!r}")


@pytest.fixture(scope="module")
def model(tiny_model_path: Path) -> GPDM:
    return load_model(tiny_model_path)


@pytest.fixture(scope="module")
def poses(tiny_walk: np.ndarray) -> np.ndarray:
    return tiny_walk[200:400]


def _stream(model: GPDM, **options: object) -> StreamPredictor:
    options.setdefault("horizon", HORIZON)
    options.setdefault("rate_hz", 100.0)
    return StreamPredictor(model, PredictorSettings(**options))


def _send(stream: StreamPredictor, names, positions, stamp_ns: int, received_ns: int | None = -1):
    """process() with the receive time LATENCY_NS after the stamp unless given."""
    if received_ns == -1:
        received_ns = stamp_ns + LATENCY_NS
    return stream.process(names, positions, stamp_ns, received_ns=received_ns)


def _same(result: Prediction | Rejection, step) -> None:
    assert isinstance(result, Prediction), result
    np.testing.assert_allclose(result.step.latent, step.latent, rtol=0, atol=1e-12)
    np.testing.assert_allclose(result.step.next_pose, step.next_pose, rtol=0, atol=1e-12)


# -- each bad kind, between good messages ----------------------------------------------------


@pytest.mark.parametrize("kind", BAD_KINDS)
def test_a_bad_message_costs_itself_only(model: GPDM, poses: np.ndarray, kind: str) -> None:
    stream = _stream(model)
    reference = LatentFilter(model, horizon=HORIZON)
    for k in range(10):
        _same(_send(stream, NAMES, poses[k], T0 + k * STEP_NS), reference.step(poses[k]))
    # Between message 9 and 10, as a glitch would come.
    names, positions, stamp = bad_message(kind, poses[10], T0 + 9 * STEP_NS + STEP_NS // 2)
    result = stream.process(names, positions, stamp, received_ns=T0 + 9 * STEP_NS + LATENCY_NS)
    expected = EXPECTED_REASON[kind]
    if expected is None:
        assert isinstance(result, Prediction)
        assert result.missing == (NAMES[INF_JOINT],)
        partial = poses[10].copy()
        partial[INF_JOINT] = np.nan
        _same(result, reference.step(partial))
    else:
        assert isinstance(result, Rejection), result
        assert result.reason is expected and result.first_of_kind
    # The good messages after it are predicted as if it had not been there.
    for k in range(10, 20):
        _same(_send(stream, NAMES, poses[k], T0 + k * STEP_NS), reference.step(poses[k]))
    status = stream.status()
    assert status["outputs"] == 20 + (expected is None)
    assert status["inputs"] == status["outputs"] + status["dropped"] == 21
    assert status["filter_resets"] == status["stamp_jumps"] == 0


def test_the_issues_stream_is_answered_for_every_valid_message(
    model: GPDM, poses: np.ndarray
) -> None:
    """600 valid messages, one bad after every five (each kind in turn), as in #12."""
    stream = _stream(model)
    valid_predicted = 0
    for k in range(600):
        stamp = T0 + k * STEP_NS
        valid_predicted += isinstance(_send(stream, NAMES, poses[k % 200], stamp), Prediction)
        if k % 5 == 4:
            kind = BAD_KINDS[(k // 5) % len(BAD_KINDS)]
            names, positions, bad_stamp = bad_message(kind, poses[k % 200], stamp + STEP_NS // 2)
            stream.process(names, positions, bad_stamp, received_ns=stamp + STEP_NS // 2)
    assert valid_predicted == 600
    status = stream.status()
    assert status["stamp_jumps"] == 0 and status["dropped_outlier_stamp"] > 0


# -- the time rules --------------------------------------------------------------------------

S = 10**9
GAP = S // 2


@pytest.mark.parametrize(
    ("sequence", "verdicts"),
    [
        # (stamp, arrival) pairs in s: steady, duplicate, a little back, then on.
        (
            [(10, 10), (10.01, 10.01), (10.01, 10.02), (9.9, 10.03), (10.02, 10.04)],
            ["first", "next", "duplicate", "out_of_order", "next"],
        ),
        # A pause the arrival clock saw, and one it did not (an outlier), then on.
        (
            [(10, 10), (12, 12), (1e6, 12.01), (12.01, 12.02)],
            ["first", "pause", "outlier", "next"],
        ),
        # Lone outliers (a zero stamp, a negative one) dropped; zero stamps that go on are
        # the stream that stopped stamping (timed on arrival from then on).
        (
            [
                *[(100, 1), (100.01, 1.01), (0, 1.02), (100.02, 1.03), (-50, 1.04)],
                *[(100.03, 1.05), (0, 1.06), (0, 1.07), (0, 1.08)],
            ],
            ["first", "next", "zero", "next", "outlier", "next", "zero", "jump", "next"],
        ),
        # A jump back confirmed by the next message.
        (
            [(100, 1), (100.01, 1.01), (50, 1.02), (50.01, 1.03), (50.02, 1.04)],
            ["first", "next", "outlier", "jump", "next"],
        ),
        # Unstamped: timed on arrival; a stamp in it is an outlier until confirmed.
        (
            [(0, 5), (0, 5.01), (0, 5.02), (7, 5.03), (7.01, 5.04), (7.02, 5.05)],
            ["first", "next", "next", "outlier", "jump", "next"],
        ),
        # Without an arrival time: a forward gap is a pause; unstamped cannot be timed.
        ([(10, None), (20, None), (0, None), (20.01, None)], ["first", "pause", "zero", "next"]),
        # A second outlier replaces the first: only the last one held can be continued.
        (
            [(10, 10), (500, 10.01), (900, 10.02), (500.01, 10.03), (500.02, 10.04)],
            ["first", "outlier", "outlier", "outlier", "jump"],
        ),
    ],
)
def test_the_timeline_verdicts(sequence, verdicts) -> None:
    # Stamps 0 stay 0 (unstamped); the rest in ns.
    timeline = StampTimeline(GAP)
    got = []
    for stamp, arrival in sequence:
        stamp_ns = 0 if stamp == 0 else round(stamp * S)
        arrival_ns = None if arrival is None else round(arrival * S)
        got.append(timeline.classify(stamp_ns, arrival_ns)[0].value)
    assert got == verdicts


def test_the_stream_that_stopped_stamping_switches_to_arrival_after_one_message() -> None:
    timeline = StampTimeline(GAP)
    timeline.classify(100 * S, 1 * S)
    # The publisher restarted without stamps: the first is held, the second confirms.
    assert timeline.classify(0, S + 10**7) == (StampVerdict.ZERO, S + 10**7)
    assert timeline.classify(0, S + 2 * 10**7) == (StampVerdict.JUMP, S + 2 * 10**7)
    assert timeline.classify(0, S + 3 * 10**7) == (StampVerdict.NEXT, S + 3 * 10**7)
    assert timeline.reference_ns == S + 3 * 10**7


@pytest.mark.parametrize("bad", [0, -1, 1.5, True, "1"])
def test_the_timeline_needs_a_positive_integer_gap(bad) -> None:
    with pytest.raises(ValueError, match="gap_ns"):
        StampTimeline(bad)


def test_a_backward_jump_restarts_the_filter_after_one_message(
    model: GPDM, poses: np.ndarray
) -> None:
    """200 messages, then the same 200 stamped 100 s earlier (a loop without restamp)."""
    stream = _stream(model)
    results = []
    for lap in range(2):
        for k in range(200):
            stamp = T0 + k * STEP_NS - lap * 100 * S
            received = T0 + (lap * 200 + k) * STEP_NS + LATENCY_NS
            results.append(_send(stream, NAMES, poses[k], stamp, received))
    rejected = [i for i, r in enumerate(results) if isinstance(r, Rejection)]
    assert rejected == [200]  # the first of the second lap, held until the next agreed
    assert results[200].reason is RejectReason.OUTLIER_STAMP
    # The first prediction after the jump is a fresh filter's (no prior from lap one).
    _same(results[201], LatentFilter(model, horizon=HORIZON).step(poses[1]))
    assert results[201].stamp_ns == T0 + STEP_NS - 100 * S
    status = stream.status()
    assert status["stamp_jumps"] == status["filter_resets"] == 1
    notices = stream.take_notices()
    # The jump from the last stamp used (lap one's end) to the first confirmed one.
    assert len(notices) == 1 and "jumped -101.980 s" in notices[0]
    assert stream.take_notices() == []  # each notice once


def test_a_pause_the_clock_saw_restarts_the_filter_without_losing_a_message(
    model: GPDM, poses: np.ndarray
) -> None:
    stream = _stream(model, reset_gap_s=0.5)
    for k in range(20):
        _send(stream, NAMES, poses[k], T0 + k * STEP_NS)
    after = T0 + 19 * STEP_NS + 2 * S  # 2 s later, on both clocks
    resumed = _send(stream, NAMES, poses[100], after)
    _same(resumed, LatentFilter(model, horizon=HORIZON).step(poses[100]))
    status = stream.status()
    assert status["filter_resets"] == 1 and status["stamp_jumps"] == 0
    assert status["dropped"] == 0
    assert "pause of 2.000 s" in stream.take_notices()[0]


def test_a_lone_far_future_stamp_does_not_move_the_timeline(model: GPDM, poses: np.ndarray) -> None:
    stream = _stream(model)
    reference = LatentFilter(model, horizon=HORIZON)
    for k in range(5):
        _same(_send(stream, NAMES, poses[k], T0 + k * STEP_NS), reference.step(poses[k]))
    # Stamped 2 s ahead but received 10 ms after the last: not a pause, an outlier.
    ahead = _send(stream, NAMES, poses[5], T0 + 4 * STEP_NS + 2 * S, T0 + 5 * STEP_NS)
    assert isinstance(ahead, Rejection) and ahead.reason is RejectReason.OUTLIER_STAMP
    assert "+2.000 s" in ahead.detail
    for k in range(5, 10):  # resumes at once, with the prior
        _same(_send(stream, NAMES, poses[k], T0 + k * STEP_NS), reference.step(poses[k]))
    assert stream.status()["filter_resets"] == 0


def test_an_unstamped_stream_is_timed_on_arrival(model: GPDM, poses: np.ndarray) -> None:
    stream = _stream(model)
    reference = LatentFilter(model, horizon=HORIZON)
    for k in range(10):
        arrival = T0 + k * STEP_NS
        result = stream.process(NAMES, poses[k], 0, received_ns=arrival)
        _same(result, reference.step(poses[k]))
        assert result.stamp_ns == arrival and result.next_stamp_ns == arrival + STEP_NS
    # With no receive time (a sim clock that has not started) it cannot be timed.
    for received in (None, 0):
        untimed = stream.process(NAMES, poses[10], 0, received_ns=received)
        assert isinstance(untimed, Rejection) and untimed.reason is RejectReason.ZERO_STAMP
        assert "no receive time" in untimed.detail


def test_a_small_step_back_is_out_of_order_until_the_stream_passes_it(
    model: GPDM, poses: np.ndarray
) -> None:
    stream = _stream(model)
    for k in range(10):
        _send(stream, NAMES, poses[k], T0 + k * STEP_NS)
    back = T0 + 9 * STEP_NS - 30 * STEP_NS // 10  # 30 ms back, within reset_gap_s
    reasons = [
        getattr(_send(stream, NAMES, poses[10 + i], back + i * STEP_NS), "reason", None)
        for i in range(6)
    ]
    # 30 ms back: 3 earlier, 1 repeat of the last used stamp, then on.
    assert reasons[:4] == [RejectReason.OUT_OF_ORDER] * 3 + [RejectReason.DUPLICATE_STAMP]
    assert reasons[4:] == [None, None]
    assert stream.status()["filter_resets"] == 0


# -- the value rules and the bounds on the work ------------------------------------------


def test_positions_outside_the_limits_margin_count_as_missing(
    model: GPDM, poses: np.ndarray
) -> None:
    stream = _stream(model)
    reference = LatentFilter(model, horizon=HORIZON)
    knee = NAMES.index("LKneePitch")
    upper = JOINT_LIMITS["LKneePitch"].upper
    for k in range(10):
        pose = poses[k].copy()
        # Inside the margin every other frame (used as it is), beyond it the others.
        outside = k % 2 == 1
        pose[knee] = upper + LIMIT_MARGIN_RAD + (0.01 if outside else -0.01)
        result = _send(stream, NAMES, pose, T0 + k * STEP_NS)
        assert isinstance(result, Prediction)
        assert result.missing == (("LKneePitch",) if outside else ())
        seen = pose.copy()
        if outside:
            seen[knee] = np.nan
        _same(result, reference.step(seen))
    assert stream.status()["values_out_of_range"] == 5
    (notice,) = stream.take_notices()
    assert "LKneePitch" in notice and "treated as missing" in notice


def test_position_bounds_are_the_limits_widened_or_a_fixed_bound() -> None:
    lower, upper = position_bounds(["HeadYaw", "Gripper"], 0.1)
    assert lower[0] == pytest.approx(JOINT_LIMITS["HeadYaw"].lower - 0.1)
    assert upper[0] == pytest.approx(JOINT_LIMITS["HeadYaw"].upper + 0.1)
    assert (lower[1], upper[1]) == (-MAX_ABS_POSITION, MAX_ABS_POSITION)
    for bad in (-0.1, float("nan"), "0.1"):
        with pytest.raises(ValueError, match="margin"):
            position_bounds(["HeadYaw"], bad)


def test_the_margin_is_a_checked_setting() -> None:
    from nao_gpdm.ros_params import NodeParameterError

    with pytest.raises(NodeParameterError) as info:
        PredictorSettings(limit_margin_rad=-1.0)
    assert info.value.field == "limit_margin_rad"
    assert PredictorSettings(limit_margin_rad=0).limit_margin_rad == 0.0


def test_the_work_and_memory_per_message_are_bounded(model: GPDM, poses: np.ndarray) -> None:
    stream = _stream(model)
    _send(stream, NAMES, poses[0], T0)
    # Too many names is refused before any mapping is built.
    many = [f"J{i}" for i in range(MAX_JOINT_NAMES + 1)]
    result = _send(stream, many, np.zeros(len(many)), T0 + STEP_NS)
    assert isinstance(result, Rejection) and result.reason is RejectReason.MALFORMED
    assert f"more than {MAX_JOINT_NAMES}" in result.detail
    assert len(stream._mappers) == 1
    # A thousand different name lists (and missing sets) keep a few mappers, not all,
    # and stop logging new missing sets after a few.
    logged = 0
    for k in range(1000):
        gone = {k % 23, (k // 23) % 23}
        names = [n for i, n in enumerate(NAMES) if i not in gone] + [f"Other{k}"]
        pose = [v for i, v in enumerate(poses[k % 200]) if i not in gone] + [0.0]
        result = _send(stream, names, pose, T0 + (k + 2) * STEP_NS)
        assert isinstance(result, Prediction)
        logged += stream.new_missing(result.missing)
    assert len(stream._mappers) <= 8
    assert logged == len(stream._missing_seen) == 64
    # Garbage types are malformed, never an exception.
    for names, positions in ((NAMES, ["a"] * 23), (NAMES, [1j] * 23), (None, None), (NAMES, 3.0)):
        result = _send(stream, names, positions, T0 + 2000 * STEP_NS)
        assert isinstance(result, Rejection) and result.reason is RejectReason.MALFORMED


# -- the bag reader applies the same rules -----------------------------------------------


def test_the_bag_reader_uses_the_messages_the_predictor_uses(
    model: GPDM, poses: np.ndarray, tmp_path: Path
) -> None:
    pytest.importorskip("mcap")
    from nao_gpdm.bag.convert import joint_state_cdr
    from nao_gpdm.bag.dataset import load_joint_states
    from nao_gpdm.bag.msgdefs import message_definition
    from nao_gpdm.bag.writer import BagWriter

    rng = np.random.default_rng(12)
    gap_s = 0.1
    stream = _stream(model, reset_gap_s=gap_s)
    messages: list[tuple[list[str], np.ndarray, int, int]] = []
    stamp = T0
    for k in range(400):
        stamp += STEP_NS
        if k == 200:
            stamp -= 50 * S  # a jump back the next messages confirm
        received = T0 + k * STEP_NS + LATENCY_NS
        roll = rng.random()
        if roll < 0.25:
            kind = BAD_KINDS[int(rng.integers(len(BAD_KINDS)))]
            names, positions, bad_stamp = bad_message(kind, poses[k % 200], stamp - STEP_NS // 2)
            if kind == "one_inf":  # bad for training (a NaN joint), partial for the predictor
                continue
            messages.append((names, positions, bad_stamp, received))
        else:
            messages.append((NAMES, poses[k % 200], stamp, received))
    predicted = set()
    for index, (names, positions, msg_stamp, received) in enumerate(messages):
        if isinstance(
            stream.process(names, positions, msg_stamp, received_ns=received), Prediction
        ):
            predicted.add(index)

    bag = tmp_path / "mixed"
    with BagWriter(bag, flush_interval_s=None) as writer:
        definition = message_definition("sensor_msgs/msg/JointState", source="typestore")
        writer.add_topic("/joint_states", "sensor_msgs/msg/JointState", definition=definition)
        for names, positions, msg_stamp, received in messages:
            writer.write("/joint_states", joint_state_cdr(names, positions, msg_stamp), received)
    data = load_joint_states(
        bag, joint_names=NAMES, max_gap_s=gap_s, limit_margin_rad=LIMIT_MARGIN_RAD
    )
    used = set()
    for segment in data.segments:
        first, last = (int(v) for v in segment.source.rsplit("[", 1)[1].rstrip("]").split(":"))
        dropped = {p.index for p in data.problems if p.dropped}
        used |= {i for i in range(first, last) if i not in dropped}
    jumps = [p.index for p in data.problems if p.kind.value == "time_jump"]
    # The bag keeps the message that started the jump (it can look ahead); the
    # predictor had to drop it before the next one confirmed it. Nothing else differs.
    assert len(jumps) == 1
    assert used == predicted | set(jumps)
    assert stream.status()["stamp_jumps"] == 1


@pytest.mark.parametrize(
    ("step_ms", "said"), [(2.0, True), (10.0, False), (8.0, False), (50.0, False)]
)
def test_input_faster_than_the_model_is_said_once(
    model: GPDM, poses: np.ndarray, step_ms: float, said: bool
) -> None:
    """Messages closer than a model step are each one step: said once. A slower stream is
    stepped by its stamps (the next test), so it is not."""
    from nao_gpdm.streaming import RATE_CHECK_MESSAGES

    stream = _stream(model, reset_gap_s=1.0)
    rng = np.random.default_rng(0)
    stamp = T0
    for k in range(2 * RATE_CHECK_MESSAGES + 1):
        # Steps jittered by up to a fifth, as a NAOqi loop's are.
        stamp += int(step_ms * 1e6 * (1 + rng.uniform(-0.2, 0.2)))
        assert isinstance(_send(stream, NAMES, poses[k % len(poses)], stamp), Prediction)
    notices = [n for n in stream.take_notices() if "model steps" in n]
    if said:
        assert len(notices) == 1, notices
        assert "the input comes every 2" in notices[0]  # ~2 ms, the jitter's median
        assert "model steps 10 ms (100 Hz)" in notices[0]
    else:
        assert notices == []


def test_a_lost_message_or_a_slower_stream_steps_the_filter_by_the_stamps(
    model: GPDM, poses: np.ndarray
) -> None:
    stream = _stream(model)
    reference = LatentFilter(model, horizon=HORIZON)
    # 100 Hz, then a message lost (20 ms), then 40 ms apart (25 Hz), then 100 Hz again;
    # stamps jittered by 2 ms, which rounds away.
    gaps = [1] * 10 + [2] + [4] * 10 + [1] * 5
    stamp, frame = T0, 0
    for k, gap in enumerate(gaps):
        stamp += gap * STEP_NS + (2_000_000 if k % 2 else -2_000_000)
        frame += gap
        result = _send(stream, NAMES, poses[frame], stamp)
        _same(result, reference.step(poses[frame], steps=1 if k == 0 else gap))
    assert stream.status()["filter_resets"] == 0
