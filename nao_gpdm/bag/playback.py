"""What the player publishes when: the player node's ROS-free core.

:class:`PlaybackSettings` holds what the player's node parameters say (the same
names and defaults), checked once. :class:`Playback` reads the bags' topics and
then, in :meth:`Playback.play`, hands each message to a ``publish`` callback at
its due time: the bags merged by log time, from ``start_offset`` on, the recorded
intervals divided by ``rate``, again from the start while ``loop`` is set. The
schedule of each pass is fixed on a monotonic clock when its first message goes
out, so a late message does not delay the ones after it (errors do not add up).
The clock, the sleep and the "keep going" test are parameters, so the schedule is
tested without ROS and without waiting.
"""

from __future__ import annotations

import heapq
import time
from collections.abc import Callable, Collection, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

from nao_gpdm.bag.reader import BagMessage, bag_info, read_messages
from nao_gpdm.exceptions import DataError
from nao_gpdm.ros_params import NodeParameterError, check_at_least
from nao_gpdm.validation import check_bool, check_real

__all__ = ["PlaybackSettings", "PlayedTopic", "Playback", "parse_remappings"]

_NS_PER_S = 1_000_000_000
# Sleep in slices this long at most, so that a shutdown is noticed while waiting.
MAX_SLEEP_S = 0.05


def parse_remappings(pairs: Iterable[str]) -> dict[str, str]:
    """``["/a:=/b", ...]`` as ``{"/a": "/b"}``.

    Raises:
        NodeParameterError: an entry is not ``from:=to``, or remaps a topic twice.
    """
    remap: dict[str, str] = {}
    for pair in pairs:
        source, sep, target = pair.partition(":=")
        source, target = source.strip(), target.strip()
        if not sep or not source or not target:
            raise NodeParameterError("remap", f"entry {pair!r} is not of the form 'from:=to'")
        if source in remap:
            raise NodeParameterError("remap", f"topic {source!r} is remapped twice")
        remap[source] = target
    return remap


@dataclass(frozen=True)
class PlaybackSettings:
    """What the player plays, and how: its node parameters, with their defaults.

    Attributes
    ----------
    bags : bag directories (or single ``.mcap`` files), merged by log time.
    topics : only these recorded topics; empty: all.
    rate : speed multiplier of the recorded timing (> 0).
    loop : start again at the end, until stopped.
    start_offset : s of the beginning skipped (>= 0).
    remap : recorded topic -> the name it is published under.
    restamp : set ``header.stamp`` to the time of publishing.
    wait_for_subscribers, wait_for_subscribers_timeout : before the first message,
        wait up to the timeout (s) for this many subscribers on every topic.
    qos_depth : the history depth when the bag does not know the publisher's.

    Raises:
        NodeParameterError: a field with a bad value (``field`` names it).
    """

    bags: tuple[str, ...]
    topics: tuple[str, ...] = ()
    rate: float = 1.0
    loop: bool = False
    start_offset: float = 0.0
    remap: Mapping[str, str] = field(default_factory=dict)
    restamp: bool = False
    wait_for_subscribers: int = 0
    wait_for_subscribers_timeout: float = 10.0
    qos_depth: int = 1000

    def __post_init__(self) -> None:
        error = NodeParameterError
        bags = tuple(str(bag) for bag in self.bags)
        if not bags:
            raise error("bags", "is empty: name at least one bag to play")
        rate = check_real("rate", self.rate, positive=True, error=error)
        check_bool("loop", self.loop, error=error)
        start_offset = check_real("start_offset", self.start_offset, minimum=0.0, error=error)
        check_bool("restamp", self.restamp, error=error)
        check_at_least("wait_for_subscribers", self.wait_for_subscribers, 0)
        timeout = check_real(
            "wait_for_subscribers_timeout",
            self.wait_for_subscribers_timeout,
            minimum=0.0,
            error=error,
        )
        check_at_least("qos_depth", self.qos_depth, 1)
        for name, value in (
            ("bags", bags),
            ("topics", tuple(str(topic) for topic in self.topics)),
            ("rate", rate),
            ("start_offset", start_offset),
            ("remap", MappingProxyType(dict(self.remap))),
            ("wait_for_subscribers_timeout", timeout),
        ):
            object.__setattr__(self, name, value)


@dataclass
class PlayedTopic:
    """A recorded topic to play: its type, the QoS offered when it was recorded, counts."""

    name: str  # as recorded
    msgtype: str
    target: str  # the name it is published under (remapped or not)
    offered_qos_profiles: list[dict[str, Any]] = field(default_factory=list)
    published: int = 0


