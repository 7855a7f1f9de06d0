"""recover_bag on truncated, killed and failed bags, checked with rosbags and mcap.

What must survive is computed from the writer's flush points (the file size after
each explicit flush), or from what a killed writer process acknowledged on stdout.
"""

from __future__ import annotations

import os
import random
import shutil
import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import pytest
from mcap.reader import make_reader
from rosbags.rosbag2 import Reader

from nao_gpdm.bag.metadata import read_metadata
from nao_gpdm.bag.reader import BagReadError, read_messages
from nao_gpdm.bag.recovery import recover_bag
from nao_gpdm.bag.writer import BagWriter

REPO_ROOT = Path(__file__).resolve().parents[1]
STRING = "std_msgs/msg/String"
T0 = 1_700_000_000_000_000_000


def payload(i: int) -> bytes:
    """A CDR std_msgs/String whose text names the message (hand-built, not via the library)."""
    text = f"message {i:06d}".encode() + b"\x00"
    return b"\x00\x01\x00\x00" + len(text).to_bytes(4, "little") + text


def read_both(bag: Path) -> list[tuple[bytes, int]]:
    """Messages via rosbags and via mcap; asserts the two independent readers agree."""
    with Reader(bag) as reader:
        via_rosbags = [(bytes(d), t) for _, t, d in reader.messages()]
    via_mcap = []
    for entry in read_metadata(bag).files:
        with open(bag / entry.path, "rb") as stream:
            for _, _, message in make_reader(stream).iter_messages(log_time_order=False):
                via_mcap.append((bytes(message.data), message.log_time))
    assert via_rosbags == via_mcap
    return via_mcap


def child_env() -> dict[str, str]:
    return dict(os.environ, PYTHONPATH=str(REPO_ROOT), PYTHONUNBUFFERED="1")


@pytest.fixture(scope="module")
def unfinished_bag(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list, list]:
    """An unclosed bag (as after SIGKILL), its flush points and the messages written."""
    bag = tmp_path_factory.mktemp("src") / "run"
    writer = BagWriter(bag, flush_interval_s=None)
    writer.add_topic("/chatter", STRING)
    written, flush_points = [], [(0, 0)]
    for i in range(120):
        written.append((payload(i), T0 + i * 1_000_000))
        writer.write("/chatter", *written[-1])
        if i % 7 == 6:
            writer.flush()
            flush_points.append((writer.file_paths[-1].stat().st_size, i + 1))
    # Never closed: the file ends after the last flushed chunk, like a killed recorder's.
    return writer.file_paths[-1], flush_points, written


def test_truncation_at_random_offsets_keeps_every_flushed_chunk(
    unfinished_bag: tuple[Path, list, list], tmp_path: Path
) -> None:
    source, flush_points, written = unfinished_bag
    size = source.stat().st_size
    rng = random.Random(7)
    cuts = sorted({0, 5, 8, 40, size, *(rng.randrange(size) for _ in range(25))})
    for cut in cuts:
        bag = tmp_path / f"cut_{cut}"
        bag.mkdir()
        target = bag / f"{bag.name}_0.mcap"
        with open(source, "rb") as src, open(target, "wb") as dst:
            dst.write(src.read(cut))
        report = recover_bag(bag)
        # Chunks are written only at flush points: every chunk flushed before the cut
        # survives; the next one too when the cut falls in its trailing message index.
        flushed = max(count for offset, count in flush_points if offset <= cut)
        following = min([count for offset, count in flush_points if offset > cut] or [flushed])
        recovered = read_both(bag)
        assert len(recovered) in (flushed, following), f"cut at {cut}"
        assert recovered == written[: len(recovered)], f"cut at {cut}"
        assert report.message_count == len(recovered)
        assert read_metadata(bag).message_count == len(recovered)
        assert report.files[0].status == "recovered"
        if cut >= flush_points[1][0]:
            last_flush = max(offset for offset, _ in flush_points if offset <= cut)
            assert 0 <= report.files[0].discarded_bytes <= cut - last_flush


