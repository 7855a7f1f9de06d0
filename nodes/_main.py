"""Every node's ``main()``, written once: start rclpy, build the node, spin, map errors to exit codes.

A node's ``main`` is :func:`run_node` with what is its own: the node class, the
errors it ends on (:class:`ExitOn`, first match wins), and, for a node that does
a job rather than serve (the player, the trainer), the job to run while the node
spins in a thread beside it. The exit codes are the BSD ``sysexits.h`` ones each
node documents; 0 after SIGINT or SIGTERM (130 for a job that stops half done).
Following ros2/demos: ``KeyboardInterrupt`` and ``ExternalShutdownException`` end
the spin, and the node is destroyed and rclpy shut down whatever happened.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from enum import Enum
from typing import Any, TypeVar

import rclpy
from rclpy.exceptions import NameValidationException, ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

__all__ = [
    "BAD_PARAMETER",
    "EXIT_CANTCREAT",
    "EXIT_DATAERR",
    "EXIT_INTERRUPTED",
    "EXIT_IOERR",
    "EXIT_NOINPUT",
    "EXIT_OK",
    "EXIT_USAGE",
    "PARAMETER_ERRORS",
    "ExitOn",
    "Phase",
    "run_node",
    "summary_line",
]

EXIT_OK = 0
EXIT_USAGE = os.EX_USAGE  # 64: a bad parameter or --ros-args
EXIT_DATAERR = os.EX_DATAERR  # 65: input data that cannot be used
EXIT_NOINPUT = os.EX_NOINPUT  # 66: a missing or unreadable input (bag, model file)
EXIT_CANTCREAT = os.EX_CANTCREAT  # 73: an output that cannot be created
EXIT_IOERR = os.EX_IOERR  # 74: writing the output failed
EXIT_INTERRUPTED = 128 + signal.SIGINT  # 130: what a shell reports for a job ended by Ctrl-C

#: Seconds rclpy and the middleware get to tear the node down (executor, node, context)
#: once its outputs are written; then the process ends with its code all the same. A
#: predictor under sim time once hung there in CI past the test's 15 s, inside
#: rclpy / FastDDS, after a clean stop.
TEARDOWN_GRACE_S = 10.0

# What rclpy.init raises when rcl cannot parse --ros-args (a missing or malformed
# --params-file ends up here).
RCLError = _rclpy.RCLError

# A bad parameter, as the core says it (ParameterError is a ValueError) and as rclpy
# does (a value of the wrong type, a typed parameter left unset, a bad topic name).
PARAMETER_ERRORS: tuple[type[Exception], ...] = (
    ValueError,
    ParameterException,
    NameValidationException,
)

NodeT = TypeVar("NodeT", bound=Node)


class Phase(Enum):
    """When an error was raised: while the node was built (it reads its parameters then)."""

    STARTING = "starting"
    RUNNING = "running"


@dataclass(frozen=True)
class ExitOn:
    """An error of one of ``types`` ends the node with ``code``, logged ``"<what>: <error>"``.

    ``phase`` limits the rule to errors raised while the node is built
    (:attr:`Phase.STARTING`) or afterwards (:attr:`Phase.RUNNING`); None: either.
    """

    types: tuple[type[BaseException], ...]
    code: int
    what: str
    phase: Phase | None = None

    def matches(self, error: BaseException, phase: Phase) -> bool:
        return isinstance(error, self.types) and self.phase in (None, phase)


BAD_PARAMETER = ExitOn(PARAMETER_ERRORS, EXIT_USAGE, "bad parameter")


def summary_line(node: Any, code: int, failure: str) -> tuple[int, str]:
    """The default ``finish``: the exit code as it is, and the node's ``summary()``."""
    return code, node.summary()


