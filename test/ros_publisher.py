"""A JointState publisher for tests and benchmarks, with countable messages.

Message ``seq`` carries ``str(seq)`` in ``header.frame_id``, its send time in
``header.stamp`` and positions that are a known function of ``seq``
(:func:`joint_state_fields`), so a reader can tell exactly which messages
arrived and whether their content is intact. Every send is logged as
``seq,send_time_ns`` to ``--log``. ``--bad`` replaces a few messages by
malformed ones (see :data:`BAD_KINDS`) and also publishes std_msgs/String on
``/chatter`` and diagnostic_msgs/KeyValue on ``/mystery`` (a type tests make
unimportable for the recorder); it does not wait for ``/mystery`` subscribers.

Prints ``READY`` once the wanted number of subscribers matched, ``DONE`` at the
end. Runs until ``--count`` messages were sent (0: until SIGINT/SIGTERM).
"""

from __future__ import annotations

import argparse
import math
import struct
import sys
import time
from typing import Any

NAO_JOINTS = (
    "HeadYaw HeadPitch LShoulderPitch LShoulderRoll LElbowYaw LElbowRoll LWristYaw LHand "
    "LHipYawPitch LHipRoll LHipPitch LKneePitch LAnklePitch LAnkleRoll RHipYawPitch RHipRoll "
    "RHipPitch RKneePitch RAnklePitch RAnkleRoll RShoulderPitch RShoulderRoll RElbowYaw "
    "RElbowRoll RWristYaw RHand"
).split()

# seq -> what is wrong with that message in --bad mode.
BAD_KINDS = {3: "mismatch", 5: "nan", 7: "empty", 9: "huge"}
HUGE_LENGTH = 131_072  # 1 MiB of float64 positions


def joint_state_fields(seq: int, bad: bool = False) -> dict[str, object]:
    """The frame_id, name, position, velocity and effort of message ``seq``."""
    kind = BAD_KINDS.get(seq) if bad else None
    if kind == "empty":
        return {"frame_id": "", "name": [], "position": [], "velocity": [], "effort": []}
    names = list(NAO_JOINTS)
    position = [0.5 * math.sin(0.01 * seq + j) for j in range(len(names))]
    velocity = [0.01 * seq + j for j in range(len(names))]
    if kind == "mismatch":
        position = position[:20]
    elif kind == "nan":
        position[4] = math.nan
        velocity[0] = math.inf
    elif kind == "huge":
        position = [float(k % 1000) for k in range(HUGE_LENGTH)]
    return {
        "frame_id": str(seq),
        "name": names,
        "position": position,
        "velocity": velocity,
        "effort": [],
    }


def chatter_text(seq: int) -> str:
    return f"chatter {seq}"


def build_joint_state(seq: int, sent_ns: int, bad: bool = False) -> Any:
    """Message ``seq`` as sent at ``sent_ns`` (a sensor_msgs/JointState)."""
    from sensor_msgs.msg import JointState

    fields = joint_state_fields(seq, bad)
    message = JointState()
    message.header.stamp.sec, message.header.stamp.nanosec = divmod(sent_ns, 1_000_000_000)
    message.header.frame_id = fields["frame_id"]
    message.name = fields["name"]
    message.position = fields["position"]
    message.velocity = fields["velocity"]
    message.effort = fields["effort"]
    return message


