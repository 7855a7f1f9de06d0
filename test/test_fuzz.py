"""Fuzzing: the stream core, the bag reader's JointState decode, mutated bags and model files.

Properties (``hypothesis``, a test dependency), each at a small example count here
(``benchmarks/robustness.py`` runs them longer):

- :func:`check_stream`: any sequence of (names, positions, stamp, receive time) into
  :meth:`StreamPredictor.process` gives a Prediction (finite, within the joint limits)
  or a Rejection, never an exception, and the counters add up.
- :func:`check_payloads`: a bag of arbitrary payloads (random bytes, valid JointStates
  with bits flipped or cut short) reads without an exception; every message is used or
  reported, and what is used is finite.
- :func:`bag_outcome` over :func:`bag_mutations` (truncation at every record boundary
  and inside records, bit flips, a metadata.yaml that lies): reading and training raise
  only the documented errors, nothing hangs (bounded: a hang would stop the suite), and
  the bag is left byte for byte as it was.
- :func:`model_outcome` over :func:`model_mutations` (every array, every hash, the
  header's fields, truncations): :func:`load_model` refuses with ModelFileError or loads
  exactly the original; "silently wrong" is a load that differs. The header is not
  hashed today, so its mutations load silently wrong: that test is an expected failure
  until model_io hashes it (reported in issue #12's work).

Nothing here writes outside temporary directories: the hypothesis example database is
off (``database=None``) and its caches go to the system's temporary directory.
"""

from __future__ import annotations

import copy
import hashlib
import io
import json
import shutil
import struct
import tempfile
import zipfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis")
pytest.importorskip("mcap")

from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402
from hypothesis.configuration import set_hypothesis_home_dir  # noqa: E402

# Hypothesis caches (unicode tables, constants) in ./.hypothesis even without an example
# database: in the system's temporary directory instead, so a run leaves the tree clean.
set_hypothesis_home_dir(str(Path(tempfile.gettempdir()) / "nao_gpdm_hypothesis"))

from nao_gpdm.exceptions import DataError, ModelFileError  # noqa: E402
from nao_gpdm.gpdm import GPDM  # noqa: E402
from nao_gpdm.joints import DEFAULT_JOINT_NAMES, limits_arrays  # noqa: E402
from nao_gpdm.model_io import load_model  # noqa: E402
from nao_gpdm.streaming import (  # noqa: E402
    Prediction,
    PredictorSettings,
    Rejection,
    RejectReason,
    StreamPredictor,
)

NAMES = list(DEFAULT_JOINT_NAMES)
STEP_NS = 10_000_000
T0 = 1_700_000_000_000_000_000
TOPIC = "/joint_states"
JOINT_STATE = "sensor_msgs/msg/JointState"
#: The suite's settings: few examples, no deadline (a shared 2-core machine), no database.
SUITE = settings(
    max_examples=20,
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)

# -- strategies ------------------------------------------------------------------------------

_values = st.one_of(
    st.floats(-2.0, 2.0),  # about where the joints are
    st.sampled_from([0.0, np.nan, np.inf, -np.inf, 1e308, -1e308, 5e-324, 10.0, -10.0]),
    st.floats(allow_nan=True, allow_infinity=True),
)
_names = st.one_of(
    st.sampled_from(NAMES),
    st.sampled_from(["LHand", "RHand", "RHipYawPitch", "Foreign", ""]),
    st.text(max_size=8),
)
# The stamp step from the previous message: on, repeated, a little back, far either way,
# zero (unstamped), or anything an int64 holds.
_stamp_ops = st.one_of(
    st.just(("step", STEP_NS)),
    st.just(("step", 0)),
    st.integers(-STEP_NS * 60, STEP_NS * 60).map(lambda d: ("step", d)),
    st.sampled_from([("step", 10**15), ("step", -(10**15)), ("zero", 0)]),
    st.integers(-(2**63), 2**63 - 1).map(lambda v: ("absolute", v)),
)


@st.composite
def stream_messages(draw: Callable[..., Any]) -> list[tuple[list[str], list[float], int, Any]]:
    """Up to 40 messages: mostly the model's joints in some order with fuzzed values,
    sometimes arbitrary names, lengths that disagree, stamps that jump."""
    messages = []
    stamp = T0
    received = T0
    for _ in range(draw(st.integers(1, 40))):
        if draw(st.booleans()):
            names = draw(st.permutations(NAMES))
        else:
            names = draw(st.lists(_names, max_size=30))
        length = len(names) if draw(st.integers(0, 4)) else draw(st.integers(0, 40))
        positions = draw(st.lists(_values, min_size=length, max_size=length))
        kind, value = draw(_stamp_ops)
        if kind == "step":
            stamp += value
        elif kind == "absolute":
            stamp = value
        stamped = 0 if kind == "zero" else stamp
        received += draw(st.sampled_from([STEP_NS, 0, 1, 10**9]))
        arrival = draw(st.sampled_from([received, received, None, 0]))
        messages.append((names, positions, stamped, arrival))
    return messages


