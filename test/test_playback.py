"""The player's ROS-free core: what goes out when, on a simulated clock (no rclpy, no waiting).

Bags are written by this project's BagWriter with known log times; the schedule is
checked against plain arithmetic: a message recorded ``dt`` after the first one
played is due ``dt / rate`` after the pass started.
"""

from __future__ import annotations

from pathlib import Path

import pytest

pytest.importorskip("mcap")

from nao_gpdm.bag.errors import BagReadError  # noqa: E402
from nao_gpdm.bag.playback import (  # noqa: E402
    MAX_SLEEP_S,
    Playback,
    PlaybackSettings,
    parse_remappings,
)
from nao_gpdm.bag.reader import BagMessage  # noqa: E402
from nao_gpdm.bag.writer import BagWriter  # noqa: E402
from nao_gpdm.exceptions import DataError, ParameterError  # noqa: E402

T0 = 1_700_000_000_000_000_000
MS = 1_000_000


def _bag(path: Path, rows: list[tuple[str, int]], msgtype: str = "std_msgs/msg/String") -> Path:
    """A bag with one message per ``(topic, ms after T0)`` row; the data names the row."""
    with BagWriter(path) as writer:
        for topic in dict.fromkeys(topic for topic, _ in rows):
            writer.add_topic(topic, msgtype)
        for topic, ms in rows:
            text = f"{topic}@{ms}".encode()
            # std_msgs/String CDR: encapsulation header, length (with NUL), bytes, NUL.
            data = b"\x00\x01\x00\x00" + (len(text) + 1).to_bytes(4, "little") + text + b"\x00"
            writer.write(topic, data, T0 + ms * MS)
    return path


class FakeClock:
    """Monotonic nanoseconds that only move when slept; records every sleep."""

    def __init__(self, start_ns: int = 5_000_000_000) -> None:
        self.now_ns = start_ns
        self.sleeps: list[float] = []

    def __call__(self) -> int:
        return self.now_ns

    def sleep(self, seconds: float) -> None:
        assert seconds > 0
        self.sleeps.append(seconds)
        self.now_ns += int(round(seconds * 1e9))


def _play(playback: Playback, clock: FakeClock, **options: object) -> list[tuple[int, str]]:
    """``(clock ns at publishing, data)`` for every message published."""
    out: list[tuple[int, str]] = []

    def publish(message: BagMessage) -> None:
        out.append((clock(), message.data[8:-1].decode()))

    playback.play(publish, clock=clock, sleep=clock.sleep, **options)
    return out


def test_two_bags_merge_by_log_time_at_the_recorded_intervals(tmp_path: Path) -> None:
    a = _bag(tmp_path / "a", [("/a", 0), ("/a", 30), ("/a", 100)])
    b = _bag(tmp_path / "b", [("/b", 10), ("/b", 30), ("/b", 250)])
    playback = Playback(PlaybackSettings(bags=(str(a), str(b))))
    assert list(playback.topics) == ["/a", "/b"]
    assert playback.start_ns == T0
    clock = FakeClock()
    start = clock()
    played = _play(playback, clock)
    assert [data for _, data in played] == ["/a@0", "/b@10", "/a@30", "/b@30", "/a@100", "/b@250"]
    offsets_ms = [(t - start) / MS for t, _ in played]
    assert offsets_ms == pytest.approx([0, 10, 30, 30, 100, 250], abs=1e-6)
    # Long waits are cut into slices, so that a shutdown is noticed.
    assert max(clock.sleeps) <= MAX_SLEEP_S
    assert playback.published == 6
    assert playback.summary() == "published 6 messages (/a: 3, /b: 3)"


def test_rate_and_start_offset_scale_and_skip(tmp_path: Path) -> None:
    bag = _bag(tmp_path / "bag", [("/a", ms) for ms in (0, 100, 500, 600, 1000)])
    settings = PlaybackSettings(bags=(str(bag),), rate=2.0, start_offset=0.5)
    clock = FakeClock()
    start = clock()
    played = _play(Playback(settings), clock)
    assert [data for _, data in played] == ["/a@500", "/a@600", "/a@1000"]
    # From the offset on, twice as fast; the first one at once (nothing waits for 0.5 s).
    assert [(t - start) / MS for t, _ in played] == pytest.approx([0, 50, 250], abs=1e-6)


def test_a_late_message_does_not_delay_the_next(tmp_path: Path) -> None:
    bag = _bag(tmp_path / "bag", [("/a", ms) for ms in (0, 10, 20, 30)])
    clock = FakeClock()
    start = clock()
    out: list[int] = []

    def slow_publish(message: BagMessage) -> None:
        out.append(clock() - start)
        if len(out) == 2:
            clock.now_ns += 15 * MS  # publishing the second took 15 ms

    Playback(PlaybackSettings(bags=(str(bag),))).play(slow_publish, clock=clock, sleep=clock.sleep)
    # The third was due at 20 ms and went at 25 ms; the fourth is on time again.
    assert [t / MS for t in out] == pytest.approx([0, 10, 25, 30], abs=1e-6)


