"""Train a model from bags, publishing the progress on ``/diagnostics``; then exit.

Run as ``trainer --ros-args -p bags:="['bags/walk_forward']" -p output:=walk.npz`` or
``trainer --ros-args --params-file config/trainer.yaml`` (``nao-gpdm train`` does the
same without ROS). A job, not a server: it loads, fits, writes the model file and
``<stem>_report/`` beside it (see :mod:`nao_gpdm.training`), and ends. Parameters
(the fields of :class:`nao_gpdm.training.TrainingConfig`, plus where to read and write):

- ``bags`` (string array, required): bag directories or ``.mcap`` files; a directory
  that is not a bag stands for the bags directly inside it. One training sequence per bag.
- ``output`` (string, required): the model file to write (``.npz``).
- ``topic`` (string, default ``/joint_states``): the sensor_msgs/JointState topic.
- ``joint_names`` (string array, default the 23 joints of METHOD.md §1): the modelled
  joints; ``['all']`` (or ``[]``): every joint of the first bag. Joints that do not move in the
  training frames are left out (logged, and listed in the model's metadata).
- ``rate_hz`` (double, default 0.0): messages are resampled to this rate; it is
  the model's time step, recorded for the predictor; 0: the rate the first bag was
  recorded at.
- ``start_frame`` (int, default 0) and ``n_frames`` (int, default 500, as in the
  paper): the frames of each bag that are fitted; the rest is held out and scored.
- ``reduction`` (string, default ``rbf_ht_a``): the latent initialisation, one of
  ``pca autoencoder linear polynomial tanh rbf rbf_ht_a rbf_ht_b``.
- ``reduction_params`` (string array of ``name=value``, default none): its
  parameters, e.g. ``['sigma=3.5', 'xi2=10.0']``; values are YAML scalars.
- ``n_components`` (int, default 3): the latent dimension.
- ``balanced`` (bool, default true): B-GPDM; false: GPDM.
- ``dynamics_order`` (int, default 1): latent dynamics from the last latent point (1,
  the paper's) or the last two (2, second-order).
- ``dynamics_schedule`` (string, default the trainer's, ``TrainingConfig``): ``free``
  (the paper's), ``fixed`` or ``anneal`` (the dynamics kernel's hyper-parameters held for
  the first half of the fit, then free; see ``nao_gpdm.gpdm.GPDM``).
- ``joint_noise_floor`` (double, default 0.01): the least observation noise (std, rad)
  the model assumes on any joint (caps W); 0 for none (the paper's model; see
  ``nao_gpdm.training.TrainingConfig`` for what it measured).
- ``n_outer`` (int, default 50) and ``n_inner`` (int, default 10): Algorithm 3's I and L.
- ``optimizer`` (string, default ``L-BFGS-B``; or ``L-BFGS-B-bounded`` (the noise
  variances as bounded logarithms, the paper configuration's), ``CG``, ``BFGS``).
- ``seed`` (int, default 0): seeds the reduction where it is random, and the restarts.
- ``n_restarts`` (int, default 0): more fits from the initial latent perturbed, the
  lowest objective kept (``nao_gpdm.gpdm.GPDM``; the paper configuration uses 2).
- ``approximation`` (string, default ``exact``): ``exact`` GPs (METHOD.md §3) or
  ``sparse``, both GPs through ``inducing_points`` inducing inputs (O(N M^2), for long
  recordings; ``nao_gpdm.sparse``).
- ``inducing_points`` (int, default 100): M, with ``approximation: sparse``.
- ``cycle_check`` (bool, default true): where the fit's mean rollout (what generate mode
  publishes) does not keep the training cycle, refit with more dynamics noise and keep
  the first refit whose rollout does (``nao_gpdm.training.train``).
- ``strict`` (bool, default false): refuse a bag with more than 1 % bad messages
  (NaN/inf or out-of-range positions, malformed, duplicate or outlier stamps) instead
  of dropping them and training on the good ones around them
  (:mod:`nao_gpdm.datasets`).
- ``wait_for_subscribers`` (int, default 0) and ``wait_for_subscribers_timeout``
  (s, default 5.0): before starting, wait for this many ``/diagnostics``
  subscribers (so a monitor started with it sees every status); on timeout a
  warning is logged and training starts anyway.

Progress: after each outer iteration a diagnostic_msgs/DiagnosticArray on
``/diagnostics`` with one status named ``trainer: <output>``, level OK, message
``iteration k/I`` and values ``iteration``, ``n_iterations``, ``objective``,
``elapsed_s``, ``eta_s``, ``evaluations`` (also logged). The last status says
``done: wrote <output>`` (values ``model``, ``report``, ``objective``, ``frames``,
``joints``, ``fit_time_s``, ``elapsed_s`` and, with held-out frames,
``onestep_rmse``), or, level ERROR, what went wrong.

Exit codes: 0 when the model and report are written; 64 (EX_USAGE) for a bad
parameter; 65 (EX_DATAERR) for data that cannot be trained on (no such topic, too
few frames, a joint missing, with ``strict`` a recording with too many bad messages,
a fit that fails); 66
(EX_NOINPUT) for a bag that does not exist or cannot be read; 73 (EX_CANTCREAT)
when the output cannot be written; 130 after SIGINT or SIGTERM, with nothing written.
"""

