"""Record the kinematic sim following a motion, through the recorder over DDS.

    python bags/record_sim.py                       # remake the shipped sim bags (bags/sim_*)
    python bags/record_sim.py --synth hand_wave --seconds 12 --out /tmp/wave
    python bags/record_sim.py --webots ../shared/data/webots_nao/Forwards50.motion --out /tmp/fw

Three node processes, on loopback and their own ``ROS_DOMAIN_ID`` (``--domain-id``,
default :data:`DEFAULT_DOMAIN_ID`): the ``sim`` (:mod:`nao_gpdm.servo`: first-order
lag, the NAO's velocity and position limits, read noise, 12-bit encoder grid,
``/joint_states`` at 100 Hz), the ``recorder`` (``/joint_states`` and the commands
on ``/joint_commands``) and the ``player``, which replays a command bag written
here: one sensor_msgs/JointState per command frame, naming only the commanded
joints, at the motion's own rate. The other joints hold the start pose, so they
show nothing but the encoders' jitter.

- ``--synth MOTION``: the synthesiser's true angles (:func:`nao_gpdm.synth.true_angles`,
  before its own sensor model) of every joint but the motion's held ones
  (:data:`nao_gpdm.synth.HELD_JOINTS`), commanded at :data:`SYNTH_COMMAND_RATE_HZ`
  (a NAOqi-like command rate: the sim's lag smooths the steps between commands).
- ``--webots FILE``: a Webots ``.motion`` file's keyframes (the joints it names),
  commanded at their native 25 Hz, played ``--loops`` times in a row as Webots'
  demo controller loops its walk; the jump from the last keyframe back to the first
  is the sim's to smooth (velocity limits and lag).

The start pose is the first command for the commanded joints and
:data:`nao_gpdm.synth.STANCE` for the others. The player starts when both the
recorder and the sim subscribe to the commands, and the sim starts last, so the
commands begin as the sim comes up: the recording opens within a fraction of a
second of the first command (:func:`lead_in_s` measures it from the bag); after
the last command the sim holds the last pose for :data:`DEFAULT_TAIL_S`.

The shipped sim bags (:data:`SHIPPED`) are the synthetic walk and wave, seed 0,
:data:`SHIPPED_SECONDS` s. They are not byte-for-byte reproducible (the recorder
stamps receive times, the sim steps by the time elapsed on a shared machine);
remaking them gives statistically the same recordings, not the same bytes. The
Webots recordings are not shipped (the project ships only data it generates):
``benchmarks/_sim_cases.py`` makes them in a cache directory.

Why a script here rather than a ``nao-gpdm`` subcommand: like ``remake.py`` it
makes the project's stand-in data, for the tests and benchmarks, by starting three
nodes at once; a user with a robot records it with ``nao-gpdm record``.
"""

from __future__ import annotations

import argparse
import math
import shutil
import sys
import tempfile
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))  # run from a checkout, installed or not

from nao_gpdm.joints import BODY_JOINT_NAMES, HIP_YAW_PITCH_NAMES, limits_arrays  # noqa: E402
from nao_gpdm.launch import node_command, node_process, ros_args  # noqa: E402
from nao_gpdm.motion import Motion  # noqa: E402
from nao_gpdm.synth import HELD_JOINTS, SENSOR_NOISE_RAD, STANCE, true_angles  # noqa: E402

#: The ROS domain this script uses unless told (``--domain-id``).
DEFAULT_DOMAIN_ID = 94
STATES_TOPIC = "/joint_states"
COMMANDS_TOPIC = "/joint_commands"
#: The sim's stepping and publishing rate (the NAO's DCM cycle).
SIM_RATE_HZ = 100.0
#: How often the synthetic motions are commanded (Hz).
SYNTH_COMMAND_RATE_HZ = 50.0
#: The Webots motions' keyframe rate (Hz).
WEBOTS_RATE_HZ = 25.0
#: Shipped sim bags: bag name -> (synthetic motion, seed).
SHIPPED: Mapping[str, tuple[str, int]] = {
    "sim_walk_forward": ("walk_forward", 0),
    "sim_hand_wave": ("hand_wave", 0),
}
SHIPPED_SECONDS = 12.0
#: How long the sim holds the last pose before the recording stops (s).
DEFAULT_TAIL_S = 0.5
# Node start-up on a loaded 2-core machine takes a few seconds (rclpy import, discovery).
_START_TIMEOUT_S = 60.0