class FastJointStates:
    """Serialized messages patched in place, for rates a Python message build cannot reach.

    ``frame_id`` is ``seq`` as 10 digits so the CDR layout never moves: the stamp
    sits at bytes 4..12 and the digits at 16..26 (after the 4-byte encapsulation
    header, two int32 and the string length).
    """

    def __init__(self) -> None:
        from rclpy.serialization import serialize_message

        message = build_joint_state(0, 0)
        message.header.frame_id = "0" * 10
        self.template = bytearray(serialize_message(message))
        if bytes(self.template[16:26]) != b"0" * 10:
            raise RuntimeError("unexpected JointState CDR layout")

    def make(self, seq: int, sent_ns: int) -> bytes:
        sec, nanosec = divmod(sent_ns, 1_000_000_000)
        self.template[4:12] = struct.pack("<iI", sec, nanosec)
        self.template[16:26] = b"%010d" % seq
        return bytes(self.template)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--topic", default="/joint_states")
    parser.add_argument("--rate", type=float, default=100.0, help="messages per second")
    parser.add_argument("--count", type=int, default=0, help="0: until interrupted")
    parser.add_argument("--log", help="append 'seq,send_time_ns' lines here")
    parser.add_argument("--wait-subscribers", type=int, default=1)
    parser.add_argument("--wait-timeout", type=float, default=30.0)
    parser.add_argument("--depth", type=int, default=1000)
    parser.add_argument("--best-effort", action="store_true")
    parser.add_argument("--bad", action="store_true")
    parser.add_argument(
        "--fast", action="store_true", help="patched pre-serialized messages (fixed positions)"
    )
    parser.add_argument("--linger", type=float, default=0.5, help="s to stay up after the end")
    args = parser.parse_args(argv)

    import rclpy
    from diagnostic_msgs.msg import KeyValue
    from rclpy.executors import ExternalShutdownException
    from rclpy.impl.implementation_singleton import rclpy_implementation
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String

    rclpy.init()
    node = rclpy.create_node("test_publisher")
    reliability = ReliabilityPolicy.BEST_EFFORT if args.best_effort else ReliabilityPolicy.RELIABLE
    qos = QoSProfile(depth=args.depth, reliability=reliability)
    publisher = node.create_publisher(JointState, args.topic, qos)
    chatter = node.create_publisher(String, "/chatter", 10) if args.bad else None
    mystery = node.create_publisher(KeyValue, "/mystery", 10) if args.bad else None
    log = open(args.log, "w") if args.log else None  # noqa: SIM115 - closed in finally
    seq = 0
    try:
        deadline = time.monotonic() + args.wait_timeout
        while publisher.get_subscription_count() < args.wait_subscribers:
            if time.monotonic() > deadline:
                print("no subscriber matched", file=sys.stderr)
                return 1
            time.sleep(0.01)
        if chatter is not None:
            while chatter.get_subscription_count() < args.wait_subscribers:
                if time.monotonic() > deadline:
                    print("no subscriber matched /chatter", file=sys.stderr)
                    return 1
                time.sleep(0.01)
        print("READY", flush=True)

        period = 1.0 / args.rate
        fast = FastJointStates() if args.fast else None
        start = time.monotonic()
        while rclpy.ok() and (args.count == 0 or seq < args.count):
            # A fixed schedule from the start, so jitter never accumulates into drift;
            # at high rates a late wake-up sends the backlog at once.
            due = start + seq * period
            delay = due - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            sent = time.time_ns()
            if fast is not None:
                publisher.publish(fast.make(seq, sent))
            else:
                publisher.publish(build_joint_state(seq, sent, args.bad))
            if log is not None:
                log.write(f"{seq},{sent}\n")
            if chatter is not None and mystery is not None and seq % 10 == 0:
                chatter.publish(String(data=chatter_text(seq)))
                mystery.publish(KeyValue(key="seq", value=str(seq)))
            seq += 1
            if log is not None and seq % 256 == 0:
                log.flush()
        if log is not None:
            log.flush()
        print(f"DONE {seq}", flush=True)
        time.sleep(args.linger)  # let reliable retransmissions finish
    except (KeyboardInterrupt, ExternalShutdownException):
        print(f"DONE {seq}", flush=True)
    except rclpy_implementation.RCLError:
        # SIGINT shut the context down between the loop's check and a publish: a stop
        # (nao_gpdm.nodes._main treats the nodes' own the same way).
        if rclpy.ok():
            raise
        print(f"DONE {seq}", flush=True)
    finally:
        if log is not None:
            log.close()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