def test_recovering_a_complete_bag_changes_no_data(tmp_path: Path) -> None:
    bag = tmp_path / "fine"
    with BagWriter(bag, max_bag_size=4000) as writer:
        writer.add_topic("/chatter", STRING, offered_qos_profiles=[{"depth": 3}])
        for i in range(200):
            writer.write("/chatter", payload(i), T0 + i)
    before = {p.name: p.read_bytes() for p in bag.glob("*.mcap")}
    old_meta = read_metadata(bag)
    (bag / "metadata.yaml").unlink()
    report = recover_bag(bag)
    assert {p.name: p.read_bytes() for p in bag.glob("*.mcap")} == before
    assert all(f.status == "complete" for f in report.files)
    new_meta = read_metadata(bag)
    assert new_meta.files == old_meta.files
    assert new_meta.topics == old_meta.topics  # QoS and hash come back from the channels
    assert len(read_both(bag)) == 200


def test_split_bag_with_an_unfinished_last_file(tmp_path: Path) -> None:
    bag = tmp_path / "split"
    writer = BagWriter(bag, max_bag_duration_s=0.05, flush_interval_s=None)
    writer.add_topic("/chatter", STRING)
    written = []
    for i in range(130):  # 1 ms apart: files of 50 messages
        written.append((payload(i), T0 + i * 1_000_000))
        writer.write("/chatter", *written[-1])
    writer.flush()
    assert len(writer.file_paths) == 3  # two finished files and the open one
    report = recover_bag(bag)
    assert [f.status for f in report.files] == ["complete", "complete", "recovered"]
    assert read_both(bag) == written
    assert [f.message_count for f in read_metadata(bag).files] == [50, 50, 30]


def test_corrupt_chunk_is_skipped_and_later_chunks_kept(
    unfinished_bag: tuple[Path, list, list], tmp_path: Path
) -> None:
    source, flush_points, written = unfinished_bag
    data = bytearray(source.read_bytes())
    # Flip a byte inside the third chunk's messages (between flush points 2 and 3).
    start, end = flush_points[2][0], flush_points[3][0]
    text_at = data.index(b"message 000015", start, end)
    data[text_at + 8] ^= 0xFF
    bag = tmp_path / "corrupt"
    bag.mkdir()
    (bag / "corrupt_0.mcap").write_bytes(bytes(data))
    report = recover_bag(bag)
    assert report.files[0].bad_chunk_count == 1
    expected = written[:14] + written[21 : flush_points[-1][1]]
    assert read_both(bag) == expected


def test_directory_without_mcap_is_an_error(tmp_path: Path) -> None:
    with pytest.raises(BagReadError, match="no .mcap"):
        recover_bag(tmp_path)
    with pytest.raises(BagReadError, match="not a bag directory"):
        recover_bag(tmp_path / "missing")


KILLED_WRITER = textwrap.dedent(
    """
    import sys, time
    from nao_gpdm.bag.writer import BagWriter

    def payload(i):
        text = f"message {i:06d}".encode() + b"\\x00"
        return b"\\x00\\x01\\x00\\x00" + len(text).to_bytes(4, "little") + text

    writer = BagWriter(sys.argv[1], flush_interval_s=0.1)
    writer.add_topic("/chatter", "std_msgs/msg/String")
    print("READY", flush=True)
    i, deadline = 0, time.monotonic()
    while True:  # 100 Hz, the recorder's pattern: write, acknowledge, timer check
        t = time.time_ns()
        writer.write("/chatter", payload(i), t)
        print(i, t, flush=True)
        writer.flush_if_due(time.time_ns())
        i += 1
        deadline += 0.01
        time.sleep(max(0.0, deadline - time.monotonic()))
    """
)


