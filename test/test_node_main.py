"""``nao_gpdm.nodes._main.run_node``: how a node process ends."""

from __future__ import annotations

import subprocess
import sys
import textwrap

from ros_helpers import next_domain_id

from nao_gpdm.launch import ros_env

# A node whose timer sees the context shut down under it, as rclpy's SIGINT handler does
# while a callback runs: its next publish raises RCLError, not ExternalShutdownException.
_SHUT_DOWN_MID_CALLBACK = textwrap.dedent(
    """
    import sys
    import rclpy
    from rclpy.node import Node
    from std_msgs.msg import String
    from nao_gpdm.nodes._main import run_node

    class Racing(Node):
        def __init__(self):
            super().__init__("racing")
            self.publisher = self.create_publisher(String, "/racing", 10)
            self.create_timer(0.05, self.tick)

        def tick(self):
            rclpy.shutdown()  # what the signal handler does, between two statements here
            self.publisher.publish(String(data="late"))

        def summary(self):
            return "racing: stopped"

    sys.exit(run_node("racing", Racing, [], []))
    """
)


def _run(script: str) -> subprocess.CompletedProcess[str]:
    """``script`` in a Python process of its own, on a DDS domain of its own."""
    return subprocess.run(
        [sys.executable, "-c", script],
        env=ros_env(next_domain_id()),
        capture_output=True,
        text=True,
        timeout=60,
    )


def test_a_shutdown_under_a_running_callback_is_a_clean_stop() -> None:
    done = _run(_SHUT_DOWN_MID_CALLBACK)
    assert done.returncode == 0, done.stderr
    assert "Traceback" not in done.stderr and "racing: stopped" in done.stderr + done.stdout


# A node whose teardown never returns, as rclpy / FastDDS once did in CI after a clean
# stop: the process still ends, with the node's code, once the grace is over.
_HANGS_IN_TEARDOWN = textwrap.dedent(
    """
    import sys
    import threading
    import rclpy
    from rclpy.node import Node
    from nao_gpdm.nodes import _main

    _main.TEARDOWN_GRACE_S = 1.0

    class Hanging(Node):
        def __init__(self):
            super().__init__("hanging")
            self.create_timer(0.05, rclpy.shutdown)  # a clean stop, as after SIGINT

        def destroy_node(self):
            threading.Event().wait()  # never returns

        def summary(self):
            return "hanging: stopped"

    def finish(node, code, failure):
        return 3, node.summary()  # the code the watchdog must keep

    sys.exit(_main.run_node("hanging", Hanging, [], [], finish=finish))
    """
)


def test_a_teardown_that_hangs_still_ends_the_process_with_its_code() -> None:
    done = _run(_HANGS_IN_TEARDOWN)
    assert done.returncode == 3, done.stderr
    assert "hanging: stopped" in done.stderr
    assert "did not tear the node down within 1 s" in done.stderr