class RecordingStalledError(RuntimeError):
    """The recording has a gap (the sim or the recorder did not run for over 0.1 s)."""


@dataclass(frozen=True)
class SimPlan:
    """What to command: ``commands`` (the commanded joints at the command rate; its
    ``source`` says what they are) and the start pose of all 26 joints (body order)."""

    commands: Motion
    start_pose: np.ndarray

    @property
    def held_joints(self) -> tuple[str, ...]:
        """The joints no command names (the hip pair counts as one motor)."""
        named = set(self.commands.joint_names)
        if named & set(HIP_YAW_PITCH_NAMES):
            named |= set(HIP_YAW_PITCH_NAMES)
        return tuple(n for n in BODY_JOINT_NAMES if n not in named)


def _start_pose(commands: Motion) -> np.ndarray:
    """STANCE, with the commanded joints at their first command; inside the limits."""
    pose = np.array([STANCE[name] for name in BODY_JOINT_NAMES])
    for j, name in enumerate(commands.joint_names):
        pose[BODY_JOINT_NAMES.index(name)] = commands.positions[0, j]
    lower, upper, _ = limits_arrays(BODY_JOINT_NAMES)
    pose = np.clip(pose, lower, upper)
    left, right = (BODY_JOINT_NAMES.index(n) for n in HIP_YAW_PITCH_NAMES)
    pose[right] = pose[left]  # one motor
    return pose


def synth_plan(
    motion: str, seconds: float, seed: int = 0, rate_hz: float = SYNTH_COMMAND_RATE_HZ
) -> SimPlan:
    """Command the synthetic ``motion``'s true angles, its held joints left alone.

    Raises:
        ValueError: an unknown motion, or ``seconds`` / ``rate_hz`` not positive.
    """
    if not (math.isfinite(seconds) and seconds > 0):
        raise ValueError(f"seconds must be > 0, got {seconds!r}")
    angles = true_angles(motion, n_frames=int(round(seconds * rate_hz)), rate_hz=rate_hz, seed=seed)
    held = set(HELD_JOINTS[motion]) | {"RHipYawPitch"}  # the sim mirrors the hip motor
    names = tuple(n for n in angles.joint_names if n not in held)
    commands = Motion(names, angles.select(names), angles.times, source=angles.source)
    return SimPlan(commands, _start_pose(commands))


def webots_plan(path: str | Path, loops: int = 3) -> SimPlan:
    """Command a Webots ``.motion`` file's keyframes at 25 Hz, ``loops`` times in a row.

    Raises:
        ValueError: ``loops`` < 1, or the file is not a Webots motion (WebotsFormatError).
        TrainingInputError: the file does not exist (BagNotFoundError).
    """
    from nao_gpdm.datasets import load_motion

    if isinstance(loops, bool) or int(loops) != loops or loops < 1:
        raise ValueError(f"loops must be an integer >= 1, got {loops!r}")
    once = load_motion(path, rate_hz=WEBOTS_RATE_HZ)
    positions = np.tile(once.positions, (int(loops), 1))
    times = np.arange(len(positions)) / WEBOTS_RATE_HZ
    source = f"webots:{Path(path).name}:loops={int(loops)}"
    commands = Motion(once.joint_names, positions, times, source=source)
    return SimPlan(commands, _start_pose(commands))


def _write_commands(plan: SimPlan, path: Path) -> Path:
    from nao_gpdm.bag.convert import write_motion_bag

    return write_motion_bag(plan.commands, path, topic=COMMANDS_TOPIC)


