"""The floor of the predictor benchmark's round trip: a node that does nothing but echo.

Run by ``benchmarks/_predict_e2e.py`` in place of the predictor: it subscribes to
``/joint_states`` and publishes each message back at once on the predictor's
next-pose topic, stamped one model step later as the predictor stamps its
prediction, with the same QoS and executor. What the probe measures against it is
what rclpy and FastDDS cost across two processes on this machine, with no model.

Usage: ``python benchmarks/_predict_echo.py --step-ns N`` (ROS domain from the
environment); prints ``echo: ready`` once subscribed, ends on SIGINT.
"""

from __future__ import annotations

import argparse

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile
from sensor_msgs.msg import JointState

_NS = 1_000_000_000


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--step-ns", type=int, required=True, help="the model's step")
    parser.add_argument("--command-topic", default="/predictor/next_joint_command")
    args = parser.parse_args()
    rclpy.init()
    node = Node("predict_echo")
    qos = QoSProfile(depth=1000)
    publisher = node.create_publisher(JointState, args.command_topic, qos)

    def echo(msg: JointState) -> None:
        stamp = msg.header.stamp.sec * _NS + msg.header.stamp.nanosec + args.step_ns
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, _NS)
        publisher.publish(msg)

    node.create_subscription(JointState, "/joint_states", echo, qos)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    print("echo: ready", flush=True)
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