class Playback:
    """The messages of ``settings.bags`` with their due times; see the module docstring.

    Attributes
    ----------
    settings : what is played.
    topics : the recorded topics to play, by recorded name, in first-seen order.
    start_ns : the earliest starting time of the bags that hold messages (0: none do).
    unused_remaps : remapped names that are not played (worth a warning).
    published : messages handed to ``publish`` so far, over all passes.

    Raises:
        BagReadError: a bag cannot be read (missing, corrupt, incomplete).
        DataError: a topic is not CDR, has two types in two bags, or the bags hold
            no topics.
        NodeParameterError: ``topics`` names a topic that is in none of the bags.
    """

    def __init__(self, settings: PlaybackSettings) -> None:
        self.settings = settings
        infos = [bag_info(bag) for bag in settings.bags]
        wanted = settings.topics
        self.topics: dict[str, PlayedTopic] = {}
        for bag, info in zip(settings.bags, infos):
            for entry in info.topics:
                if wanted and entry.name not in wanted:
                    continue
                if entry.serialization_format != "cdr":
                    raise DataError(
                        f"{bag}: topic {entry.name} is {entry.serialization_format!r}, not cdr"
                    )
                target = settings.remap.get(entry.name, entry.name)
                known = self.topics.setdefault(
                    entry.name, PlayedTopic(entry.name, entry.type, target)
                )
                if known.msgtype != entry.type:
                    raise DataError(
                        f"topic {entry.name} is {known.msgtype} in one bag and {entry.type} in "
                        f"{bag}"
                    )
                known.offered_qos_profiles.extend(entry.offered_qos_profiles)
        missing = sorted(set(wanted) - set(self.topics))
        if missing:
            raise NodeParameterError("topics", f"{missing} are not in {list(settings.bags)}")
        if not self.topics:
            raise DataError(f"{list(settings.bags)} hold no topics to play")
        # An empty bag has no meaningful starting time (rosbag2 writes 0 or INT64_MAX).
        self.start_ns = min(
            (info.starting_time_ns for info in infos if info.message_count), default=0
        )
        self.unused_remaps = sorted(set(settings.remap) - set(self.topics))
        self.published = 0

    def messages(self, topics: Collection[str]) -> Iterator[BagMessage]:
        """The messages of ``topics`` (recorded names) in every bag, merged by log time."""
        if not topics:
            return iter(())
        streams = [read_messages(bag, list(topics)) for bag in self.settings.bags]
        if len(streams) == 1:
            return streams[0]
        return heapq.merge(*streams, key=lambda message: message.log_time_ns)

    def play(
        self,
        publish: Callable[[BagMessage], None],
        topics: Collection[str] | None = None,
        *,
        ok: Callable[[], bool] = lambda: True,
        clock: Callable[[], int] = time.monotonic_ns,
        sleep: Callable[[float], None] = time.sleep,
    ) -> int:
        """Hand each message to ``publish`` at its due time; the messages published.

        Plays once, or with ``loop`` pass after pass, until ``ok()`` turns false
        (checked while waiting, at least every :data:`MAX_SLEEP_S`). ``topics``
        (recorded names; default all of :attr:`topics`) are the ones there is a
        publisher for. ``clock`` is monotonic nanoseconds, ``sleep`` takes seconds.
        """
        played = list(self.topics) if topics is None else [t for t in self.topics if t in topics]
        while ok():
            finished = self._play_once(publish, played, ok, clock, sleep)
            if not finished or not self.settings.loop:
                break
        return self.published

    def _play_once(
        self,
        publish: Callable[[BagMessage], None],
        topics: Sequence[str],
        ok: Callable[[], bool],
        clock: Callable[[], int],
        sleep: Callable[[float], None],
    ) -> bool:
        """One pass; False when ``ok()`` turned false before its end."""
        settings = self.settings
        begin_ns = self.start_ns + int(round(settings.start_offset * _NS_PER_S))
        origin: int | None = None  # the clock time at which log time begin_ns is due
        for message in self.messages(topics):
            if message.log_time_ns < begin_ns:
                continue
            if origin is None:
                origin = clock()
            due = origin + (message.log_time_ns - begin_ns) / settings.rate
            if not _sleep_until(due, ok, clock, sleep):
                return False
            publish(message)
            self.topics[message.topic].published += 1
            self.published += 1
        return True

    def summary(self) -> str:
        """``published N messages (topic: n, ...)``, for the log."""
        counts = ", ".join(f"{t.name}: {t.published}" for t in self.topics.values())
        return f"published {self.published} messages ({counts})"


def _sleep_until(
    due_ns: float, ok: Callable[[], bool], clock: Callable[[], int], sleep: Callable[[float], None]
) -> bool:
    """Sleep until the clock reads ``due_ns``; False when ``ok()`` turned false meanwhile."""
    while True:
        if not ok():
            return False
        remaining = (due_ns - clock()) / _NS_PER_S
        if remaining <= 0:
            return True
        sleep(min(remaining, MAX_SLEEP_S))