def record(
    plan: SimPlan,
    out: str | Path,
    *,
    domain_id: int = DEFAULT_DOMAIN_ID,
    sensor_noise_rad: float = SENSOR_NOISE_RAD,
    noise_seed: int = 0,
    tail_s: float = DEFAULT_TAIL_S,
    attempts: int = 3,
) -> Path:
    """Record the sim following ``plan`` into the new bag ``out``; returns ``out``.

    A recording with a gap (:class:`RecordingStalledError`: a node starved on a loaded
    machine) is removed and made again, up to ``attempts`` times in all.

    Raises:
        FileExistsError: ``out`` exists.
        RecordingStalledError: every attempt had a gap.
        RuntimeError: a node failed (its output is in the message), or the recording
            is not what was asked for (see :func:`check_recording`).
    """
    out = Path(out)
    if out.exists():
        raise FileExistsError(f"{out} exists; choose another directory or remove it")
    for attempt in range(1, attempts + 1):
        try:
            return _record_once(plan, out, domain_id, sensor_noise_rad, noise_seed, tail_s)
        except RecordingStalledError as exc:
            if attempt == attempts:
                raise
            print(f"{exc}; attempt {attempt + 1} of {attempts}", file=sys.stderr)
            shutil.rmtree(out)
    raise AssertionError("unreachable")


def _record_once(
    plan: SimPlan,
    out: Path,
    domain_id: int,
    sensor_noise_rad: float,
    noise_seed: int,
    tail_s: float,
) -> Path:
    with tempfile.TemporaryDirectory(prefix="record_sim_") as scratch:
        commands = _write_commands(plan, Path(scratch) / "commands")
        sim_argv = node_command("sim") + ros_args(
            rate_hz=SIM_RATE_HZ,
            command_topic=COMMANDS_TOPIC,
            trajectory_topic="",
            initial_positions=[float(v) for v in plan.start_pose],
            sensor_noise_rad=float(sensor_noise_rad),
            noise_seed=int(noise_seed),
        )
        recorder_argv = node_command("recorder") + ros_args(
            output=str(out), topics=[STATES_TOPIC, COMMANDS_TOPIC]
        )
        # The player waits for the sim's and the recorder's subscriptions to the commands.
        player_argv = node_command("player") + ros_args(
            bags=[str(commands)],
            wait_for_subscribers=2,
            wait_for_subscribers_timeout=_START_TIMEOUT_S,
        )
        # Started in this order, the commands begin when the sim comes up, with the
        # recorder already listening to them (the player waits for both subscriptions),
        # so the recording holds no long stretch of the start pose before the motion.
        with node_process(player_argv, domain_id, "player") as player:
            with node_process(recorder_argv, domain_id, "recorder") as recorder:
                recorder.wait_for_line(f"subscribed to {COMMANDS_TOPIC}", _START_TIMEOUT_S)
                with node_process(sim_argv, domain_id, "sim") as sim:
                    player.wait_for_line("playing", timeout=_START_TIMEOUT_S)
                    # The player's own exit takes seconds (acks, shutdown): stop the
                    # recording by the clock, a tail after the last command.
                    time.sleep(plan.commands.duration + tail_s)
                    if recorder.stop() != 0:
                        raise RuntimeError(f"the recorder failed:\n{recorder.output}")
                    if sim.stop() != 0:
                        raise RuntimeError(f"the sim failed:\n{sim.output}")
            if player.wait(_START_TIMEOUT_S) != 0:
                raise RuntimeError(f"the player failed:\n{player.output}")
    check_recording(out, plan, sensor_noise_rad)
    return out


def check_recording(bag: str | Path, plan: SimPlan, sensor_noise_rad: float) -> Motion:
    """The recording's first gap-free segment at 100 Hz, checked against ``plan``.

    Raises:
        RecordingStalledError: the segment is shorter than 90 % of the commands.
        RuntimeError: noise was asked for and the held joints read one count
            throughout (a sim node without the ``sensor_noise_rad`` parameter).
    """
    from nao_gpdm.datasets import load_motion

    motion = load_motion(bag, topic=STATES_TOPIC, rate_hz=SIM_RATE_HZ)
    if motion.duration < 0.9 * plan.commands.duration:
        raise RecordingStalledError(
            f"{bag}: the first gap-free segment lasts {motion.duration:.2f} s of "
            f"{plan.commands.duration:.2f} s commanded: the sim or the recorder stalled "
            "(a loaded machine? do not run the nodes under nice)"
        )
    held = plan.held_joints
    if sensor_noise_rad > 0 and held and np.all(np.ptp(motion.select(held), axis=0) == 0):
        raise RuntimeError(
            f"{bag}: the held joints ({', '.join(held)}) read one count throughout: the sim "
            "node ignored sensor_noise_rad (it needs the sensor_noise_rad and noise_seed "
            "parameters)"
        )
    return motion