# -- the stream core -------------------------------------------------------------------------


def check_stream(model: GPDM, messages: list[tuple[list[str], list[float], int, Any]]) -> None:
    """The property of the stream core (see the module docstring); raises AssertionError."""
    stream = StreamPredictor(model, PredictorSettings(horizon=3, rate_hz=100.0))
    lower, upper, _ = limits_arrays(NAMES)
    for names, positions, stamp, arrival in messages:
        result = stream.process(names, positions, stamp, received_ns=arrival)
        assert isinstance(result, Prediction | Rejection), result
        if isinstance(result, Prediction):
            assert np.all(np.isfinite(result.step.latent))
            for poses in (result.next_pose, result.horizon):
                assert np.all(np.isfinite(poses))
                assert np.all((poses >= lower) & (poses <= upper))
            assert result.stamp_ns in (stamp, arrival)
        else:
            assert result.reason is not RejectReason.FAILED, result
    status = stream.status()
    assert status["inputs"] == len(messages) == status["outputs"] + status["dropped"]
    assert sum(status[f"dropped_{r.value}"] for r in RejectReason) == status["dropped"]
    assert len(stream.take_notices()) <= 3  # each kind once: pause, jump, out of range


@pytest.fixture(scope="module")
def model(tiny_model_path: Path) -> GPDM:
    return load_model(tiny_model_path)


@SUITE
@given(messages=stream_messages())
def test_the_stream_core_never_raises_and_keeps_its_books(model: GPDM, messages) -> None:
    check_stream(model, messages)


# -- the JointState decode in the bag reader -------------------------------------------------


def _write_bag(path: Path, payloads: list[bytes], log_times: list[int], **writer: Any) -> Path:
    from nao_gpdm.bag.msgdefs import message_definition
    from nao_gpdm.bag.writer import BagWriter

    with BagWriter(path, flush_interval_s=None, **writer) as bag:
        definition = message_definition(JOINT_STATE, source="typestore")
        bag.add_topic(TOPIC, JOINT_STATE, definition=definition)
        for payload, log_time in zip(payloads, log_times):
            bag.write(TOPIC, payload, log_time)
    return path


def _good_cdr(k: int, pose: np.ndarray) -> bytes:
    from nao_gpdm.bag.convert import joint_state_cdr

    return joint_state_cdr(NAMES, pose, T0 + k * STEP_NS)


@st.composite
def payloads(draw: Callable[..., Any]) -> list[bytes]:
    """Up to 20 payloads: random bytes, or a valid JointState with bytes flipped, cut or
    grown."""
    out = []
    for k in range(draw(st.integers(1, 20))):
        pose = np.array(draw(st.lists(st.floats(-1.0, 1.0), min_size=23, max_size=23)))
        good = _good_cdr(k, pose)
        how = draw(st.sampled_from(["random", "flip", "cut", "grow", "good"]))
        if how == "random":
            out.append(draw(st.binary(max_size=400)))
        elif how == "flip":
            data = bytearray(good)
            for _ in range(draw(st.integers(1, 8))):
                data[draw(st.integers(0, len(data) - 1))] ^= 1 << draw(st.integers(0, 7))
            out.append(bytes(data))
        elif how == "cut":
            out.append(good[: draw(st.integers(0, len(good) - 1))])
        elif how == "grow":
            out.append(good + draw(st.binary(min_size=1, max_size=64)))
        else:
            out.append(good)
    return out


def check_payloads(messages: list[bytes]) -> None:
    """The property of the bag reader's decode (see the module docstring)."""
    from nao_gpdm.bag.dataset import load_joint_states

    with tempfile.TemporaryDirectory() as tmp:
        times = [T0 + k * STEP_NS for k in range(len(messages))]
        bag = _write_bag(Path(tmp) / "fuzz", messages, times)
        data = load_joint_states(bag, joint_names=NAMES)
        assert data.message_count == len(messages)
        assert data.used_count + data.dropped_count == data.message_count
        for segment in data.segments:
            assert np.all(np.isfinite(segment.positions)) and np.all(np.diff(segment.times) > 0)


