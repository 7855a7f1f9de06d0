"""Start and stop ROS 2 processes for tests and benchmarks, with DDS kept on loopback.

Every process gets ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and a ``ROS_DOMAIN_ID``
that no other test of this session (nor, most likely, another pytest run on the same
machine) uses, so parallel runs cannot see each other's topics. Processes are always
ended through their own handle: SIGINT first, SIGKILL when they do not stop in time.
"""

from __future__ import annotations

import importlib.util
import itertools
import os
import queue
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from nao_gpdm.commands.record import yaml_parameter

REPO_ROOT = Path(__file__).resolve().parents[1]
PUBLISHER_SCRIPT = Path(__file__).resolve().parent / "ros_publisher.py"

# Domain ids 1..101 are valid for every DDS vendor with default ports (0 is the
# common default, so it is avoided). Starting from the pid spreads parallel pytest
# runs over the range; the counter keeps tests within one run apart.
_DOMAIN_IDS = itertools.count(os.getpid() * 7)


def next_domain_id() -> int:
    """A ROS domain id in 1..101, different for each call in this process (up to 101)."""
    return 1 + next(_DOMAIN_IDS) % 101


def ros_env(domain_id: int, python_path: Sequence[str | Path] = ()) -> dict[str, str]:
    """The environment for a ROS process on ``domain_id``, restricted to loopback.

    ``python_path`` entries come first on PYTHONPATH (e.g. to shadow a package).
    """
    env = dict(os.environ)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["ROS_DOMAIN_ID"] = str(domain_id)
    env.pop("ROS_STATIC_PEERS", None)
    env["PYTHONUNBUFFERED"] = "1"
    # The source tree must win over any stale install, and must work without one.
    env["PYTHONPATH"] = os.pathsep.join(
        [*map(str, python_path), str(REPO_ROOT), *filter(None, [env.get("PYTHONPATH")])]
    )
    return env


def node_command(node: str) -> list[str]:
    """The command that runs ``nao_gpdm.nodes.<node>``, installed or from the source tree.

    After ``pip install -e .`` the nodes import as ``nao_gpdm.nodes``; in a bare source
    tree ``nodes/`` is not yet that package, so it is registered under that name
    first (as :func:`nao_gpdm.commands.record.ensure_nodes_package` does).
    """
    if importlib.util.find_spec("nao_gpdm.nodes") is not None:
        return [sys.executable, "-m", f"nao_gpdm.nodes.{node}"]
    bootstrap = (
        "import runpy, sys; "
        "from nao_gpdm.commands.record import ensure_nodes_package; "
        "ensure_nodes_package(); "
        f"runpy.run_module('nao_gpdm.nodes.{node}', run_name='__main__', alter_sys=True)"
    )
    return [sys.executable, "-c", bootstrap]


class RosProcess:
    """A child process whose stdout and stderr lines are collected by a reader thread."""

    def __init__(
        self,
        argv: Sequence[str],
        domain_id: int,
        name: str = "",
        *,
        python_path: Sequence[str | Path] = (),
        preexec_fn: Callable[[], None] | None = None,
    ) -> None:
        self.argv = list(argv)
        self.domain_id = domain_id
        self.name = name or Path(self.argv[-1]).name
        self.lines: list[str] = []
        self._lines: queue.Queue[str] = queue.Queue()
        self.popen = subprocess.Popen(
            self.argv,
            env=ros_env(domain_id, python_path),
            cwd=REPO_ROOT,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            bufsize=1,
            preexec_fn=preexec_fn,
        )
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.popen.stdout is not None
        for line in self.popen.stdout:
            line = line.rstrip("\n")
            self.lines.append(line)
            self._lines.put(line)

    @property
    def pid(self) -> int:
        return self.popen.pid

    @property
    def output(self) -> str:
        return "\n".join(self.lines)

    def wait_for_line(self, text: str, timeout: float = 20.0) -> str:
        """Block until a line containing ``text`` appears; raise if the process ends first."""
        deadline = time.monotonic() + timeout
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise TimeoutError(
                    f"{self.name}: no line containing {text!r} within {timeout} s; "
                    f"output so far:\n{self.output}"
                )
            try:
                line = self._lines.get(timeout=min(remaining, 0.1))
            except queue.Empty:
                if self.popen.poll() is not None and self._lines.empty():
                    self._reader.join(timeout=1.0)
                    while not self._lines.empty():
                        line = self._lines.get()
                        if text in line:
                            return line
                    raise RuntimeError(
                        f"{self.name} exited with {self.popen.returncode} before printing "
                        f"{text!r}; output:\n{self.output}"
                    ) from None
                continue
            if text in line:
                return line

    def send_signal(self, sig: int) -> None:
        if self.popen.poll() is None:
            self.popen.send_signal(sig)

    def wait(self, timeout: float) -> int:
        """Wait for the exit code; raises ``subprocess.TimeoutExpired`` when still running."""
        code = self.popen.wait(timeout=timeout)
        self._reader.join(timeout=2.0)
        return code

    def stop(self, sig: int = signal.SIGINT, timeout: float = 10.0) -> int:
        """Send ``sig``, wait up to ``timeout`` s, SIGKILL when still running; the exit code."""
        if self.popen.poll() is None:
            self.popen.send_signal(sig)
            try:
                return self.wait(timeout)
            except subprocess.TimeoutExpired:
                self.kill()
        return self.wait(timeout)

    def kill(self) -> None:
        if self.popen.poll() is None:
            self.popen.kill()
        self.popen.wait(timeout=10.0)
        self._reader.join(timeout=2.0)


