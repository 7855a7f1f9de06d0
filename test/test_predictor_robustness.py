"""The predictor node over DDS on a bad stream: stamps that jump, a zero stamp, raw garbage.

One predictor process runs with ``use_sim_time``; the probe (an rclpy node in this
process, on its own loopback domain) publishes ``/clock`` and, in four phases,
JointStates of the tiny walk:

A. 30 stamped messages (stamp = sim time), one with a zero stamp among them, random
   bytes and a JointState CDR cut in half (published raw: rmw cannot decode them);
B. 30 more;
C. 30 stamped 100 s earlier (a bag looped without ``restamp``): the first is held,
   the next confirms the jump and predictions resume;
D. 20 unstamped ones: the first is held, then they are timed on arrival, which under
   ``use_sim_time`` is the sim clock (1000 s and on), not the wall clock.

Every valid stamped message but C's first must get its prediction (stamp + one step),
and the diagnostics and the log must say what happened, once per kind.
"""

from __future__ import annotations

import signal
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip("rclpy")

from ros_helpers import REPO_ROOT, next_domain_id, node_command, ros_args, ros_process  # noqa: E402
from ros_probe import InProcessNode  # noqa: E402

from nao_gpdm.joints import DEFAULT_JOINT_NAMES  # noqa: E402

NAMES = list(DEFAULT_JOINT_NAMES)
STEP_NS = 10_000_000
_NS = 1_000_000_000
SIM0_NS = 1000 * _NS  # the sim clock's start: far from the wall clock's 1.7e9 s
JUMP_NS = 100 * _NS
COMMAND = "/predictor/next_joint_command"


def _ns(stamp: Any) -> int:
    return stamp.sec * _NS + stamp.nanosec


class SimProbe(InProcessNode):
    """Publishes /clock and /joint_states (messages or raw bytes), records the outputs."""

    def __init__(self, domain_id: int) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import JointState

        super().__init__(domain_id, "robustness_probe")
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        self.states = self.node.create_publisher(JointState, "/joint_states", qos)
        self.clock = self.node.create_publisher(Clock, "/clock", 10)
        self.keep(JointState, COMMAND, qos)
        self.keep(DiagnosticArray, "/diagnostics", qos)
        self.start()

    def wait_for(self, what: str, condition: Callable[[], Any], timeout: float = 30.0) -> Any:
        # this test's waits cross a sim-time node under load: 30 s each, as before
        return super().wait_for(what, condition, timeout)

    def tick(self, sim_ns: int) -> None:
        from rosgraph_msgs.msg import Clock

        message = Clock()
        message.clock.sec, message.clock.nanosec = divmod(sim_ns, _NS)
        self.clock.publish(message)

    def send(self, positions: np.ndarray, stamp_ns: int) -> None:
        self.states.publish(self.joint_state(positions, stamp_ns))

    @staticmethod
    def joint_state(positions: np.ndarray, stamp_ns: int) -> Any:
        from sensor_msgs.msg import JointState

        message = JointState()
        message.header.stamp.sec, message.header.stamp.nanosec = divmod(stamp_ns, _NS)
        message.name = NAMES
        message.position = [float(p) for p in positions]
        return message


def _diagnostics(array: Any) -> dict[str, str]:
    (status,) = [s for s in array.status if s.name.endswith(": prediction")]
    return {kv.key: kv.value for kv in status.values}