from __future__ import annotations

import logging
import sys
import time
from collections.abc import Sequence
from typing import Any

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.duration import Duration
from rclpy.exceptions import NameValidationException, ParameterException
from rclpy.node import Node
from rclpy.parameter import Parameter

from nao_gpdm.datasets import BagNotFoundError, NotABagError, load_training_data
from nao_gpdm.joints import DEFAULT_JOINT_NAMES
from nao_gpdm.nodes._main import (
    EXIT_CANTCREAT,
    EXIT_DATAERR,
    EXIT_INTERRUPTED,
    EXIT_NOINPUT,
    EXIT_USAGE,
    ExitOn,
    Phase,
    run_node,
)
from nao_gpdm.reporting import format_duration
from nao_gpdm.ros_params import NodeParameterError
from nao_gpdm.training import (
    PRODUCT_JOINT_NOISE_FLOOR,
    TrainingConfig,
    TrainingConfigError,
    TrainingProgress,
    parse_reduction_params,
    train,
    with_product_floors,
)
from nao_gpdm.training_report import TrainingReport, write_training_report

# A ValueError while the parameters are read is a bad parameter; once training, bad data.
EXITS = (
    ExitOn(
        (TrainingConfigError, NodeParameterError, ParameterException, NameValidationException),
        EXIT_USAGE,
        "bad parameter",
    ),
    ExitOn((BagNotFoundError, NotABagError), EXIT_NOINPUT, "cannot read the input"),
    ExitOn((ValueError,), EXIT_USAGE, "bad parameter", Phase.STARTING),
    ExitOn((ValueError,), EXIT_DATAERR, "cannot train", Phase.RUNNING),
    ExitOn((OSError,), EXIT_CANTCREAT, "cannot write the model"),
)

DIAGNOSTICS_TOPIC = "/diagnostics"
_ACK_TIMEOUT = Duration(seconds=5)
_POLL_S = 0.05