def lead_in_s(bag: str | Path) -> float:
    """Seconds from the first recorded joint state to the first recorded command
    (negative: the motion had begun when the states' recording started)."""
    from nao_gpdm.bag.dataset import read_stamped

    first = {
        topic: read_stamped(bag, topic, "sensor_msgs/msg/JointState")[0].log_time_ns
        for topic in (STATES_TOPIC, COMMANDS_TOPIC)
    }
    return (first[COMMANDS_TOPIC] - first[STATES_TOPIC]) / 1e9


def _replace(target: Path, force: bool) -> None:
    if not target.exists():
        return
    if not force:
        raise FileExistsError(f"{target} exists; pass --force to replace it")
    if not (target / "metadata.yaml").is_file():
        raise FileExistsError(f"{target} is not a bag; not removing it")
    shutil.rmtree(target)


def remake_shipped(out_dir: Path, *, domain_id: int, force: bool = False) -> list[Path]:
    """Record every :data:`SHIPPED` sim bag into ``out_dir``."""
    made = []
    for name, (motion, seed) in SHIPPED.items():
        target = out_dir / name
        _replace(target, force)
        record(synth_plan(motion, SHIPPED_SECONDS, seed), target, domain_id=domain_id)
        print(describe(target))
        made.append(target)
    return made


def describe(bag: Path) -> str:
    """One line: what the bag holds at 100 Hz."""
    from nao_gpdm.datasets import load_motion

    motion = load_motion(bag, topic=STATES_TOPIC, rate_hz=SIM_RATE_HZ)
    return (
        f"wrote {bag}: {motion.n_frames} frames at {SIM_RATE_HZ:g} Hz "
        f"({motion.duration:.2f} s, {len(motion.joint_names)} joints) on {STATES_TOPIC}, "
        f"the first command {lead_in_s(bag):.3f} s after the first state"
    )


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    source = parser.add_mutually_exclusive_group()
    source.add_argument("--synth", metavar="MOTION", help="a synthetic motion")
    source.add_argument("--webots", type=Path, metavar="FILE", help="a Webots .motion file")
    parser.add_argument("--out", type=Path, help="the new bag (with --synth / --webots)")
    parser.add_argument("--out-dir", type=Path, default=HERE, help="for the shipped bags")
    parser.add_argument("--force", action="store_true", help="replace the shipped sim bags")
    parser.add_argument("--seconds", type=float, default=SHIPPED_SECONDS, help="--synth length")
    parser.add_argument("--seed", type=int, default=0, help="--synth seed and the noise seed")
    parser.add_argument("--loops", type=int, default=3, help="--webots repetitions")
    parser.add_argument("--noise", type=float, default=SENSOR_NOISE_RAD, help="read noise (rad)")
    parser.add_argument("--domain-id", type=int, default=DEFAULT_DOMAIN_ID, help="ROS domain")
    args = parser.parse_args(argv)
    if args.synth is None and args.webots is None:
        remake_shipped(args.out_dir, domain_id=args.domain_id, force=args.force)
        return 0
    if args.out is None:
        parser.error("--synth and --webots need --out")
    if args.synth is not None:
        plan = synth_plan(args.synth, args.seconds, args.seed)
    else:
        plan = webots_plan(args.webots, args.loops)
    record(
        plan, args.out, domain_id=args.domain_id, sensor_noise_rad=args.noise, noise_seed=args.seed
    )
    print(describe(args.out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