def run_and_kill(bag: Path, delay_s: float) -> list[tuple[int, int]]:
    """Start the writer process, SIGKILL it after ``delay_s``; return what it acknowledged."""
    process = subprocess.Popen(
        [sys.executable, "-c", KILLED_WRITER, str(bag)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=child_env(),
    )
    lines: list[str] = []
    ready = threading.Event()

    def pump() -> None:
        assert process.stdout is not None
        for line in process.stdout:
            if line.strip() == "READY":
                ready.set()
            else:
                lines.append(line)

    reader = threading.Thread(target=pump, daemon=True)
    reader.start()
    try:
        assert ready.wait(30), "writer process did not start"
        time.sleep(delay_s)
    finally:
        process.kill()
        process.wait(10)
        reader.join(10)
    assert process.returncode == -signal.SIGKILL, process.stderr.read() if process.stderr else ""
    return [(int(a), int(b)) for a, b in (line.split() for line in lines)]


def test_sigkill_loses_at_most_one_flush_interval(tmp_path: Path) -> None:
    rng = random.Random(11)
    for k in range(3):
        bag = tmp_path / f"killed_{k}"
        acknowledged = run_and_kill(bag, rng.uniform(0.35, 0.9))
        assert len(acknowledged) > 20
        assert not (bag / "metadata.yaml").exists()  # it really died uncleanly
        recover_bag(bag)
        recovered = read_both(bag)
        expected = [(payload(i), t) for i, t in acknowledged]
        assert recovered == expected[: len(recovered)]  # an ordered prefix, bytes intact
        last_acknowledged = acknowledged[-1][1]
        must_survive = [m for m in expected if m[1] <= last_acknowledged - 100_000_000]
        assert recovered[: len(must_survive)] == must_survive
        loss_ms = (last_acknowledged - (recovered[-1][1] if recovered else T0)) / 1e6
        assert loss_ms <= 100 + 20, f"kill {k}: {loss_ms:.1f} ms of data lost"


FULL_DISK_WRITER = textwrap.dedent(
    """
    import errno, resource, signal, sys
    from nao_gpdm.bag.writer import BagWriter, BagWriteError

    def payload(i):
        text = f"message {i:06d}".encode() + b"\\x00"
        return b"\\x00\\x01\\x00\\x00" + len(text).to_bytes(4, "little") + text

    writer = BagWriter(sys.argv[1], flush_interval_s=None)
    writer.add_topic("/chatter", "std_msgs/msg/String")
    # A file size limit behaves like a full disk: writes fail with EFBIG.
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    resource.setrlimit(resource.RLIMIT_FSIZE, (20_000, 20_000))
    i = 0
    try:
        while True:
            writer.write("/chatter", payload(i), 1_700_000_000_000_000_000 + i)
            i += 1
            if i % 10 == 0:
                writer.flush()
                print("FLUSHED", i, flush=True)
    except BagWriteError as exc:
        print("ERROR", exc.errno, str(exc), flush=True)
    try:
        writer.write("/chatter", payload(i), 1_700_000_000_000_000_000 + i)
    except BagWriteError as exc:
        print("AGAIN", str(exc), flush=True)
    writer.close()
    sys.exit(3)
    """
)


def test_write_error_keeps_what_was_flushed(tmp_path: Path) -> None:
    bag = tmp_path / "full"
    out = subprocess.run(
        [sys.executable, "-c", FULL_DISK_WRITER, str(bag)],
        capture_output=True,
        text=True,
        timeout=60,
        env=child_env(),
    )
    assert out.returncode == 3, out.stderr
    lines = out.stdout.splitlines()
    flushed = [int(line.split()[1]) for line in lines if line.startswith("FLUSHED")]
    error = next(line for line in lines if line.startswith("ERROR"))
    assert error.startswith(f"ERROR {27}")  # EFBIG
    assert "File too large" in error and "nao-gpdm bag recover" in error
    assert any(line.startswith("AGAIN") and "failed earlier" in line for line in lines)
    assert flushed and (bag / "full_0.mcap").stat().st_size <= 20_000
    recover_bag(bag)
    recovered = read_both(bag)
    assert len(recovered) >= flushed[-1]
    assert recovered == [(payload(i), T0 + i) for i in range(len(recovered))]


def test_reader_refuses_unfinished_file_until_recovered(
    unfinished_bag: tuple[Path, list, list], tmp_path: Path
) -> None:
    source, flush_points, written = unfinished_bag
    bag = tmp_path / "plain"
    bag.mkdir()
    shutil.copy(source, bag / "plain_0.mcap")
    with pytest.raises(BagReadError, match="nao-gpdm bag recover"):
        list(read_messages(bag))
    recover_bag(bag)
    assert [(m.data, m.log_time_ns) for m in read_messages(bag)] == written[: flush_points[-1][1]]
