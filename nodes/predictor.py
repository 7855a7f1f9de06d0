"""Publish a fitted kPCA-GPDM's next-state predictions for a live JointState stream.

Run as ``predictor --ros-args -p model:=walk.npz`` (or ``nao-gpdm predict walk.npz``).
Each JointState on ``joint_states_topic`` is mapped by joint name onto the model's
joints, its latent point is inferred with the previous one as prior (METHOD.md §3),
and the node publishes (topic names are parameters; ``~`` is the node's namespace):

- ``latent_topic`` / ``next_latent_topic`` (geometry_msgs/PointStamped, 3-D models
  only; default ``~/latent``, ``~/next_latent``): the current and the predicted next
  latent point, in frame ``frame_id``.
- ``latent_state_topic`` / ``next_latent_state_topic`` (sensor_msgs/JointState with
  names ``latent_0..latent_{d-1}``; default ``~/latent_state``, ``~/next_latent_state``):
  the same for any latent dimension (the only common message with a header and a
  named vector).
- ``joint_command_topic`` (sensor_msgs/JointState, default ``~/next_joint_command``):
  the predicted next pose in the model's joint order, stamp = input stamp + one
  model step, clamped to the NAO joint limits (positions only).
- ``trajectory_topic`` (trajectory_msgs/JointTrajectory, default ``~/trajectory``):
  the next ``horizon`` poses, ``time_from_start`` = (i + 1) model steps, for
  ros2_control's joint_trajectory_controller.
- ``markers_topic`` (visualization_msgs/MarkerArray, default ``~/markers``, every
  ``markers_period_s``): the learned latent trajectory, the current point and the
  predicted horizon, for RViz or Foxglove.
- ``diagnostics_topic`` (diagnostic_msgs/DiagnosticArray, default ``/diagnostics``,
  every ``diagnostics_period_s``): input rate, compute time p50/p99, input age
  (stamp to prediction, meaningful when the stamps share this machine's clock)
  p50/p99, prediction uncertainty (``pose_std_rad``), outputs and dropped inputs by
  reason.

Other parameters: ``model`` (path, required), ``mode`` (``filter`` | ``generate``),
``horizon`` (10), ``rate_hz`` (0: the model's training rate from its file),
``reset_gap_s`` (0.5: a longer stamp gap restarts the filter), ``clamp`` (true),
``min_observed`` (0: half the model's joints; an input with fewer finite model
joints is dropped), ``input_reliability`` (``reliable`` | ``best_effort``),
``qos_depth`` (1000: bursts wait, not dropped), ``start_latent`` (double array;
generate mode's start, default the first training latent), ``generate_steps`` (0:
forever), ``wait_for_subscribers`` (generate mode: start once the joint commands
have this many subscribers; 0: at once). All but the model and the topics are
:class:`nao_gpdm.streaming.PredictorSettings`, which checks them.

In ``generate`` mode no input is needed: the model's mean rollout is published as
joint commands (and latents) at the model's rate, the paper's "motion
representation" (§7).

A bad message (names and positions of different lengths, too many joints missing
or NaN, a repeated or earlier stamp) is dropped, counted in the diagnostics and
logged the first time per kind; a message lacking some model joints is predicted
from the rest (logged once per set of missing joints). Exit codes: 0 on SIGINT,
64 (EX_USAGE) for a bad parameter, 65 (EX_DATAERR) for a model that does not fit
the robot (no joint names, non-NAO joints with clamping on), 66 (EX_NOINPUT) for a
model file that is missing or corrupt.
"""

from __future__ import annotations

import array
import sys
from collections.abc import Sequence
from typing import Any

import numpy as np
from builtin_interfaces.msg import Duration as DurationMsg
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, PointStamped
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.exceptions import ParameterUninitializedException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import ColorRGBA, Header
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
from visualization_msgs.msg import Marker, MarkerArray