def test_loop_plays_pass_after_pass_until_not_ok(tmp_path: Path) -> None:
    bag = _bag(tmp_path / "bag", [("/a", 0), ("/a", 40)])
    playback = Playback(PlaybackSettings(bags=(str(bag),), loop=True))
    clock = FakeClock()
    start = clock()
    played = _play(playback, clock, ok=lambda: clock() - start < 200 * MS)
    data = [d for _, d in played]
    # Each pass starts right after the last one's end: 0, 40 | 40, 80 | ... | 160, (200: stop).
    assert data == ["/a@0", "/a@40"] * 4 + ["/a@0"]
    assert [(t - start) / MS for t, _ in played] == pytest.approx(
        [0, 40, 40, 80, 80, 120, 120, 160, 160]
    )
    assert playback.published == len(data)
    # Without loop: one pass, and ok() false stops in the middle of it.
    once = Playback(PlaybackSettings(bags=(str(bag),)))
    assert [d for _, d in _play(once, FakeClock())] == ["/a@0", "/a@40"]
    published: list[BagMessage] = []
    stopped = FakeClock()
    once.play(published.append, ok=lambda: not published, clock=stopped, sleep=stopped.sleep)
    assert len(published) == 1


def test_topics_remap_and_only_the_published_ones(tmp_path: Path) -> None:
    bag = _bag(tmp_path / "bag", [("/a", 0), ("/b", 5), ("/c", 10)])
    settings = PlaybackSettings(
        bags=(str(bag),), topics=("/a", "/b"), remap={"/a": "/renamed", "/zzz": "/x"}
    )
    playback = Playback(settings)
    assert {name: t.target for name, t in playback.topics.items()} == {
        "/a": "/renamed",
        "/b": "/b",
    }
    assert playback.unused_remaps == ["/zzz"]
    # A topic without a publisher (its type could not be imported) is not played.
    assert [d for _, d in _play(playback, FakeClock(), topics={"/b"})] == ["/b@5"]
    assert playback.summary() == "published 1 messages (/a: 0, /b: 1)"


def test_an_empty_bag_does_not_move_the_start(tmp_path: Path) -> None:
    full = _bag(tmp_path / "full", [("/a", 300), ("/a", 310)])
    empty = tmp_path / "empty"
    with BagWriter(empty) as writer:
        writer.add_topic("/a", "std_msgs/msg/String")
    playback = Playback(PlaybackSettings(bags=(str(empty), str(full))))
    assert playback.start_ns == T0 + 300 * MS
    clock = FakeClock()
    start = clock()
    assert [(t - start) / MS for t, _ in _play(playback, clock)] == pytest.approx([0, 10])


def test_bag_problems_are_errors_that_say_what(tmp_path: Path) -> None:
    strings = _bag(tmp_path / "strings", [("/a", 0)])
    other = _bag(tmp_path / "other", [("/a", 0)], msgtype="std_msgs/msg/Header")
    with pytest.raises(BagReadError, match="missing"):
        Playback(PlaybackSettings(bags=(str(tmp_path / "missing"),)))
    with pytest.raises(DataError, match="/a is std_msgs/msg/String in one bag and std_msgs/"):
        Playback(PlaybackSettings(bags=(str(strings), str(other))))
    with pytest.raises(ParameterError, match=r"topics \['/nope'\] are not in") as raised:
        Playback(PlaybackSettings(bags=(str(strings),), topics=("/nope",)))
    assert raised.value.field == "topics"
    empty = tmp_path / "empty"
    BagWriter(empty).close()
    with pytest.raises(DataError, match="hold no topics to play"):
        Playback(PlaybackSettings(bags=(str(empty),)))


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("bags", (), "bags is empty"),
        ("rate", 0.0, "rate must be > 0"),
        ("rate", float("nan"), "rate must be a finite real number"),
        ("start_offset", -1.0, "start_offset must be >= 0"),
        ("loop", "yes", "loop must be true or false"),
        ("wait_for_subscribers", -1, "wait_for_subscribers must be >= 0, got -1"),
        ("wait_for_subscribers_timeout", -1.0, "wait_for_subscribers_timeout must be >= 0"),
        ("qos_depth", 0, "qos_depth must be >= 1, got 0"),
    ],
)
def test_settings_name_the_parameter_to_fix(field: str, value: object, message: str) -> None:
    fields: dict[str, object] = {"bags": ("some_bag",), field: value}
    with pytest.raises(ParameterError, match=message) as raised:
        PlaybackSettings(**fields)  # type: ignore[arg-type]
    assert raised.value.field == field


def test_settings_are_frozen_plain_values() -> None:
    settings = PlaybackSettings(bags=[Path("b")], topics=["/a"], remap={"/a": "/b"}, rate=2)  # type: ignore[arg-type]
    assert settings.bags == ("b",) and settings.topics == ("/a",)
    assert settings.rate == 2.0 and type(settings.rate) is float
    with pytest.raises(TypeError):
        settings.remap["/c"] = "/d"  # type: ignore[index]
    with pytest.raises(AttributeError):
        settings.loop = True  # type: ignore[misc]


def test_parse_remappings() -> None:
    assert parse_remappings(["/a:=/b", " c := d "]) == {"/a": "/b", "c": "d"}
    for bad in (["/a"], ["/a:="], [":=/b"], ["/a:=/b", "/a:=/c"]):
        with pytest.raises(ValueError, match="remap"):
            parse_remappings(bad)