@SUITE
@given(messages=payloads())
def test_the_bag_reader_decodes_any_payload_without_raising(messages) -> None:
    check_payloads(messages)


# -- mutated bags ----------------------------------------------------------------------------


def make_source_bag(
    path: Path, n_messages: int = 60, compression: str = "none", chunk_size: int = 4096
) -> Path:
    """A small bag of the synthetic walk in small chunks (a few dozen record boundaries)."""
    from nao_gpdm.synth import synthesize

    walk = synthesize("walk_forward", n_messages, 100.0, seed=0).select(DEFAULT_JOINT_NAMES)
    data = [_good_cdr(k, pose) for k, pose in enumerate(walk)]
    times = [T0 + k * STEP_NS + 300_000 for k in range(n_messages)]
    return _write_bag(path, data, times, chunk_size=chunk_size, compression=compression)


def mcap_records(data: bytes) -> list[tuple[int, int, int]]:
    """``(offset, opcode, length)`` of the top-level records of an MCAP file."""
    records, offset = [], 8  # after the magic
    while offset + 9 <= len(data):
        opcode = data[offset]
        (length,) = struct.unpack_from("<Q", data, offset + 1)
        records.append((offset, opcode, length))
        offset += 9 + length
        if opcode == 0x02:  # the footer
            break
    return records


Mutation = Callable[[Path], None]