class TrainerNode(Node):
    """Declares the parameters, checks them into a :class:`TrainingConfig`; :meth:`run` trains."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("trainer", **kwargs)
        d = ParameterDescriptor
        declare = self.declare_parameter
        declare("bags", Parameter.Type.STRING_ARRAY, d(description="bags or directories of bags"))
        declare("output", "", d(description="model file to write (.npz)"))
        declare("topic", "/joint_states", d(description="sensor_msgs/JointState topic"))
        declare(
            "joint_names",
            list(DEFAULT_JOINT_NAMES),
            d(description="modelled joints; ['all']: every joint of the first bag"),
        )
        declare(
            "rate_hz",
            TrainingConfig.rate_hz,
            d(description="resampling rate = model step (Hz); 0: the first bag's own"),
        )
        declare("start_frame", 0, d(description="first frame of each bag fitted"))
        declare("n_frames", 500, d(description="frames of each bag fitted; the rest is held out"))
        declare("reduction", TrainingConfig.reduction, d(description="latent initialisation"))
        declare(
            "reduction_params",
            Parameter.Type.STRING_ARRAY,
            d(description="reduction/kernel parameters as name=value"),
        )
        declare("n_components", 3, d(description="latent dimension"))
        declare("balanced", True, d(description="B-GPDM (true) or GPDM (false)"))
        declare(
            "dynamics_order",
            TrainingConfig.dynamics_order,
            d(description="1: x_t = f(x_t-1); 2: f(x_t-1, x_t-2)"),
        )
        declare(
            "dynamics_schedule",
            TrainingConfig.dynamics_schedule,
            d(description="free | fixed | anneal: how the dynamics hyper-parameters are fitted"),
        )
        declare(
            "joint_noise_floor",
            PRODUCT_JOINT_NOISE_FLOOR or 0.0,
            d(description="least joint noise std (rad); 0: none"),
        )
        declare("n_outer", 50, d(description="outer iterations I"))
        declare("n_inner", 10, d(description="optimiser steps per outer iteration L"))
        declare("optimizer", "L-BFGS-B", d(description="L-BFGS-B | L-BFGS-B-bounded | CG | BFGS"))
        declare("seed", 0, d(description="seed of random reductions and of the restarts"))
        declare(
            "n_restarts",
            TrainingConfig.n_restarts,
            d(description="more fits from the perturbed initial latent; the lowest L is kept"),
        )
        declare(
            "approximation",
            TrainingConfig.approximation,
            d(description="exact | sparse: both GPs through inducing_points inducing inputs"),
        )
        declare(
            "inducing_points",
            TrainingConfig.inducing_points,
            d(description="inducing inputs of each GP (approximation: sparse)"),
        )
        declare(
            "correction",
            TrainingConfig.correction,
            d(description="stacked | none: the stacked joint-space correction of the predictions"),
        )
        declare(
            "cycle_check",
            TrainingConfig.cycle_check,
            d(description="refit a model whose mean rollout does not keep the training cycle"),
        )
        declare("strict", False, d(description="refuse bags with > 1% bad messages"))
        declare("wait_for_subscribers", 0, d(description="/diagnostics subscribers to wait for"))
        declare("wait_for_subscribers_timeout", 5.0, d(description="s to wait for them"))

        def value(name: str) -> Any:
            return self.get_parameter(name).value

        def string_array(name: str) -> list[str]:
            try:
                items = self.get_parameter(name).value
            except ParameterException:  # declared without a default, and `[]` or not given
                return []
            return [str(item).strip() for item in items or [] if str(item).strip()]

        self.bags = string_array("bags")
        if not self.bags:
            raise NodeParameterError(
                "bags", "is empty: name at least one bag (or directory of bags)"
            )
        self.output = str(value("output")).strip()
        if not self.output:
            raise NodeParameterError("output", "is empty: name the model file to write (.npz)")
        if not self.output.endswith(".npz"):
            raise NodeParameterError(
                "output", f"must name a model file ending in .npz, got {self.output!r}"
            )
        joint_names = string_array("joint_names")
        self.wait_for_subscribers = int(value("wait_for_subscribers"))
        self.wait_timeout = float(value("wait_for_subscribers_timeout"))
        if self.wait_for_subscribers < 0:
            raise NodeParameterError(
                "wait_for_subscribers", f"must be >= 0, got {self.wait_for_subscribers}"
            )
        if not self.wait_timeout >= 0:
            raise NodeParameterError(
                "wait_for_subscribers_timeout", f"must be >= 0, got {self.wait_timeout}"
            )
        self.config = TrainingConfig(
            topic=value("topic"),
            joint_names=() if joint_names == ["all"] else tuple(joint_names),
            rate_hz=value("rate_hz"),
            start_frame=value("start_frame"),
            n_frames=value("n_frames"),
            reduction=value("reduction"),
            n_components=value("n_components"),
            balanced=value("balanced"),
            dynamics_order=value("dynamics_order"),
            dynamics_schedule=value("dynamics_schedule"),
            **with_product_floors(
                parse_reduction_params(string_array("reduction_params")),
                value("joint_noise_floor"),
                value("reduction"),
            ),
            n_outer=value("n_outer"),
            n_inner=value("n_inner"),
            optimizer=value("optimizer"),
            seed=value("seed"),
            n_restarts=value("n_restarts"),
            approximation=value("approximation"),
            inducing_points=value("inducing_points"),
            correction=value("correction"),
            cycle_check=value("cycle_check"),
        )
        self.strict = value("strict")
        if not isinstance(self.strict, bool):
            raise NodeParameterError("strict", f"must be true or false, got {self.strict!r}")
        self.status_name = f"trainer: {self.output}"
        self.diagnostics = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, 10)
        self._start = time.monotonic()

    # -- status -------------------------------------------------------------------------------
    def publish_status(self, level: bytes, message: str, values: dict[str, Any]) -> None:
        status = DiagnosticStatus(
            level=level,
            name=self.status_name,
            message=message,
            hardware_id="",
            values=[KeyValue(key=k, value=str(v)) for k, v in values.items()],
        )
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        self.diagnostics.publish(array)

    def on_progress(self, step: TrainingProgress) -> None:
        self.get_logger().info(str(step))
        where = "" if step.stage == "fit" else f"{step.stage}, "
        self.publish_status(
            DiagnosticStatus.OK,
            f"{where}iteration {step.iteration}/{step.n_iterations}",
            {
                "stage": step.stage,
                "iteration": step.iteration,
                "n_iterations": step.n_iterations,
                "objective": repr(float(step.objective)),
                "elapsed_s": f"{step.elapsed_s:.3f}",
                "eta_s": f"{step.eta_s:.3f}",
                "evaluations": step.evaluations,
            },
        )

    def flush(self) -> None:
        """Give reliable subscribers the statuses before the process ends."""
        if self.context.ok():
            self.diagnostics.wait_for_all_acked(_ACK_TIMEOUT)

    def finish(self, code: int, failure: str) -> tuple[int, str]:
        """On the way out: a failure is the last status (level ERROR), and every status
        reaches the reliable subscribers; the exit code stays, no summary line."""
        try:
            if failure:
                self.publish_status(DiagnosticStatus.ERROR, failure, {"exit_code": code})
            self.flush()
        except KeyboardInterrupt:
            pass
        except Exception as exc:  # noqa: BLE001 - best effort on the way out
            rclpy.logging.get_logger("trainer").error(f"could not publish the last status: {exc}")
        return code, ""

    # -- the job ------------------------------------------------------------------------------
    def _wait_for_subscribers(self) -> None:
        if self.wait_for_subscribers <= 0:
            return
        deadline = time.monotonic() + self.wait_timeout
        while self.diagnostics.get_subscription_count() < self.wait_for_subscribers:
            if time.monotonic() >= deadline:
                self.get_logger().warning(
                    f"{self.diagnostics.get_subscription_count()} of "
                    f"{self.wait_for_subscribers} {DIAGNOSTICS_TOPIC} subscribers after "
                    f"{self.wait_timeout:g} s; training anyway"
                )
                return
            time.sleep(_POLL_S)

    def run(self) -> TrainingReport:
        config = self.config
        self._wait_for_subscribers()
        self.publish_status(
            DiagnosticStatus.OK, f"loading {len(self.bags)} input(s)", {"bags": self.bags}
        )
        data = load_training_data(self.bags, config, strict=self.strict)
        self.get_logger().info(
            f"training a {config.n_components}-D {'B-GPDM' if config.balanced else 'GPDM'} "
            f"({config.reduction}, I={config.n_outer}, L={config.n_inner}) on "
            f"{len(data.sequences)} sequence(s), {data.n_frames} frames x "
            f"{len(data.joint_names)} joints at {data.rate_hz:g} Hz"
            + (
                f"; left out (not moving): {', '.join(data.dropped_joints)}"
                if data.dropped_joints
                else ""
            )
        )
        model = train(data, config, progress=self.on_progress)
        self.publish_status(DiagnosticStatus.OK, "scoring and writing the report", {})
        report = write_training_report(model, data, self.output)
        values: dict[str, Any] = {
            "model": report.model_path,
            "report": report.report_dir,
            "objective": repr(float(model.objective_history_[-1])),
            "frames": data.n_frames,
            "joints": len(data.joint_names),
            "fit_time_s": f"{model.fit_time_s_:.3f}",
            "elapsed_s": f"{time.monotonic() - self._start:.3f}",
        }
        prediction = report.metrics.get("prediction")
        if prediction is not None:
            values["onestep_rmse"] = prediction["onestep_rmse"]
        self.publish_status(DiagnosticStatus.OK, f"done: wrote {self.output}", values)
        self.get_logger().info(
            f"wrote {report.model_path} and {report.report_dir}/ in "
            f"{format_duration(time.monotonic() - self._start)}"
        )
        return report


def main(args: Sequence[str] | None = None) -> int:
    logging.basicConfig(level=logging.INFO, format="[%(levelname)s] [%(name)s]: %(message)s")
    # The node logs each iteration itself.
    logging.getLogger("nao_gpdm.gpdm").setLevel(logging.WARNING)
    # The fit runs beside the spinning node; SIGINT/SIGTERM stop it at once, not after
    # its current outer iteration.
    return run_node(
        "trainer",
        TrainerNode,
        args,
        EXITS,
        job=TrainerNode.run,
        finish=TrainerNode.finish,
        interrupted=(EXIT_INTERRUPTED, "interrupted: no model written"),
        interrupt_job=True,
    )


if __name__ == "__main__":
    sys.exit(main())
