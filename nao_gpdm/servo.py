"""A kinematic stand-in for the NAO's position-controlled joints (ROS-free).

Each joint follows its commanded setpoint ``u`` through a first-order lag with
time constant ``tau``, limited by the joint's velocity and position limits
(:func:`nao_gpdm.joints.limits_arrays`, the nao_joints.csv values). One step of
length ``dt``, in this order:

1. ``x += (1 - exp(-dt / tau)) * (u - x)``: the exact discretisation of
   ``tau dx/dt = u - x`` for a setpoint held over the step (zero-order hold), so
   the response does not depend on the step length (``tau = 0``: ``x = u``); a
   trajectory's setpoint is taken at the middle of the step;
2. ``|dx| <= max_velocity * dt``: the motor cannot move faster;
3. ``lower <= x <= upper``.

The measured angle is ``x`` plus the read noise (gaussian, standard deviation
``sensor_noise_rad``, drawn afresh for every joint at every step from a generator
seeded with ``noise_seed``; default 0, no noise) rounded to the encoder grid
(:data:`nao_gpdm.synth.ENCODER_STEP_RAD`, 12-bit magnetic rotary encoders,
``2 pi / 4096`` rad; also applied to the hand ratio, as the synthesiser does),
kept on-grid inside the limits; RHipYawPitch reads what LHipYawPitch reads (one
motor, one encoder). Without noise a joint that holds still reads one count
forever; a physical NAO's still joints jitter by one or two counts (METHOD.md §6),
which :data:`nao_gpdm.synth.SENSOR_NOISE_RAD` (half a count) reproduces.

Why ``tau = 0.04`` s by default (a modelling choice, not a measurement): the
NAO's drivers command and read the joints every 10-12 ms (DCM / LoLA cycle), so
a lag shorter than one cycle could not be seen, and a position servo takes a
few cycles to follow a step. At 40 ms (four cycles) a 1 Hz gait (the synthetic
walk's period) is followed with ``atan(2 pi f tau)`` = 14 degrees of phase lag
and 97 % of the amplitude: the loop is visibly non-ideal without drowning the
motion. Set ``time_constant_s`` when a robot's own step response is known.

Commands. :meth:`ServoModel.set_command` sets the setpoint of the joints it
names (others keep theirs); :meth:`ServoModel.set_trajectory` makes the
setpoints follow a JointTrajectory (linear interpolation in time between
points, as joint_trajectory_controller does with positions only). The latest
command wins: a new command or trajectory replaces the active trajectory.
Names the model does not simulate are an error (:class:`CommandError` lists
them) and nothing of that command is applied: a typo must not move half the
robot. Non-finite positions, mismatched lengths, duplicate names, an empty
command and bad trajectory times are errors too, and leave the state as it was.
Setpoints outside the position limits are clipped (the joint cannot get there
anyway) and reported by name.

LHipYawPitch and RHipYawPitch are one motor (the NAO URDF's mimic plugin makes
RHipYawPitch follow LHipYawPitch with multiplier 1, offset 0). When both are
simulated, RHipYawPitch is a copy of LHipYawPitch; a command naming only one
of them drives that motor, and when a command names both, LHipYawPitch wins.
When only one is simulated, a command for the other drives it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from nao_gpdm.joints import BODY_JOINT_NAMES, HIP_YAW_PITCH_NAMES, limits_arrays
from nao_gpdm.synth import ENCODER_STEP_RAD, SENSOR_NOISE_RAD

DEFAULT_TIME_CONSTANT_S = 0.04

__all__ = [
    "DEFAULT_TIME_CONSTANT_S",
    "ENCODER_STEP_RAD",
    "SENSOR_NOISE_RAD",
    "CommandError",
    "ServoModel",
    "ServoState",
    "quantise",
]


class CommandError(ValueError):
    """A command the servo refuses; ``kind`` says which rule it broke.

    Kinds: ``length`` (names and positions differ in length), ``empty``,
    ``duplicate``, ``unknown_joint`` (``joints`` lists them), ``non_finite``
    (``joints`` lists them), ``trajectory`` (bad times or point shapes).
    """

    def __init__(self, kind: str, message: str, joints: Sequence[str] = ()) -> None:
        super().__init__(message)
        self.kind = kind
        self.joints: tuple[str, ...] = tuple(joints)


@dataclass(frozen=True)
class ServoState:
    """The joints after a step (arrays in ``ServoModel.joint_names`` order).

    ``measured`` is what the encoders report; ``positions`` the true angles;
    ``velocities`` the mean true velocity over the last step (not quantised);
    ``command`` the setpoints the step moved toward.
    """

    time_s: float
    positions: np.ndarray
    measured: np.ndarray
    velocities: np.ndarray
    command: np.ndarray


def quantise(
    positions: ArrayLike, resolution: float, lower: ArrayLike, upper: ArrayLike
) -> np.ndarray:
    """``positions`` rounded to multiples of ``resolution``, the grid point kept in limits.

    ``resolution == 0`` returns the positions unchanged (an ideal encoder).
    """
    values = np.asarray(positions, dtype=np.float64)
    if resolution == 0:
        return values.copy()
    steps = np.round(values / resolution)
    # The nearest grid point may lie just outside a limit that is not on the grid.
    steps = np.clip(
        steps, np.ceil(np.asarray(lower) / resolution), np.floor(np.asarray(upper) / resolution)
    )
    return steps * resolution


@dataclass(frozen=True)
class _Trajectory:
    index: np.ndarray  # (k,) joint indices driven
    times: np.ndarray  # (p,) absolute model times, strictly increasing
    points: np.ndarray  # (p, k) setpoints at those times

    def setpoint(self, t: float) -> np.ndarray:
        """Linear interpolation; before the first time the first point, after the last the last."""
        if t <= self.times[0]:
            return self.points[0]
        if t >= self.times[-1]:
            return self.points[-1]
        i = int(np.searchsorted(self.times, t, side="right")) - 1
        w = (t - self.times[i]) / (self.times[i + 1] - self.times[i])
        return (1.0 - w) * self.points[i] + w * self.points[i + 1]


class ServoModel:
    """First-order-lag joint servos with the NAO's velocity and position limits.

    Parameters
    ----------
    joint_names : simulated joints (NAO names); default the 26 body joints the
        NAO drivers publish.
    time_constant_s : first-order lag ``tau`` (>= 0; 0 follows the setpoint at
        once, velocity limits still apply).
    encoder_resolution_rad : encoder grid (> 0), or 0 for exact readings.
    initial_positions : start pose in ``joint_names`` order, inside the limits;
        default zeros clamped into the limits (the elbows' rolls cannot be 0).
    sensor_noise_rad : standard deviation of the encoders' read noise before
        rounding (>= 0; 0: none; :data:`SENSOR_NOISE_RAD` is NAO-like).
    noise_seed : seed of the read noise (:meth:`reset` restarts it), an integer >= 0.

    State (after construction, see :meth:`reset`): ``time_s_``, ``positions_``
    (true angles), ``measured_`` (the last reading), ``command_`` (current
    setpoints), ``velocities_``.

    Raises:
        ValueError: a parameter out of range (the message names it).
    """

    def __init__(
        self,
        joint_names: Sequence[str] = BODY_JOINT_NAMES,
        time_constant_s: float = DEFAULT_TIME_CONSTANT_S,
        encoder_resolution_rad: float = ENCODER_STEP_RAD,
        initial_positions: ArrayLike | None = None,
        sensor_noise_rad: float = 0.0,
        noise_seed: int = 0,
    ) -> None:
        self.joint_names = tuple(str(name) for name in joint_names)
        self.time_constant_s = float(time_constant_s)
        self.encoder_resolution_rad = float(encoder_resolution_rad)
        self.initial_positions = initial_positions
        self.sensor_noise_rad = float(sensor_noise_rad)
        self.noise_seed = noise_seed
        if not self.joint_names:
            raise ValueError("joint_names is empty: name at least one joint to simulate")
        if len(set(self.joint_names)) != len(self.joint_names):
            raise ValueError(f"joint_names has duplicates: {self.joint_names}")
        # Raises UnknownJointError (a ValueError) naming the joints that are not NAO's.
        self.lower_, self.upper_, self.max_velocity_ = limits_arrays(self.joint_names)
        if not (math.isfinite(self.time_constant_s) and self.time_constant_s >= 0):
            raise ValueError(f"time_constant_s must be >= 0 s, got {time_constant_s!r}")
        if not (math.isfinite(self.encoder_resolution_rad) and self.encoder_resolution_rad >= 0):
            raise ValueError(
                f"encoder_resolution_rad must be > 0 (or 0 for exact readings), "
                f"got {encoder_resolution_rad!r}"
            )
        if not (math.isfinite(self.sensor_noise_rad) and self.sensor_noise_rad >= 0):
            raise ValueError(
                f"sensor_noise_rad must be >= 0 rad (0: no noise), got {sensor_noise_rad!r}"
            )
        if isinstance(noise_seed, bool) or not isinstance(noise_seed, int) or noise_seed < 0:
            raise ValueError(f"noise_seed must be an integer >= 0, got {noise_seed!r}")
        self._index = {name: i for i, name in enumerate(self.joint_names)}
        left, right = HIP_YAW_PITCH_NAMES
        # (motor, mirror) when both hip joints are simulated: the mirror copies the motor.
        self._hip_pair: tuple[int, int] | None = None
        if left in self._index and right in self._index:
            self._hip_pair = (self._index[left], self._index[right])
        self._initial = self._initial_pose(initial_positions)
        self.reset()

    # -- state ---------------------------------------------------------------------------

    def _initial_pose(self, initial_positions: ArrayLike | None) -> np.ndarray:
        if initial_positions is None:
            return np.clip(np.zeros(len(self.joint_names)), self.lower_, self.upper_)
        pose = np.asarray(initial_positions, dtype=np.float64)
        if pose.shape != (len(self.joint_names),):
            raise ValueError(
                f"initial_positions has shape {pose.shape}; give one value per joint "
                f"({len(self.joint_names)}: {', '.join(self.joint_names)})"
            )
        bad = [n for n, v in zip(self.joint_names, pose) if not math.isfinite(v)]
        if bad:
            raise ValueError(f"initial_positions is not finite for {', '.join(bad)}")
        outside = [
            f"{n}={v:.5g} not in [{lo:.5g}, {hi:.5g}]"
            for n, v, lo, hi in zip(self.joint_names, pose, self.lower_, self.upper_)
            if not lo <= v <= hi
        ]
        if outside:
            raise ValueError(f"initial_positions outside the joint limits: {'; '.join(outside)}")
        if self._hip_pair is not None and pose[self._hip_pair[0]] != pose[self._hip_pair[1]]:
            raise ValueError(
                "initial_positions: LHipYawPitch and RHipYawPitch are one motor, "
                f"give them the same value (got {pose[self._hip_pair[0]]} and "
                f"{pose[self._hip_pair[1]]})"
            )
        return pose.copy()

    def reset(self) -> ServoModel:
        """Back to the initial pose at rest, time 0, no trajectory."""
        self.time_s_ = 0.0
        self.positions_ = self._initial.copy()
        self.command_ = self._initial.copy()
        self.velocities_ = np.zeros(len(self.joint_names))
        self._trajectory: _Trajectory | None = None
        self._noise = np.random.default_rng(self.noise_seed)
        self.measured_ = self._read()
        return self

    def _read(self) -> np.ndarray:
        """One reading of the encoders: true angles plus read noise, on the grid, in limits."""
        values = self.positions_
        if self.sensor_noise_rad > 0:
            values = values + self._noise.normal(0.0, self.sensor_noise_rad, values.shape)
        reading = quantise(values, self.encoder_resolution_rad, self.lower_, self.upper_)
        self._mirror_hips(reading)
        return reading

    @property
    def measured_positions(self) -> np.ndarray:
        """The angles as the encoders reported them at the last step (or the reset)."""
        return self.measured_.copy()

    @property
    def trajectory_active(self) -> bool:
        """Whether a trajectory still drives setpoints (until its last point's time)."""
        return self._trajectory is not None

    def state(self) -> ServoState:
        return ServoState(
            self.time_s_,
            self.positions_.copy(),
            self.measured_positions,
            self.velocities_.copy(),
            self.command_.copy(),
        )

    # -- commands ------------------------------------------------------------------------

    def _resolve(self, names: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
        """Model indices of ``names`` and which entries to use (False: overridden hip).

        Raises CommandError for empty, duplicate or unknown names.
        """
        names = [str(name) for name in names]
        if not names:
            raise CommandError("empty", "the command names no joints; name the joints to move")
        if len(set(names)) != len(names):
            duplicates = sorted({n for n in names if names.count(n) > 1})
            raise CommandError(
                "duplicate",
                f"the command names joint(s) more than once: {', '.join(duplicates)}",
                duplicates,
            )
        left, right = HIP_YAW_PITCH_NAMES
        partner = {left: right, right: left}
        index = np.empty(len(names), dtype=np.intp)
        use = np.ones(len(names), dtype=bool)
        unknown = []
        for k, name in enumerate(names):
            if name in partner:
                # One motor: drive it through whichever hip joint is simulated (L first).
                motor = left if left in self._index else right
                if motor in self._index:
                    index[k] = self._index[motor]
                    use[k] = name == left or left not in names
                    continue
            if name in self._index:
                index[k] = self._index[name]
            else:
                unknown.append(name)
        if unknown:
            raise CommandError(
                "unknown_joint",
                f"the command names joint(s) this sim does not simulate: {', '.join(unknown)} "
                f"(simulated: {', '.join(self.joint_names)})",
                unknown,
            )
        return index, use

    def _clip(self, index: np.ndarray, values: np.ndarray) -> tuple[np.ndarray, tuple[str, ...]]:
        clipped = np.clip(values, self.lower_[index], self.upper_[index])
        outside = tuple(
            self.joint_names[i] for i in np.unique(index[np.any(clipped != values, axis=0)])
        )
        return clipped, outside

    def _mirror_hips(self, array: np.ndarray) -> None:
        if self._hip_pair is not None:
            array[self._hip_pair[1]] = array[self._hip_pair[0]]

    def set_command(self, names: Sequence[str], positions: ArrayLike) -> tuple[str, ...]:
        """Set the setpoints of the joints ``names`` (the others keep theirs).

        Cancels an active trajectory (its joints keep the setpoint reached).
        Returns the names whose setpoints were outside the position limits and
        were clipped. Raises :class:`CommandError` (state unchanged) for a bad
        command; see the module docstring.
        """
        values = np.asarray(positions, dtype=np.float64)
        if values.ndim != 1 or values.shape[0] != len(names):
            raise CommandError(
                "length",
                f"the command has {len(names)} names but {values.size} positions; "
                "give one position per name",
            )
        index, use = self._resolve(names)
        bad = [str(n) for n, v in zip(names, values) if not math.isfinite(v)]
        if bad:
            raise CommandError(
                "non_finite",
                f"the command has non-finite positions (NaN or inf) for {', '.join(bad)}; "
                "nothing of it was applied",
                bad,
            )
        index, values = index[use], values[use]
        clipped, outside = self._clip(index, values[np.newaxis])
        self._trajectory = None
        self.command_[index] = clipped[0]
        self._mirror_hips(self.command_)
        return outside

    def set_trajectory(
        self,
        names: Sequence[str],
        times_from_start_s: ArrayLike,
        positions: ArrayLike,
        start_s: float | None = None,
    ) -> tuple[str, ...]:
        """Follow a JointTrajectory: ``positions[i]`` is the setpoint at ``start + times[i]``.

        ``start_s`` is model time (default now, :attr:`time_s_`); it may lie in
        the past (a late message: the trajectory is joined where it is now) or
        the future (setpoints hold until then). From the start the setpoint
        moves linearly from where it was to the first point, then from point to
        point; after the last point it holds. ``times_from_start_s`` must be
        >= 0 and strictly increasing. Replaces an active trajectory; joints not
        named keep their setpoints. Returns the joints whose points were clipped
        into the limits; raises :class:`CommandError` (state unchanged).
        """
        try:
            times = np.asarray(times_from_start_s, dtype=np.float64)
            points = np.asarray(positions, dtype=np.float64)
        except ValueError:  # ragged points: numpy cannot make an array of them
            raise CommandError(
                "trajectory",
                f"the trajectory's points must each have one position per joint name "
                f"({len(names)})",
            ) from None
        if times.ndim != 1 or times.size == 0:
            raise CommandError("trajectory", "the trajectory has no points; give at least one")
        if points.ndim != 2 or points.shape != (times.size, len(names)):
            raise CommandError(
                "trajectory",
                f"the trajectory has {times.size} point(s) and {len(names)} joint name(s) "
                f"but positions of shape {points.shape}; every point needs one position "
                "per joint name",
            )
        index, use = self._resolve(names)
        if not np.all(np.isfinite(times)) or times[0] < 0 or np.any(np.diff(times) <= 0):
            raise CommandError(
                "trajectory",
                f"the trajectory's time_from_start values must be finite, >= 0 and strictly "
                f"increasing, got {np.array2string(times, precision=4)}",
            )
        bad = [str(n) for n, ok in zip(names, np.all(np.isfinite(points), axis=0)) if not ok]
        if bad:
            raise CommandError(
                "non_finite",
                f"the trajectory has non-finite positions (NaN or inf) for {', '.join(bad)}; "
                "nothing of it was applied",
                bad,
            )
        start = self.time_s_ if start_s is None else float(start_s)
        if not math.isfinite(start):
            raise CommandError("trajectory", f"the trajectory start time is {start_s!r}")
        index, points = index[use], points[:, use]
        points, outside = self._clip(index, points)
        # The segment before the first point starts from the setpoint held now.
        anchor = self.command_[index]
        if times[0] > 0:
            times = np.concatenate([[0.0], times])
            points = np.vstack([anchor, points])
        self._trajectory = _Trajectory(index, start + times, points)
        if start <= self.time_s_:
            self._follow_trajectory(self.time_s_)
        return outside

    def _follow_trajectory(self, t: float) -> None:
        """Set the trajectory's joints' setpoints to its value at model time ``t``."""
        trajectory = self._trajectory
        if trajectory is None or t < trajectory.times[0]:
            return
        self.command_[trajectory.index] = trajectory.setpoint(t)
        self._mirror_hips(self.command_)
        if t >= trajectory.times[-1]:
            self._trajectory = None

    # -- time ----------------------------------------------------------------------------

    def step(self, dt: float) -> ServoState:
        """Advance ``dt`` seconds toward the setpoints; the state afterwards.

        The setpoint is held over the step. A trajectory's is sampled at the
        middle of the step: then following a ramp of slope ``a`` lags it by
        ``a tau + a dt^2 / (12 tau)``, within O(dt^2) of the continuous lag's
        ``a tau``, where sampling at the start would add ``a dt / 2``.
        """
        dt = float(dt)
        if not (math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be a finite number of seconds > 0, got {dt!r}")
        self._follow_trajectory(self.time_s_ + dt / 2)
        tau = self.time_constant_s
        # 1 - exp(-dt/tau), accurate for small dt / tau.
        gain = 1.0 if tau == 0 else -math.expm1(-dt / tau)
        delta = gain * (self.command_ - self.positions_)
        limit = self.max_velocity_ * dt
        delta = np.clip(delta, -limit, limit)
        new = np.clip(self.positions_ + delta, self.lower_, self.upper_)
        self._mirror_hips(new)
        self.velocities_ = (new - self.positions_) / dt
        self.positions_ = new
        self.measured_ = self._read()
        self.time_s_ += dt
        return self.state()

    def __repr__(self) -> str:
        return (
            f"ServoModel({len(self.joint_names)} joints, time_constant_s={self.time_constant_s}, "
            f"encoder_resolution_rad={self.encoder_resolution_rad:.6g}, "
            f"sensor_noise_rad={self.sensor_noise_rad:.6g})"
        )