@contextmanager
def ros_process(
    argv: Sequence[str],
    domain_id: int,
    name: str = "",
    stop_timeout: float = 10.0,
    **options: Any,
) -> Iterator[RosProcess]:
    """Run ``argv`` for the ``with`` block; it is always ended (SIGINT, then SIGKILL).

    ``options`` go to :class:`RosProcess` (``python_path``, ``preexec_fn``).
    """
    proc = RosProcess(argv, domain_id, name, **options)
    try:
        yield proc
    finally:
        try:
            proc.stop(signal.SIGINT, timeout=stop_timeout)
        finally:
            proc.kill()


def ros_args(**parameters: object) -> list[str]:
    """``--ros-args -p name:=value ...`` with values written as YAML."""
    argv = ["--ros-args"]
    for name, value in parameters.items():
        argv += yaml_parameter(name, value)
    return argv


def publisher_command(
    *,
    rate_hz: float,
    count: int,
    topic: str = "/joint_states",
    log: Path | None = None,
    wait_subscribers: int = 1,
    extra: Sequence[str] = (),
) -> list[str]:
    """The command line of ``test/ros_publisher.py`` (see its ``--help``)."""
    argv = [
        sys.executable,
        str(PUBLISHER_SCRIPT),
        "--topic",
        topic,
        "--rate",
        str(rate_hz),
        "--count",
        str(count),
        "--wait-subscribers",
        str(wait_subscribers),
    ]
    if log is not None:
        argv += ["--log", str(log)]
    return argv + list(extra)


def read_send_log(path: Path) -> list[tuple[int, int]]:
    """The ``(sequence, send_time_ns)`` pairs the publisher logged, in order."""
    pairs = []
    for line in path.read_text().splitlines():
        seq, sent = line.split(",")
        pairs.append((int(seq), int(sent)))
    return pairs


# -- independent bag readers ------------------------------------------------------------------


@dataclass(frozen=True)
class ReadMessage:
    """One message as an independent reader returns it; ``decoded`` is that reader's object."""

    topic: str
    msgtype: str
    data: bytes
    log_time_ns: int
    decoded: Any


def read_with_rosbags(bag: Path) -> list[ReadMessage]:
    """Every message of ``bag`` through rosbags (its own rosbag2 reader and CDR decoder)."""
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    typestore = get_typestore(Stores.ROS2_JAZZY)
    with Reader(bag) as reader:
        return [
            ReadMessage(
                connection.topic,
                connection.msgtype,
                bytes(raw),
                timestamp,
                typestore.deserialize_cdr(raw, connection.msgtype),
            )
            for connection, timestamp, raw in reader.messages()
        ]


def read_with_mcap(bag: Path) -> list[ReadMessage]:
    """Every message of ``bag`` through mcap + mcap-ros2-support, files in metadata order."""
    import yaml
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    messages = []
    for name in info["relative_file_paths"]:
        with open(bag / name, "rb") as stream:
            reader = make_reader(stream, decoder_factories=[DecoderFactory()])
            for schema, channel, message, decoded in reader.iter_decoded_messages():
                messages.append(
                    ReadMessage(channel.topic, schema.name, message.data, message.log_time, decoded)
                )
    return messages


def read_metadata_yaml(bag: Path) -> dict[str, Any]:
    import yaml

    return yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
