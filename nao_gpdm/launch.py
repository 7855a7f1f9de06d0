"""Start, watch and stop ROS 2 node processes, with DDS kept on loopback.

ROS 2 from PyPI has no ``ros2 launch`` here, so the demo, the benchmarks and the
tests start their nodes with this module. Every process gets
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and the ``ROS_DOMAIN_ID`` it is given,
and is always ended through its own handle: SIGINT first, SIGKILL when it does
not stop in time.
"""

from __future__ import annotations

import os
import queue
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import nao_gpdm

# Re-exported: the demo, benchmarks and tests build their node command lines from here.
from nao_gpdm.ros_params import ros_args

__all__ = [
    "SOURCE_ROOT",
    "NodeProcess",
    "node_command",
    "node_process",
    "ros_args",
    "ros_env",
]

# The source tree this package runs from (it has nodes/ beside nao_gpdm/), if any.
_SOURCE_ROOT = Path(nao_gpdm.__file__).resolve().parents[1]
SOURCE_ROOT: Path | None = _SOURCE_ROOT if (_SOURCE_ROOT / "nodes").is_dir() else None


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
    source = [str(SOURCE_ROOT)] if SOURCE_ROOT is not None else []
    env["PYTHONPATH"] = os.pathsep.join(
        [*map(str, python_path), *source, *filter(None, [env.get("PYTHONPATH")])]
    )
    return env


def node_command(node: str) -> list[str]:
    """The command that runs the node ``nao_gpdm.nodes.<node>`` with this interpreter."""
    return [sys.executable, "-m", f"nao_gpdm.nodes.{node}"]


class NodeProcess:
    """A child process whose stdout and stderr lines are collected by a reader thread."""

    def __init__(
        self,
        argv: Sequence[str],
        domain_id: int,
        name: str = "",
        *,
        python_path: Sequence[str | Path] = (),
        preexec_fn: Callable[[], None] | None = None,
        cwd: str | Path | None = None,
    ) -> None:
        self.argv = list(argv)
        self.domain_id = domain_id
        self.name = name or Path(self.argv[-1]).name
        self.lines: list[str] = []
        self._lines: queue.Queue[str] = queue.Queue()
        self.popen = subprocess.Popen(
            self.argv,
            env=ros_env(domain_id, python_path),
            cwd=cwd,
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

    def wait_for_all(self, texts: Sequence[str], timeout: float = 20.0) -> None:
        """Block until each of ``texts`` has appeared in some line, in any order.

        Unlike :meth:`wait_for_line` this reads every line printed so far, so lines
        that come in another order than expected (a node subscribing to several
        topics as they appear) are not missed.
        """
        deadline = time.monotonic() + timeout
        while True:
            lines = list(self.lines)
            missing = [text for text in texts if not any(text in line for line in lines)]
            if not missing:
                return
            if self.popen.poll() is not None:
                raise RuntimeError(
                    f"{self.name} exited with {self.popen.returncode} before printing "
                    f"{missing}; output:\n{self.output}"
                )
            if time.monotonic() > deadline:
                raise TimeoutError(
                    f"{self.name}: no lines containing {missing} within {timeout} s; "
                    f"output so far:\n{self.output}"
                )
            time.sleep(0.05)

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
def node_process(
    argv: Sequence[str],
    domain_id: int,
    name: str = "",
    stop_timeout: float = 10.0,
    **options: Any,
) -> Iterator[NodeProcess]:
    """Run ``argv`` for the ``with`` block; it is always ended (SIGINT, then SIGKILL).

    ``options`` go to :class:`NodeProcess` (``python_path``, ``preexec_fn``).
    """
    proc = NodeProcess(argv, domain_id, name, **options)
    try:
        yield proc
    finally:
        try:
            proc.stop(signal.SIGINT, timeout=stop_timeout)
        finally:
            proc.kill()