def run_node(
    name: str,
    make_node: Callable[[], NodeT],
    args: Sequence[str] | None,
    exits: Sequence[ExitOn],
    *,
    job: Callable[[NodeT], object] | None = None,
    finish: Callable[[NodeT, int, str], tuple[int, str]] = summary_line,
    interrupted: tuple[int, str] = (EXIT_OK, ""),
    interrupt_job: bool = False,
) -> int:
    """Run one node in this process; returns its exit code.

    Parameters
    ----------
    name : the logger's name (the node's).
    make_node : builds the node (after ``rclpy.init``, with ``args`` parsed).
    args : the command line, ``--ros-args`` and all; None: ``sys.argv``.
    exits : the errors that end the node with a documented code, first match first.
        Any other error is raised after the node is shut down (a bug: a traceback).
    job : run in this thread while an executor spins the node in another (so its
        parameter and graph services keep answering); the node ends when it returns.
        None: spin the node here until SIGINT or SIGTERM.
    finish : called with the node, the exit code so far and the logged failure
        (``""`` if none) while the node still exists; returns the final code and a
        summary line, logged once the node is destroyed (its rosout publisher is
        gone by then), as an error when the code is not 0.
    interrupted : the exit code and the error line after SIGINT or SIGTERM.
    interrupt_job : SIGINT and SIGTERM raise ``KeyboardInterrupt`` in the job at
        once (rclpy's own handlers would only shut the context down, so a long
        computation would run on to its next check).
    """
    logger = rclpy.logging.get_logger(name)
    options = SignalHandlerOptions.NO if interrupt_job else SignalHandlerOptions.ALL
    try:
        rclpy.init(args=None if args is None else list(args), signal_handler_options=options)
    except RCLError as exc:
        logger.error(f"bad ROS arguments (is the --params-file there and valid YAML?): {exc}")
        return EXIT_USAGE
    # Set explicitly: a shell starting a background job ignores SIGINT for it.
    previous = (
        {
            sig: signal.signal(sig, signal.default_int_handler)
            for sig in (signal.SIGINT, signal.SIGTERM)
        }
        if interrupt_job
        else {}
    )
    node: NodeT | None = None
    executor: SingleThreadedExecutor | None = None
    spinner: threading.Thread | None = None
    phase = Phase.STARTING
    code, failure, summary = EXIT_OK, "", ""
    crashed = False
    try:
        node = make_node()
        phase = Phase.RUNNING
        if job is None:
            _shutdown_as_interrupt(rclpy.spin, node)
        else:
            executor = SingleThreadedExecutor()
            executor.add_node(node)
            spinner = threading.Thread(target=_spin, args=(executor,), daemon=True)
            spinner.start()
            _shutdown_as_interrupt(job, node)
    except (KeyboardInterrupt, ExternalShutdownException):
        code, text = interrupted
        if text:
            logger.error(text)
    except Exception as exc:
        rule = next((rule for rule in exits if rule.matches(exc, phase)), None)
        if rule is None:
            crashed = True
            raise
        code, failure = rule.code, f"{rule.what}: {exc}"
        logger.error(failure)
    finally:
        if node is not None:
            code, summary = finish(node, code, failure)
        # The outputs are safe now: whatever rclpy does from here, the process ends (1
        # after a bug's traceback, as Python would exit).
        unlogged = [summary] if summary else []
        watchdog = threading.Timer(
            TEARDOWN_GRACE_S, _end_process, args=(name, 1 if crashed else code, unlogged)
        )
        watchdog.daemon = True
        watchdog.start()
        if executor is not None:
            executor.shutdown(timeout_sec=1.0)
        if spinner is not None:
            spinner.join(timeout=2.0)
        if node is not None:
            node.destroy_node()
        if summary:
            (logger.error if code else logger.info)(summary)
            unlogged.clear()
        rclpy.try_shutdown()
        watchdog.cancel()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return code


def _end_process(name: str, code: int, unlogged: list[str]) -> None:
    """What the teardown watchdog does: say why (and the summary, if not logged yet) on
    stderr, not through rclpy's logger, then end the process with ``code`` at once."""
    for line in unlogged:
        print(f"[{name}] {line}", file=sys.stderr)
    print(
        f"[{name}] rclpy did not tear the node down within {TEARDOWN_GRACE_S:g} s; exiting",
        file=sys.stderr,
        flush=True,
    )
    os._exit(code)


def _shutdown_as_interrupt(call: Callable[..., object], *args: Any) -> None:
    """``call(*args)``, with an RCLError raised once the context is shut down turned into
    the ExternalShutdownException it stands for.

    SIGINT or SIGTERM shut the context down while a callback or the executor was using
    it: rclpy then raises RCLError ("publisher's context is invalid", "failed to
    initialize wait set") from the publish or the next wait. Seen in CI on the recorder,
    the predictor and the sims, each ending a clean stop with a traceback and exit 1.
    """
    try:
        call(*args)
    except RCLError as exc:
        if rclpy.ok():
            raise
        raise ExternalShutdownException() from exc


def _spin(executor: SingleThreadedExecutor) -> None:
    try:
        _shutdown_as_interrupt(executor.spin)
    except (ExternalShutdownException, KeyboardInterrupt):
        pass  # the job's thread sees the shutdown too and ends the job