def test_predictions_resume_after_a_jump_a_zero_stamp_and_garbage_under_sim_time(
    tiny_model_path: Path, tiny_walk: np.ndarray
) -> None:
    from rclpy.serialization import serialize_message

    poses = tiny_walk[200:400]
    argv = node_command("predictor") + [
        "--ros-args",
        "--params-file",
        str(REPO_ROOT / "config" / "predictor.yaml"),
        *ros_args(model=str(tiny_model_path), use_sim_time=True, diagnostics_period_s=0.2)[1:],
    ]
    domain = next_domain_id()
    probe = SimProbe(domain)
    sim = SIM0_NS
    sent: dict[str, list[int]] = {"stamped": [], "held": []}
    rng = np.random.default_rng(1)

    def step(positions: np.ndarray | None, stamp_ns: int | None, kind: str = "stamped") -> None:
        nonlocal sim
        sim += STEP_NS
        probe.tick(sim)
        time.sleep(0.003)  # the clock first, as a simulator publishes it
        if positions is not None and stamp_ns is not None:
            probe.send(positions, stamp_ns)
            sent[kind].append(stamp_ns)
        time.sleep(0.007)

    try:
        with ros_process(argv, domain, "predictor") as node:
            node.wait_for_line("filter: model")
            probe.wait_matched("the predictor to match the probe", probe.states)
            for _ in range(5):  # the clock runs before the motion starts
                step(None, None)
            # -- A: stamped, with a zero stamp and raw garbage among them ----------------
            for k in range(30):
                step(poses[k], sim + STEP_NS)
                if k == 10:
                    probe.send(poses[k], 0)  # valid but unstamped: an outlier here
                if k == 20:
                    probe.states.publish(rng.integers(0, 256, 64, dtype=np.uint8).tobytes())
                    whole = serialize_message(probe.joint_state(poses[k], sim))
                    probe.states.publish(whole[: len(whole) // 2])
            # -- B: on ------------------------------------------------------------------
            for k in range(30, 60):
                step(poses[k], sim + STEP_NS)
            # -- C: the stamps jump back 100 s ------------------------------------------
            for k in range(60, 90):
                step(poses[k], sim + STEP_NS - JUMP_NS, "held" if k == 60 else "stamped")
            # -- D: unstamped, timed on the sim clock -----------------------------------
            first_d_sim = sim
            for k in range(90, 110):
                step(None, None)
                probe.send(poses[k], 0)
            last_d_sim = sim
            stamped = set(sent["stamped"])

            def predicted() -> list[int]:
                return [_ns(m.header.stamp) - STEP_NS for m in probe.get(COMMAND)]

            def unstamped_predictions() -> list[int]:
                return sorted(i for i in predicted() if i not in stamped)

            probe.wait_for("every stamped prediction", lambda: stamped <= set(predicted()))
            # Unstamped messages are timed on arrival by the node's sim clock, which lags
            # the probe's under load: two can arrive within one tick, and the second is
            # then dropped as a duplicate stamp (counted; measured under load: 0-5 of
            # the 20). So at least 10 answered, not all.
            probe.wait_for("the unstamped predictions", lambda: len(unstamped_predictions()) >= 10)
            # Those answered before the sim clock moves on again (settled() below steps
            # it): a message still queued then is timed later, rightly.
            unstamped = unstamped_predictions()

            def settled() -> dict[str, str] | None:
                step(None, None)  # diagnostics run on the sim clock: keep it going
                for array in reversed(probe.get("/diagnostics")):
                    values = _diagnostics(array)
                    if int(values["outputs"]) == len(probe.get(COMMAND)):
                        return values
                return None

            diagnostics = probe.wait_for("diagnostics counting every output", settled)
            assert node.popen.poll() is None, "the predictor died"
            assert node.stop(signal.SIGINT, timeout=15) == 0, node.output
        output = node.output
    finally:
        probe.close()

    commands = [_ns(m.header.stamp) for m in probe.get(COMMAND)]
    inputs = {stamp - STEP_NS for stamp in commands}
    # Every valid stamped message was predicted, but the one that started the jump.
    assert set(sent["stamped"]) <= inputs
    assert not set(sent["held"]) & inputs
    # The unstamped ones: timed on arrival, which is the sim clock (ROS time of the node),
    # each time once (a second message on the same tick is dropped, not answered twice).
    assert len(unstamped) >= 10, (unstamped, diagnostics)
    assert len(set(unstamped)) == len(unstamped), unstamped
    # The node reads the sim clock from /clock, which lags under load: within a second
    # of phase D's sim times is the sim clock (the wall clock is ~1.7e18 ns, the jumped
    # stamps 100 s back).
    slack = 100 * STEP_NS
    assert all(first_d_sim - slack <= t <= last_d_sim + slack for t in unstamped), unstamped
    print(f"diagnostics: {diagnostics}")

    # Diagnostics: the drops and restarts, by kind; the garbage never reached the node.
    assert int(diagnostics["dropped_outlier_stamp"]) == 1
    assert int(diagnostics["dropped_zero_stamp"]) >= 2  # A's lone one, D's first
    assert int(diagnostics["stamp_jumps"]) == 2  # back 100 s, then to the sim clock
    assert int(diagnostics["filter_resets"]) == 2
    assert int(diagnostics["inputs"]) == int(diagnostics["outputs"]) + int(diagnostics["dropped"])
    assert int(diagnostics["inputs"]) == len(sent["stamped"]) + len(sent["held"]) + 1 + 20
    # Each kind logged once.
    for text in ("dropped a message (zero_stamp)", "dropped a message (outlier_stamp)"):
        assert sum(text in line for line in output.splitlines()) == 1, (text, output)
    jumps = [line for line in output.splitlines() if "stamps jumped" in line]
    # From B's last stamp to C's second: 100 s back, 20 ms on.
    assert len(jumps) == 1 and "jumped -99.980 s" in jumps[0], output
    assert "Traceback" not in output


class WallProbe(InProcessNode):
    """Publishes /joint_states on the wall clock, keeps the commands and diagnostics."""

    def __init__(self, domain_id: int) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import JointState

        super().__init__(domain_id, "backlog_probe")
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        self.states = self.node.create_publisher(JointState, "/joint_states", qos)
        self.keep(JointState, COMMAND, qos)
        self.keep(DiagnosticArray, "/diagnostics", qos)
        self.start()

    def send(self, positions: np.ndarray, stamp_ns: int) -> None:
        self.states.publish(SimProbe.joint_state(positions, stamp_ns))

    def predicted(self) -> set[int]:
        return {_ns(m.header.stamp) - STEP_NS for m in self.get(COMMAND)}


def test_a_stalled_predictor_catches_up_and_beyond_the_backlog_limit_skips_counted(
    tiny_model_path: Path, tiny_walk: np.ndarray
) -> None:
    """SIGSTOP stands for a loaded machine: a stall shorter than ``coalesce_backlog``
    input periods loses nothing; a longer one skips to the newest input, every skipped
    one counted as ``coalesced`` (none lost uncounted), and predictions go on."""
    import os

    poses = tiny_walk[200:400]
    limit = 100  # 1 s at 100 Hz
    argv = node_command("predictor") + ros_args(
        model=str(tiny_model_path), coalesce_backlog=limit, diagnostics_period_s=0.2
    )
    domain = next_domain_id()
    probe = WallProbe(domain)
    sent: list[int] = []

    def stream(n: int, stall_s: float = 0.0, node: Any = None) -> None:
        """n messages at 100 Hz on the wall clock; the node stopped for ``stall_s``
        from the tenth on."""
        start = time.monotonic()
        stopped_until = None
        for k in range(n):
            delay = start + k * 0.01 - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            if k == 10 and stall_s:
                os.kill(node.pid, signal.SIGSTOP)
                stopped_until = time.monotonic() + stall_s
            if stopped_until is not None and time.monotonic() >= stopped_until:
                os.kill(node.pid, signal.SIGCONT)
                stopped_until = None
            stamp = time.time_ns() // STEP_NS * STEP_NS
            if sent and stamp <= sent[-1]:
                stamp = sent[-1] + STEP_NS
            probe.send(poses[k % len(poses)], stamp)
            sent.append(stamp)
        if stopped_until is not None:
            time.sleep(max(0.0, stopped_until - time.monotonic()))
            os.kill(node.pid, signal.SIGCONT)

    try:
        with ros_process(argv, domain, "predictor") as node:
            try:
                node.wait_for_line("filter: model")
                probe.wait_matched("the predictor to match the probe", probe.states)
                # Until a prediction comes back: both ends have matched.
                deadline = time.monotonic() + 30
                while not probe.get(COMMAND) and time.monotonic() < deadline:
                    stream(1)
                    time.sleep(0.01)
                time.sleep(0.6)  # a pause: the measured stream starts a new run
                del sent[:]
                stream(60, stall_s=0.3, node=node)  # ~30 waiting: under the limit
                short = list(sent)
                probe.wait_for(
                    "the short stall's predictions", lambda: set(short) <= probe.predicted()
                )
                stream(400, stall_s=2.5, node=node)  # ~250 waiting: over it
            finally:
                os.kill(node.pid, signal.SIGCONT)

            def settled() -> dict[str, str] | None:
                arrays = probe.get("/diagnostics")
                if not arrays:
                    return None
                values = _diagnostics(arrays[-1])
                caught_up = set(sent[-50:]) <= probe.predicted()
                counted = int(values["outputs"]) == len(probe.get(COMMAND))
                return values if caught_up and counted else None

            diagnostics = probe.wait_for("the long stall's end", settled, timeout=30)
            assert node.stop(signal.SIGINT, timeout=15) == 0, node.output
        output = node.output
    finally:
        probe.close()

    predicted = probe.predicted()
    long = sent[len(short) :]
    missed = [stamp for stamp in long if stamp not in predicted]
    coalesced = int(diagnostics["coalesced"])
    assert set(short) <= predicted  # the short stall: nothing lost
    assert coalesced > limit  # the long one: skipped ...
    assert len(missed) == coalesced, (len(missed), diagnostics)  # ... each one counted
    assert int(diagnostics["dropped"]) == 0
    assert set(long[-50:]) <= predicted  # and predictions went on
    assert sum("coalesce_backlog=100" in line for line in output.splitlines()) == 1, output