from nao_gpdm.exceptions import ModelFileError, ModelMismatchError
from nao_gpdm.model_io import load_model
from nao_gpdm.nodes._main import (
    BAD_PARAMETER,
    EXIT_DATAERR,
    EXIT_NOINPUT,
    ExitOn,
    run_node,
)
from nao_gpdm.ros_params import NodeParameterError
from nao_gpdm.streaming import Prediction, PredictorSettings, Rejection, StreamPredictor

_NS_PER_S = 1_000_000_000
# Queued inputs one callback takes beyond the one the executor handed it.
DRAIN_LIMIT = 64
EXITS = (
    ExitOn((ModelFileError, OSError), EXIT_NOINPUT, "cannot load the model"),
    ExitOn((ModelMismatchError,), EXIT_DATAERR, "the model does not fit this robot"),
    BAD_PARAMETER,
)


def _duration_msg(ns: int) -> DurationMsg:
    return DurationMsg(sec=ns // _NS_PER_S, nanosec=ns % _NS_PER_S)


def _set_stamp(header: Header, ns: int) -> None:
    header.stamp.sec, header.stamp.nanosec = divmod(ns, _NS_PER_S)


def _doubles(values: np.ndarray) -> array.array:
    # array('d') is taken by the generated message setters without a per-item check.
    return array.array("d", np.ascontiguousarray(values, dtype=np.float64).tobytes())


class PredictorNode(Node):
    """Thin adapter: JointState in, :class:`StreamPredictor`, predictions out."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("predictor", **kwargs)
        self._declare_parameters()
        self.settings = settings = self._settings()
        param = self._param
        model_path = param("model")
        if not model_path:
            raise NodeParameterError("model", "is empty: give the model file (-p model:=walk.npz)")
        self.model = load_model(model_path)  # ModelFileError / OSError: exit 66
        try:
            self.core = StreamPredictor(self.model, settings)
        except ModelMismatchError as exc:  # exit 65
            raise ModelMismatchError(f"{model_path}: {exc}") from exc
        self.joint_names = list(self.core.joint_names)
        self.dims = self.model.n_components
        self._create_publishers()
        self._last: Prediction | None = None
        if settings.markers_period_s > 0:
            self.create_timer(settings.markers_period_s, self.publish_markers)
        if settings.diagnostics_period_s > 0:
            self.create_timer(settings.diagnostics_period_s, self.publish_diagnostics)

        if settings.mode == "generate":
            self._waiting_for = settings.wait_for_subscribers
            if self._waiting_for:
                self.get_logger().info(
                    f"waiting for {self._waiting_for} subscriber(s) of "
                    f"{self._pub_command.topic_name}"
                )
            self.create_timer(1.0 / self.core.rate_hz, self._generate_once)
        else:
            reliability = (
                ReliabilityPolicy.RELIABLE
                if settings.input_reliability == "reliable"
                else ReliabilityPolicy.BEST_EFFORT
            )
            self._subscription = self.create_subscription(
                JointState,
                param("joint_states_topic"),
                self.on_joint_state,
                QoSProfile(depth=settings.qos_depth, reliability=reliability),
            )
        self.get_logger().info(
            f"{settings.mode}: model {model_path} ({len(self.joint_names)} joints, "
            f"{self.dims}-D, {self.core.rate_hz:g} Hz, horizon {settings.horizon})"
        )

    def _declare_parameters(self) -> None:
        describe = ParameterDescriptor
        declare = self.declare_parameter
        declare("model", "", describe(description="model file (.npz) from nao-gpdm train/fit"))
        declare("mode", "filter", describe(description="filter (needs input) | generate"))
        declare("horizon", 10, describe(description="poses predicted ahead"))
        declare("rate_hz", 0.0, describe(description="model step rate; 0: the model file's"))
        declare("reset_gap_s", 0.5, describe(description="stamp gap that restarts the filter"))
        declare("clamp", True, describe(description="clip outputs to the NAO joint limits"))
        declare("min_observed", 0, describe(description="finite joints an input needs; 0: half"))
        declare("joint_states_topic", "/joint_states", describe(description="input"))
        declare("latent_topic", "~/latent", describe(description="PointStamped (3-D)"))
        declare("next_latent_topic", "~/next_latent", describe(description="PointStamped (3-D)"))
        declare("latent_state_topic", "~/latent_state", describe(description="any dimension"))
        declare("next_latent_state_topic", "~/next_latent_state", describe(description="any d"))
        declare("joint_command_topic", "~/next_joint_command", describe(description="JointState"))
        declare("trajectory_topic", "~/trajectory", describe(description="JointTrajectory"))
        declare("markers_topic", "~/markers", describe(description="MarkerArray"))
        declare("diagnostics_topic", "/diagnostics", describe(description="DiagnosticArray"))
        declare("frame_id", "nao_gpdm_latent", describe(description="frame of latent outputs"))
        declare("markers_period_s", 1.0, describe(description="0: no markers"))
        declare("diagnostics_period_s", 1.0, describe(description="0: no diagnostics"))
        declare("input_reliability", "reliable", describe(description="reliable | best_effort"))
        declare("qos_depth", 1000, describe(description="history depth of input and outputs"))
        declare(
            "start_latent",
            Parameter.Type.DOUBLE_ARRAY,
            describe(description="generate mode's start; default the first training latent"),
        )
        declare("generate_steps", 0, describe(description="generate mode: steps; 0 forever"))
        declare(
            "wait_for_subscribers",
            0,
            describe(description="generate mode: start once the commands have this many"),
        )

    def _settings(self) -> PredictorSettings:
        """Every parameter but the model and the topics, checked (NodeParameterError)."""
        param = self._param
        return PredictorSettings(
            mode=param("mode"),
            horizon=param("horizon"),
            rate_hz=param("rate_hz"),
            reset_gap_s=param("reset_gap_s"),
            clamp=param("clamp"),
            min_observed=param("min_observed"),
            start_latent=tuple(self._optional_param("start_latent") or ()),
            generate_steps=param("generate_steps"),
            wait_for_subscribers=param("wait_for_subscribers"),
            input_reliability=param("input_reliability"),
            qos_depth=param("qos_depth"),
            markers_period_s=param("markers_period_s"),
            diagnostics_period_s=param("diagnostics_period_s"),
            frame_id=param("frame_id"),
        )

    def _param(self, name: str) -> Any:
        return self.get_parameter(name).value

    def _optional_param(self, name: str) -> Any:
        # A parameter declared by type only reads as uninitialized until it is given
        # (an empty YAML list does not count), which here means "use the default".
        try:
            return self.get_parameter(name).value
        except ParameterUninitializedException:
            return None

    def _create_publishers(self) -> None:
        param = self._param
        frame_id = self.settings.frame_id
        out_qos = QoSProfile(depth=self.settings.qos_depth)
        self._pub_latent = self._pub_next_latent = None
        if self.dims == 3:
            self._pub_latent = self.create_publisher(PointStamped, param("latent_topic"), out_qos)
            self._pub_next_latent = self.create_publisher(
                PointStamped, param("next_latent_topic"), out_qos
            )
        self._pub_latent_state = self.create_publisher(
            JointState, param("latent_state_topic"), out_qos
        )
        self._pub_next_latent_state = self.create_publisher(
            JointState, param("next_latent_state_topic"), out_qos
        )
        self._pub_command = self.create_publisher(JointState, param("joint_command_topic"), out_qos)
        self._pub_trajectory = self.create_publisher(
            JointTrajectory, param("trajectory_topic"), out_qos
        )
        self._pub_markers = self.create_publisher(MarkerArray, param("markers_topic"), 1)
        self._pub_diagnostics = self.create_publisher(
            DiagnosticArray, param("diagnostics_topic"), 10
        )
        # The messages are built once and refilled for each prediction.
        latent_names = [f"latent_{i}" for i in range(self.dims)]
        self._msg_latent = PointStamped(header=Header(frame_id=frame_id))
        self._msg_next_latent = PointStamped(header=Header(frame_id=frame_id))
        self._msg_latent_state = JointState(header=Header(frame_id=frame_id), name=latent_names)
        self._msg_next_latent_state = JointState(
            header=Header(frame_id=frame_id), name=latent_names
        )
        self._msg_command = JointState(name=self.joint_names)
        self._msg_trajectory = JointTrajectory(
            joint_names=self.joint_names,
            points=[
                JointTrajectoryPoint(time_from_start=_duration_msg((i + 1) * self.core.step_ns))
                for i in range(self.settings.horizon)
            ],
        )

    # -- filter mode ---------------------------------------------------------------------
    def on_joint_state(self, msg: JointState) -> None:
        self._handle(msg)
        # Take what else is queued here rather than through the executor, whose
        # per-message overhead is a fifth of a message's whole cost at high rates;
        # the cap keeps the timers (diagnostics, markers) running under a flood.
        handle = self._subscription.handle
        with handle:
            for _ in range(DRAIN_LIMIT):
                taken = handle.take_message(JointState, False)
                if taken is None:
                    break
                self._handle(taken[0])

    def _handle(self, msg: JointState) -> None:
        now_ns = self.get_clock().now().nanoseconds
        stamp_ns = msg.header.stamp.sec * _NS_PER_S + msg.header.stamp.nanosec
        if stamp_ns == 0:
            # Publishers that leave the stamp unset still get predictions, timed on arrival.
            stamp_ns = now_ns
        # Without a trajectory subscriber only the next pose is worth computing.
        horizon = None if self._pub_trajectory.get_subscription_count() else 1
        result = self.core.process(
            msg.name, msg.position, stamp_ns, received_ns=now_ns, horizon=horizon
        )
        if isinstance(result, Rejection):
            if result.first_of_kind:
                self.get_logger().warning(
                    f"dropped a message ({result.reason.value}): {result.detail}; "
                    "later ones of this kind are only counted in the diagnostics"
                )
            return
        if self.core.new_missing(result.missing):
            self.get_logger().warning(
                f"input lacks model joint(s) {', '.join(result.missing)}: predicting them "
                "from the others"
            )
        self._publish(result)

    def _publish(self, result: Prediction) -> None:
        # Only topics somebody listens to are filled and serialised (publishing costs
        # tens of microseconds a message); the messages are reused, not rebuilt.
        step = result.step
        if self._pub_latent is not None:
            self._publish_point(self._pub_latent, self._msg_latent, result.stamp_ns, step.latent)
            self._publish_point(
                self._pub_next_latent, self._msg_next_latent, result.next_stamp_ns, step.next_latent
            )
        self._publish_state(
            self._pub_latent_state, self._msg_latent_state, result.stamp_ns, step.latent
        )
        self._publish_state(
            self._pub_next_latent_state,
            self._msg_next_latent_state,
            result.next_stamp_ns,
            step.next_latent,
        )
        self._publish_state(
            self._pub_command, self._msg_command, result.next_stamp_ns, result.next_pose
        )
        if self._pub_trajectory.get_subscription_count():
            msg = self._msg_trajectory
            _set_stamp(msg.header, result.stamp_ns)
            for point, pose in zip(msg.points, result.horizon):
                point.positions = _doubles(pose)
            self._pub_trajectory.publish(msg)
        self._last = result

    @staticmethod
    def _publish_state(publisher: Any, msg: JointState, stamp_ns: int, values: np.ndarray) -> None:
        if publisher.get_subscription_count():
            _set_stamp(msg.header, stamp_ns)
            msg.position = _doubles(values)
            publisher.publish(msg)

    @staticmethod
    def _publish_point(publisher: Any, msg: PointStamped, stamp_ns: int, xyz: np.ndarray) -> None:
        if publisher.get_subscription_count():
            _set_stamp(msg.header, stamp_ns)
            msg.point.x, msg.point.y, msg.point.z = (float(v) for v in xyz)
            publisher.publish(msg)

    # -- generate mode -------------------------------------------------------------------
    def _generate_once(self) -> None:
        if self._waiting_for:
            # A bridge or recorder that joins late would miss the start of the motion.
            if self._pub_command.get_subscription_count() < self._waiting_for:
                return
            self._waiting_for = 0
            self.get_logger().info("generating")
        step = self.core.generate_next()
        if step is None:
            return
        latent, pose = step
        stamp_ns = self.get_clock().now().nanoseconds
        if self._pub_latent is not None:
            self._publish_point(self._pub_latent, self._msg_latent, stamp_ns, latent)
        self._publish_state(self._pub_latent_state, self._msg_latent_state, stamp_ns, latent)
        self._publish_state(self._pub_command, self._msg_command, stamp_ns, pose)
        if self.core.generated == self.settings.generate_steps:
            self.get_logger().info(f"generated {self.core.generated} poses")

    # -- periodic ------------------------------------------------------------------------
    def publish_markers(self) -> None:
        stamp = self.get_clock().now().to_msg()
        header = Header(stamp=stamp, frame_id=self.settings.frame_id)

        def points(latent: np.ndarray) -> list[Point]:
            padded = np.zeros((len(latent), 3))
            padded[:, : min(3, self.dims)] = latent[:, :3]
            return [Point(x=float(a), y=float(b), z=float(c)) for a, b, c in padded]

        training = Marker(
            header=header, ns="training", id=0, type=Marker.LINE_STRIP, action=Marker.ADD
        )
        training.scale.x = 0.02
        training.color = ColorRGBA(r=0.5, g=0.2, b=0.8, a=0.8)
        training.pose.orientation.w = 1.0
        training.points = points(self.model.latent_)
        markers = [training]
        current_latent = self.core.latent_
        if current_latent is not None:
            current = Marker(
                header=header, ns="current", id=1, type=Marker.SPHERE, action=Marker.ADD
            )
            current.scale.x = current.scale.y = current.scale.z = 0.15
            current.color = ColorRGBA(r=1.0, g=0.0, b=0.0, a=1.0)
            current.pose.orientation.w = 1.0
            (p,) = points(np.asarray(current_latent)[None, :])
            current.pose.position = p
            markers.append(current)
        if self._last is not None:
            ahead = self.model.rollout(self._last.step.latent, self.core.filter.horizon)
            horizon = Marker(
                header=header, ns="horizon", id=2, type=Marker.LINE_STRIP, action=Marker.ADD
            )
            horizon.scale.x = 0.04
            horizon.color = ColorRGBA(r=0.1, g=0.7, b=0.2, a=1.0)
            horizon.pose.orientation.w = 1.0
            horizon.points = points(ahead)
            markers.append(horizon)
        self._pub_markers.publish(MarkerArray(markers=markers))

    def publish_diagnostics(self) -> None:
        status = self.core.status()
        dropped = int(status["dropped"])
        level = DiagnosticStatus.OK
        message = f"{status['outputs']} predictions"
        if dropped:
            level = DiagnosticStatus.WARN
            message += f", {dropped} inputs dropped"
        if self.settings.mode == "filter" and self.core.inputs == 0:
            message = f"waiting for input on {self._param('joint_states_topic')}"
        values = [
            KeyValue(key=key, value=f"{value:.6g}" if isinstance(value, float) else str(value))
            for key, value in status.items()
        ]
        values.append(KeyValue(key="mode", value=self.settings.mode))
        self._pub_diagnostics.publish(
            DiagnosticArray(
                header=Header(stamp=self.get_clock().now().to_msg()),
                status=[
                    DiagnosticStatus(
                        level=level,
                        name=f"{self.get_fully_qualified_name()}: prediction",
                        message=message,
                        hardware_id="nao",
                        values=values,
                    )
                ],
            )
        )

    def summary(self) -> str:
        s = self.core.status()
        return (
            f"{s['inputs']} inputs, {s['outputs']} predictions, {s['dropped']} dropped; "
            f"compute p50 {s['compute_p50_ms']:.3f} ms, p99 {s['compute_p99_ms']:.3f} ms"
        )


def main(args: Sequence[str] | None = None) -> int:
    return run_node("predictor", PredictorNode, args, EXITS)


if __name__ == "__main__":
    sys.exit(main())