def bag_mutations(
    source: Path, flips: list[tuple[int, int]] | None = None, cuts: tuple[int, ...] = (0, 5)
) -> Iterator[tuple[str, Mutation]]:
    """Named mutations of a copy of ``source``: truncations at every record boundary and
    inside every record (``cuts``: bytes into the record; and always half way into its
    content), the given ``(byte, bit)`` flips, and metadata.yaml lies."""
    import yaml

    (mcap,) = source.glob("*.mcap")
    data = mcap.read_bytes()

    def write_mcap(content: bytes) -> Mutation:
        return lambda bag: (bag / mcap.name).write_bytes(content)

    for offset, opcode, length in mcap_records(data):
        for cut in sorted({*(offset + c for c in cuts), offset + 9 + length // 2}):
            yield f"truncate at {cut} (record 0x{opcode:02x} at {offset})", write_mcap(data[:cut])
    for byte, bit in flips or []:
        flipped = bytearray(data)
        flipped[byte % len(data)] ^= 1 << bit
        yield f"flip bit {bit} of byte {byte % len(data)}", write_mcap(bytes(flipped))

    original = yaml.safe_load((source / "metadata.yaml").read_text())

    def lie(change: Callable[[dict[str, Any]], Any]) -> Mutation:
        def mutate(bag: Path) -> None:
            info = copy.deepcopy(original)
            change(info["rosbag2_bagfile_information"])
            (bag / "metadata.yaml").write_text(yaml.safe_dump(info))

        return mutate

    def topic(info: dict[str, Any]) -> dict[str, Any]:
        return info["topics_with_message_count"][0]["topic_metadata"]

    lies: dict[str, Callable[[dict[str, Any]], Any]] = {
        "message count": lambda i: i.update(message_count=10**9),
        "topic count": lambda i: i["topics_with_message_count"][0].update(message_count=-5),
        "topic type": lambda i: topic(i).update(type="std_msgs/msg/String"),
        "topic name": lambda i: topic(i).update(name="/elsewhere"),
        "no topics": lambda i: i.update(topics_with_message_count=[]),
        "file name": lambda i: i.update(relative_file_paths=["missing_0.mcap"]),
        "two files": lambda i: i.update(relative_file_paths=[mcap.name, mcap.name]),
        "storage": lambda i: i.update(storage_identifier="sqlite3"),
        "version": lambda i: i.update(version=999),
        "start time": lambda i: i.update(starting_time={"nanoseconds_since_epoch": -1}),
        "duration type": lambda i: i.update(duration="long"),
        "qos": lambda i: topic(i).update(offered_qos_profiles="[{depth: -1}"),
        "files not a list": lambda i: i.update(files=7),
    }
    for name, change in lies.items():
        yield f"metadata lies: {name}", lie(change)
    yield "metadata not YAML", lambda bag: (bag / "metadata.yaml").write_text("{: [")
    yield "metadata empty", lambda bag: (bag / "metadata.yaml").write_text("")
    yield "metadata missing", lambda bag: (bag / "metadata.yaml").unlink()
    yield "mcap missing", lambda bag: (bag / mcap.name).unlink()


def _snapshot(directory: Path) -> dict[str, str]:
    return {
        str(p.relative_to(directory)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(directory.rglob("*"))
        if p.is_file()
    }


def bag_outcome(source: Path, mutate: Mutation, workdir: Path) -> str:
    """``"read"``, ``"refused"`` (a documented error) or ``"crashed: ..."`` (an
    undocumented exception, or the bag changed by reading it), for a mutated copy."""
    from nao_gpdm.bag.dataset import load_joint_states
    from nao_gpdm.datasets import TrainingInputError, load_training_data
    from nao_gpdm.training import TrainingConfig

    bag = workdir / "mutated"
    if bag.exists():
        shutil.rmtree(bag)
    shutil.copytree(source, bag)
    mutate(bag)
    before = _snapshot(workdir)
    outcome = "read"
    try:
        try:
            load_joint_states(bag, joint_names=NAMES)
        except ValueError:  # documented: bad topic, or a BagReadError (a DataError)
            outcome = "refused"
        try:
            load_training_data(bag, TrainingConfig(n_frames=40, n_outer=1, n_inner=1))
        except TrainingInputError:
            outcome = "refused"
    except Exception as exc:  # noqa: BLE001 - what this harness looks for
        return f"crashed: {type(exc).__name__}: {exc}"
    if _snapshot(workdir) != before:
        return "crashed: reading changed the files"
    return outcome


@pytest.fixture(scope="module")
def source_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return make_source_bag(tmp_path_factory.mktemp("fuzz") / "source")


def test_truncated_bags_and_lying_metadata_fail_only_with_documented_errors(
    source_bag: Path, tmp_path: Path
) -> None:
    outcomes = {
        name: bag_outcome(source_bag, mutate, tmp_path)
        for name, mutate in bag_mutations(source_bag)
    }
    crashed = {name: o for name, o in outcomes.items() if o.startswith("crashed")}
    assert not crashed
    # The harness did exercise both sides: most truncations refuse, a few lies still read.
    assert sum(o == "refused" for o in outcomes.values()) > 30
    assert outcomes["metadata lies: message count"] == "read"
    assert outcomes["metadata lies: topic type"] == "refused"
    assert outcomes["metadata missing"] == "read"  # rebuilt from the MCAP summary


@pytest.fixture(scope="module")
def compressed_bags(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    workdir = tmp_path_factory.mktemp("compressed")
    return {c: make_source_bag(workdir / c, compression=c) for c in ("none", "zstd", "lz4")}


@pytest.mark.parametrize("compression", ["none", "zstd", "lz4"])
@settings(SUITE, max_examples=8)
@given(flips=st.lists(st.tuples(st.integers(0, 10**6), st.integers(0, 7)), min_size=1, max_size=3))
def test_bit_flips_in_a_bag_fail_only_with_documented_errors(
    compressed_bags: dict[str, Path], compression: str, flips
) -> None:
    source = compressed_bags[compression]
    with tempfile.TemporaryDirectory() as tmp:
        for name, mutate in bag_mutations(source, flips):
            if name.startswith("flip"):
                outcome = bag_outcome(source, mutate, Path(tmp))
                assert not outcome.startswith("crashed"), (name, outcome)


# -- mutated model files ---------------------------------------------------------------------


def _npy(array: np.ndarray) -> bytes:
    buffer = io.BytesIO()
    np.save(buffer, array, allow_pickle=False)
    return buffer.getvalue()


def _read_members(path: Path) -> dict[str, bytes]:
    with zipfile.ZipFile(path) as archive:
        return {name: archive.read(name) for name in archive.namelist()}


def _header_of(members: dict[str, bytes]) -> dict[str, Any]:
    return json.loads(np.load(io.BytesIO(members["header.npy"])).tobytes())


def _with_header(members: dict[str, bytes], header: dict[str, Any]) -> dict[str, bytes]:
    raw = np.frombuffer(json.dumps(header).encode(), dtype=np.uint8)
    return {**members, "header.npy": _npy(raw)}


def _leaves(value: Any, path: tuple[Any, ...] = ()) -> Iterator[tuple[tuple[Any, ...], Any]]:
    if isinstance(value, dict):
        for key, item in value.items():
            yield from _leaves(item, (*path, key))
    elif isinstance(value, list) and value:
        yield from _leaves(value[0], (*path, 0))  # the first element stands for the list
    else:
        yield path, value


def _changed(value: Any) -> Any:
    if isinstance(value, bool):
        return not value
    if isinstance(value, int):
        return value + 1
    if isinstance(value, float):
        return value * 1.5 + 1.0
    if isinstance(value, str):
        return value + "x" if value else "x"
    return "x"


def model_mutations(path: Path) -> Iterator[tuple[str, str, bytes | dict[str, bytes]]]:
    """``(group, name, content)``: a whole file's bytes (truncations) or its members.

    Groups: ``array`` (one value changed, its hash left), ``hash`` (a digest changed),
    ``header`` (one field changed), ``truncate``, ``member`` (one removed)."""
    members = _read_members(path)
    header = _header_of(members)
    for name in header["arrays"]:
        array = np.load(io.BytesIO(members[f"{name}.npy"]))
        changed = array.copy()
        flat = changed.reshape(-1)
        if flat.size:
            flat[0] = flat[0] + 1
            yield "array", name, {**members, f"{name}.npy": _npy(changed)}
    for name in header["arrays"]:
        lying = copy.deepcopy(header)
        digest = lying["arrays"][name]["sha256"]
        lying["arrays"][name]["sha256"] = ("0" if digest[0] != "0" else "1") + digest[1:]
        yield "hash", name, _with_header(members, lying)
    for leaf, value in _leaves({k: v for k, v in header.items() if k != "arrays"}):
        lying = copy.deepcopy(header)
        target = lying
        for key in leaf[:-1]:
            target = target[key]
        target[leaf[-1]] = _changed(value)
        yield "header", "/".join(map(str, leaf)), _with_header(members, lying)
    content = path.read_bytes()
    for fraction in (0.0, 0.1, 0.5, 0.9, 0.999):
        yield "truncate", f"{fraction:g}", content[: int(len(content) * fraction)]
    for name in members:
        yield "member", name, {k: v for k, v in members.items() if k != name}


def _same_model(a: GPDM, b: GPDM) -> bool:
    pa, pb = a.posterior_, b.posterior_
    arrays = ("latent", "centred_poses", "mean", "weights", "sequence_lengths")
    return (
        all(np.array_equal(getattr(pa, n), getattr(pb, n)) for n in arrays)
        and a.header_ == b.header_
        and tuple(a.joint_names_) == tuple(b.joint_names_)
    )


def model_outcome(original: GPDM, content: bytes | dict[str, bytes], path: Path) -> str:
    """``"refused"``, ``"identical"``, ``"silently_wrong"`` or ``"crashed: ..."``."""
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        with zipfile.ZipFile(path, "w") as archive:
            for name, data in content.items():
                archive.writestr(name, data)
    listing = sorted(p.name for p in path.parent.iterdir())
    try:
        loaded = load_model(path)
    except ModelFileError:
        outcome = "refused"
    except Exception as exc:  # noqa: BLE001 - what this harness looks for
        outcome = f"crashed: {type(exc).__name__}: {exc}"
    else:
        outcome = "identical" if _same_model(original, loaded) else "silently_wrong"
    if sorted(p.name for p in path.parent.iterdir()) != listing:
        outcome = "crashed: loading wrote a file"
    return outcome


@pytest.fixture(scope="module")
def mutated_models(tiny_model_path: Path, tmp_path_factory) -> dict[tuple[str, str], str]:
    original = load_model(tiny_model_path)
    workdir = tmp_path_factory.mktemp("models")
    return {
        (group, name): model_outcome(original, content, workdir / "mutated.npz")
        for group, name, content in model_mutations(tiny_model_path)
    }


def test_every_array_hash_truncation_and_member_mutation_is_refused(mutated_models) -> None:
    groups = {"array", "hash", "truncate", "member"}
    outcomes = {key: o for key, o in mutated_models.items() if key[0] in groups}
    assert len(outcomes) > 30
    assert {key: o for key, o in outcomes.items() if o != "refused"} == {}


def test_every_header_mutation_is_refused(mutated_models) -> None:
    outcomes = {key: o for key, o in mutated_models.items() if key[0] == "header"}
    assert not any(o.startswith("crashed") for o in outcomes.values()), outcomes
    assert {key: o for key, o in outcomes.items() if o == "silently_wrong"} == {}


def test_no_header_mutation_crashes_the_loader(mutated_models) -> None:
    outcomes = {key: o for key, o in mutated_models.items() if key[0] == "header"}
    assert len(outcomes) > 20
    assert {key: o for key, o in outcomes.items() if o.startswith("crashed")} == {}


def test_data_errors_are_value_errors() -> None:
    # bag_outcome counts a ValueError from load_joint_states as documented: BagReadError is one.
    from nao_gpdm.bag.errors import BagReadError, IncompleteBagError

    assert issubclass(BagReadError, DataError) and issubclass(IncompleteBagError, ValueError)
