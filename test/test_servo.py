"""The kinematic servo model against closed-form responses and scipy's LTI simulation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import signal

from nao_gpdm.joints import BODY_JOINT_NAMES, JOINT_LIMITS, UnknownJointError
from nao_gpdm.servo import CommandError, ServoModel, quantise
from nao_gpdm.synth import ENCODER_STEP_RAD

DT = 0.01
TAU = 0.04


def _run(model: ServoModel, seconds: float, dt: float = DT) -> tuple[np.ndarray, np.ndarray]:
    """Times after each step and the true positions there, shape (n, joints)."""
    n = round(seconds / dt)
    states = [model.step(dt) for _ in range(n)]
    return np.array([s.time_s for s in states]), np.array([s.positions for s in states])


def test_defaults_are_the_26_body_joints_at_rest_inside_the_limits() -> None:
    model = ServoModel()
    assert model.joint_names == BODY_JOINT_NAMES
    assert model.encoder_resolution_rad == pytest.approx(2 * math.pi / 4096)
    lower = np.array([JOINT_LIMITS[n].lower for n in BODY_JOINT_NAMES])
    upper = np.array([JOINT_LIMITS[n].upper for n in BODY_JOINT_NAMES])
    np.testing.assert_array_equal(model.positions_, np.clip(0.0, lower, upper))
    # The elbows' rolls cannot be zero: they start at their limit nearest 0.
    assert model.positions_[BODY_JOINT_NAMES.index("LElbowRoll")] == -0.03491
    assert model.positions_[BODY_JOINT_NAMES.index("RElbowRoll")] == 0.03491
    state = model.step(DT)
    np.testing.assert_array_equal(state.velocities, 0.0)


@pytest.mark.parametrize("dt", [0.01, 0.003, 0.012])
def test_small_step_response_is_one_minus_exp(dt: float) -> None:
    # The initial speeds 0.1/tau = 2.5 and 0.2/tau = 5 rad/s stay below the velocity limits
    # (8.27 and 6.40 rad/s).
    model = ServoModel(["HeadYaw", "LKneePitch"], time_constant_s=TAU, encoder_resolution_rad=0)
    model.set_command(["HeadYaw", "LKneePitch"], [0.1, 0.2])
    t, x = _run(model, 0.3, dt)
    np.testing.assert_allclose(x[:, 0], 0.1 * (1 - np.exp(-t / TAU)), rtol=0, atol=1e-12)
    np.testing.assert_allclose(x[:, 1], 0.2 * (1 - np.exp(-t / TAU)), rtol=0, atol=1e-12)
    # The exact discretisation: the same point in time whatever the step length.
    coarse = ServoModel(["HeadYaw"], time_constant_s=TAU, encoder_resolution_rad=0)
    coarse.set_command(["HeadYaw"], [0.1])
    assert coarse.step(0.12).positions[0] == pytest.approx(0.1 * (1 - math.exp(-3.0)), abs=1e-12)


def test_big_step_is_velocity_limited_then_exponential() -> None:
    name = "LHipRoll"  # 4.16174 rad/s
    vmax = JOINT_LIMITS[name].max_velocity
    model = ServoModel([name], time_constant_s=TAU, encoder_resolution_rad=0)
    target = 0.75
    model.set_command([name], [target])
    t, x = _run(model, 0.5, 0.001)
    v = np.diff(np.concatenate([[0.0], x[:, 0]])) / 0.001
    assert v.max() <= vmax + 1e-9
    # Saturated while the lag would ask for more than vmax: (target - x)/tau > vmax.
    saturated = (target - np.concatenate([[0.0], x[:-1, 0]])) * (1 - math.exp(-0.001 / TAU)) > (
        vmax * 0.001
    )
    assert saturated[:50].all()
    np.testing.assert_allclose(v[saturated], vmax, rtol=1e-12)
    # x = vmax t on the ramp (closed form), until (target - x) = vmax tau roughly.
    ramp = t[saturated]
    np.testing.assert_allclose(x[saturated, 0], vmax * ramp, rtol=1e-9)
    t_ramp_end = (target - vmax * TAU) / vmax
    assert ramp[-1] == pytest.approx(t_ramp_end, abs=0.002)
    # Then the free first-order decay from where the ramp ended.
    k0 = int(np.flatnonzero(saturated)[-1])
    tail = t[k0 + 1 :] - t[k0]
    expected = target - (target - x[k0, 0]) * np.exp(-tail / TAU)
    np.testing.assert_allclose(x[k0 + 1 :, 0], expected, atol=1e-12)


def test_positions_never_leave_the_limits_and_commands_are_clipped() -> None:
    model = ServoModel(time_constant_s=0.0, encoder_resolution_rad=0)
    lower, upper = model.lower_.copy(), model.upper_.copy()
    rng = np.random.default_rng(3)
    n = len(BODY_JOINT_NAMES)
    for _ in range(200):
        command = rng.uniform(-4, 4, n)
        command[BODY_JOINT_NAMES.index("RHipYawPitch")] = command[
            BODY_JOINT_NAMES.index("LHipYawPitch")
        ]
        outside = model.set_command(BODY_JOINT_NAMES, command)
        # RHipYawPitch is driven through LHipYawPitch (one motor), so only L is reported.
        expected_outside = {
            name
            for name, c, lo, hi in zip(BODY_JOINT_NAMES, command, lower, upper)
            if not lo <= c <= hi and name != "RHipYawPitch"
        }
        assert set(outside) == expected_outside
        for _ in range(3):
            state = model.step(0.05)
            assert np.all(state.positions >= lower) and np.all(state.positions <= upper)
            assert np.all(state.measured >= lower) and np.all(state.measured <= upper)
            assert np.all(np.abs(state.velocities) <= model.max_velocity_ + 1e-9)
    # A command far beyond the limit ends at the limit exactly.
    model.set_command(["HeadPitch"], [10.0])
    _run(model, 1.0)
    assert model.positions_[BODY_JOINT_NAMES.index("HeadPitch")] == 0.51487


def test_measured_positions_sit_on_the_encoder_grid() -> None:
    model = ServoModel(["HeadYaw", "LElbowRoll"], time_constant_s=0.1)
    assert model.encoder_resolution_rad == ENCODER_STEP_RAD
    model.set_command(["HeadYaw", "LElbowRoll"], [0.5, -1.5446])
    _, true = _run(model, 1.0)
    measured = []
    model.reset().set_command(["HeadYaw", "LElbowRoll"], [0.5, -1.5446])
    for _ in range(100):
        measured.append(model.step(DT).measured)
    measured = np.array(measured)
    steps = measured / ENCODER_STEP_RAD
    np.testing.assert_allclose(steps, np.round(steps), atol=1e-9)
    # Rounding: within half a step of the truth, except where the limit forces the grid
    # point inside (LElbowRoll's limits -1.54462 / -0.03491 are not on the grid).
    assert np.all(np.abs(measured[:, 0] - true[:, 0]) <= ENCODER_STEP_RAD / 2 + 1e-12)
    assert np.all(np.abs(measured[:, 1] - true[:, 1]) < ENCODER_STEP_RAD)
    assert np.all(measured[:, 1] >= -1.54462) and np.all(measured[:, 1] <= -0.03491)
    # The grid step, seen as the distinct levels a slow motion passes through.
    levels = np.unique(np.round(measured[:, 0], 12))
    np.testing.assert_allclose(np.diff(levels).min(), ENCODER_STEP_RAD, rtol=1e-9)
    np.testing.assert_allclose(
        quantise([0.3 * ENCODER_STEP_RAD, 0.7 * ENCODER_STEP_RAD], ENCODER_STEP_RAD, -1, 1),
        [0.0, ENCODER_STEP_RAD],
    )


def test_partial_command_moves_only_the_named_joints() -> None:
    model = ServoModel(encoder_resolution_rad=0)
    before = model.positions_.copy()
    model.set_command(["RShoulderPitch", "HeadYaw"], [-1.0, 0.4])
    _, x = _run(model, 1.0)
    moved = {BODY_JOINT_NAMES.index("RShoulderPitch"), BODY_JOINT_NAMES.index("HeadYaw")}
    for j in range(len(BODY_JOINT_NAMES)):
        if j in moved:
            assert x[-1, j] != before[j]
        else:
            np.testing.assert_array_equal(x[:, j], before[j])
    assert x[-1, BODY_JOINT_NAMES.index("RShoulderPitch")] == pytest.approx(-1.0, abs=1e-6)


@pytest.mark.parametrize(
    ("names", "positions", "kind", "text"),
    [
        (["HeadYaw", "LKneePitch"], [0.1, math.nan], "non_finite", "LKneePitch"),
        (["HeadYaw"], [math.inf], "non_finite", "HeadYaw"),
        (["HeadYaw", "Tail"], [0.1, 0.2], "unknown_joint", "Tail"),
        (["HeadYaw", "LKneePitch"], [0.1], "length", "2 names but 1 positions"),
        ([], [], "empty", "names no joints"),
        (["HeadYaw", "HeadYaw"], [0.1, 0.2], "duplicate", "HeadYaw"),
    ],
)
def test_bad_command_is_rejected_and_the_state_unchanged(
    names: list[str], positions: list[float], kind: str, text: str
) -> None:
    model = ServoModel()
    model.set_command(["HeadYaw"], [0.3])
    model.step(DT)
    positions_before, command_before = model.positions_.copy(), model.command_.copy()
    with pytest.raises(CommandError, match=text) as info:
        model.set_command(names, positions)
    assert info.value.kind == kind
    np.testing.assert_array_equal(model.command_, command_before)
    np.testing.assert_array_equal(model.positions_, positions_before)
    # The rejected command has no effect on what follows either.
    reference = ServoModel()
    reference.set_command(["HeadYaw"], [0.3])
    reference.step(DT)
    np.testing.assert_array_equal(model.step(DT).positions, reference.step(DT).positions)


def test_a_joint_not_simulated_is_unknown() -> None:
    model = ServoModel(["HeadYaw", "HeadPitch"])
    with pytest.raises(CommandError, match="LKneePitch") as info:
        model.set_command(["HeadYaw", "LKneePitch"], [0.1, 0.2])
    assert info.value.joints == ("LKneePitch",)


def test_hip_yaw_pitch_is_one_motor() -> None:
    model = ServoModel(encoder_resolution_rad=0)
    left = BODY_JOINT_NAMES.index("LHipYawPitch")
    right = BODY_JOINT_NAMES.index("RHipYawPitch")
    model.set_command(["RHipYawPitch"], [-0.4])  # either name drives the motor
    _, x = _run(model, 0.5)
    np.testing.assert_array_equal(x[:, left], x[:, right])
    assert x[-1, left] == pytest.approx(-0.4, abs=1e-4)
    model.set_command(["RHipYawPitch", "LHipYawPitch"], [0.5, 0.2])  # conflict: L wins
    _, x = _run(model, 0.5)
    np.testing.assert_array_equal(x[:, left], x[:, right])
    assert x[-1, left] == pytest.approx(0.2, abs=1e-4)
    # The 25 LoLA joints have no RHipYawPitch: a command naming it drives LHipYawPitch.
    lola = ServoModel([n for n in BODY_JOINT_NAMES if n != "RHipYawPitch"])
    lola.set_command(["RHipYawPitch"], [0.3])
    assert lola.command_[lola.joint_names.index("LHipYawPitch")] == 0.3
    with pytest.raises(ValueError, match="one motor"):
        ServoModel(["LHipYawPitch", "RHipYawPitch"], initial_positions=[0.1, 0.2])


def test_trajectory_setpoint_and_response_match_scipy() -> None:
    names = ["HeadYaw", "LKneePitch"]
    model = ServoModel(names, time_constant_s=TAU, encoder_resolution_rad=0)
    times = [0.2, 0.4, 0.5]
    points = [[0.3, 1.0], [-0.2, 0.5], [-0.2, 0.6]]
    start = 0.1
    model.set_trajectory(names, times, points, start_s=start)
    t, x = _run(model, 1.2)
    commands = []
    model.reset().set_trajectory(names, times, points, start_s=start)
    for _ in range(len(t)):
        commands.append(model.step(DT).command)
    commands = np.array(commands)
    # The setpoint held over the step ending at t[k] is the one at its middle.
    knots_t = np.array([0.0, start, *(start + np.array(times)), 10.0])
    knots = np.vstack([[0.0, 0.0], [0.0, 0.0], points, points[-1]])
    for j in range(2):
        expected = np.interp(t - DT / 2, knots_t, knots[:, j])
        np.testing.assert_allclose(commands[:, j], expected, atol=1e-12)
    assert not model.trajectory_active
    # scipy: the continuous lag 1/(tau s + 1) driven by the piecewise-linear setpoint
    # (interp=True is exact for an input linear between grid points; the knots are on it).
    system = signal.lti([1.0], [TAU, 1.0])
    grid = np.concatenate([[0.0], t])
    worst = 0.0
    for j in range(2):
        u = np.interp(grid, knots_t, knots[:, j])
        _, y, _ = signal.lsim(system, u, grid, interp=True)
        worst = max(worst, np.abs(x[:, j] - y[1:]).max())
    # Midpoint sampling lags a ramp by slope * dt^2 / (12 tau) more than the continuous
    # lag (slope <= 5 rad/s here: 1.0e-3 rad); sampling at the step's start would add
    # slope * dt / 2 = 0.025 rad.
    print(f"max |servo - scipy| {worst:.2e} rad")
    assert worst < 2 * 5.0 * DT**2 / (12 * TAU)
    # Each point is reached at its time within the lag: error <= slope * tau (+ one step).
    slopes = np.abs(np.diff(knots, axis=0) / np.diff(knots_t)[:, None])
    for i, (ti, point) in enumerate(zip(times[:2], points[:2])):
        k = int(np.argmin(np.abs(t - (start + ti))))
        assert np.all(np.abs(x[k] - point) <= slopes[i + 1] * (TAU + DT) + 1e-9)
    np.testing.assert_allclose(x[-1], points[-1], atol=1e-6)


def test_trajectory_started_in_the_past_is_joined_where_it_is_now() -> None:
    model = ServoModel(["HeadYaw"], time_constant_s=0.0, encoder_resolution_rad=0)
    model.step(0.5)
    model.set_trajectory(["HeadYaw"], [1.0], [[1.0]], start_s=0.0)
    # Half way from 0 to 1 at t = 0.5: the setpoint is 0.5 at once.
    assert model.command_[0] == pytest.approx(0.5)
    # tau = 0: the position is the setpoint at the step's middle, t = 0.55.
    assert model.step(0.1).positions[0] == pytest.approx(0.55)


def test_command_cancels_trajectory_and_bad_trajectories_are_rejected() -> None:
    model = ServoModel(["HeadYaw", "HeadPitch"], encoder_resolution_rad=0)
    model.set_trajectory(["HeadYaw"], [1.0], [[1.0]])
    _run(model, 0.5)
    model.set_command(["HeadPitch"], [0.2])
    assert not model.trajectory_active
    held = model.command_[0]
    assert held == pytest.approx(0.5, abs=0.011)
    _run(model, 1.0)
    assert model.command_[0] == held  # the trajectory's joint keeps where it was
    before = model.command_.copy()
    bad = [
        (["HeadYaw"], [0.2, 0.1], [[0.1], [0.2]], "strictly"),
        (["HeadYaw"], [-0.1], [[0.1]], ">= 0"),
        (["HeadYaw"], [], np.zeros((0, 1)), "no points"),
        (["HeadYaw"], [0.1, 0.2], [[0.1]], "shape"),
        (["HeadYaw", "HeadPitch"], [0.1, 0.2], [[0.1, 0.2], [0.1]], "one position per joint"),
        (["HeadYaw"], [0.1], [[math.nan]], "non-finite"),
        (["Nose"], [0.1], [[0.1]], "Nose"),
    ]
    for names, times, points, text in bad:
        with pytest.raises(CommandError, match=text):
            model.set_trajectory(names, times, points)
        np.testing.assert_array_equal(model.command_, before)
        assert not model.trajectory_active


@pytest.mark.parametrize(
    ("kwargs", "text"),
    [
        ({"joint_names": ["HeadYaw", "Tail"]}, "Tail"),
        ({"joint_names": []}, "empty"),
        ({"joint_names": ["HeadYaw", "HeadYaw"]}, "duplicates"),
        ({"time_constant_s": -0.1}, "time_constant_s"),
        ({"time_constant_s": math.nan}, "time_constant_s"),
        ({"encoder_resolution_rad": -1.0}, "encoder_resolution_rad"),
        ({"joint_names": ["HeadYaw"], "initial_positions": [3.0]}, "outside the joint limits"),
        ({"joint_names": ["HeadYaw"], "initial_positions": [0.0, 0.0]}, "one value per joint"),
        ({"joint_names": ["HeadYaw"], "initial_positions": [math.nan]}, "not finite"),
    ],
)
def test_bad_parameters_are_refused(kwargs: dict, text: str) -> None:
    with pytest.raises(ValueError, match=text):
        ServoModel(**kwargs)
    if "Tail" in text:
        with pytest.raises(UnknownJointError):
            ServoModel(**kwargs)


def test_step_refuses_bad_dt_and_initial_pose_is_used() -> None:
    model = ServoModel(["HeadYaw", "HeadPitch"], initial_positions=[0.2, -0.3])
    np.testing.assert_array_equal(model.positions_, [0.2, -0.3])
    np.testing.assert_array_equal(model.command_, [0.2, -0.3])
    for dt in (0.0, -0.01, math.nan):
        with pytest.raises(ValueError, match="dt"):
            model.step(dt)
    np.testing.assert_array_equal(model.step(DT).positions, [0.2, -0.3])


def test_read_noise_gives_the_gaussian_count_probabilities_and_leaves_the_motion_alone() -> None:
    # A joint held still at 0.3 counts above a grid point: each reading is that count
    # plus gaussian noise, rounded; P(count k) = Phi((k + 1/2 - x0) / s) - Phi((k - 1/2 - x0) / s).
    sigma_counts, offset = 0.5, 0.3
    start = (1000 + offset) * ENCODER_STEP_RAD  # HeadYaw, well inside its limits
    names = ["HeadYaw", "LKneePitch"]
    noisy = ServoModel(
        names,
        initial_positions=[start, 0.5],
        sensor_noise_rad=sigma_counts * ENCODER_STEP_RAD,
        noise_seed=11,
    )
    clean = ServoModel(names, initial_positions=[start, 0.5])
    noisy.set_command(["LKneePitch"], [0.9])
    clean.set_command(["LKneePitch"], [0.9])
    n = 20000
    readings = np.empty((n, 2))
    for k in range(n):
        state = noisy.step(DT)
        reference = clean.step(DT)
        readings[k] = state.measured
        # The noise is in the reading only: the joints move exactly as without it.
        np.testing.assert_array_equal(state.positions, reference.positions)
    counts = np.round(readings[:, 0] / ENCODER_STEP_RAD) - 1000
    phi = [
        0.5 * math.erfc(-z / math.sqrt(2)) for z in (np.arange(-3, 5) - 0.5 - offset) / sigma_counts
    ]
    expected = np.diff(phi)  # counts -3 .. 3
    observed = np.array([np.mean(counts == k) for k in range(-3, 4)])
    # Binomial standard error at n = 20000 is below 0.0036; 4 of them.
    np.testing.assert_allclose(observed, expected, atol=0.015)
    assert observed[3] + observed[4] > 0.6  # mostly its own count and the one above
    # Readings stay on the grid and move with the joint that moves.
    steps = readings / ENCODER_STEP_RAD
    np.testing.assert_allclose(steps, np.round(steps), atol=1e-9)
    assert abs(readings[-1, 1] - 0.9) < 4 * ENCODER_STEP_RAD


def test_read_noise_is_seeded_restarts_on_reset_and_mirrors_the_hip_motor() -> None:
    def readings(model: ServoModel, n: int = 50) -> np.ndarray:
        return np.array([model.step(DT).measured for _ in range(n)])

    options = {"sensor_noise_rad": 0.001, "encoder_resolution_rad": 0}
    first = ServoModel(noise_seed=3, **options)
    again = ServoModel(noise_seed=3, **options)
    other = ServoModel(noise_seed=4, **options)
    a = readings(first)
    np.testing.assert_array_equal(a, readings(again))
    assert not np.array_equal(a, readings(other))
    np.testing.assert_array_equal(a, readings(first.reset()))
    left = BODY_JOINT_NAMES.index("LHipYawPitch")
    right = BODY_JOINT_NAMES.index("RHipYawPitch")
    np.testing.assert_array_equal(a[:, left], a[:, right])
    assert np.std(a - first.positions_) == pytest.approx(0.001, rel=0.1)
    # Without noise (the default) a still joint reads the same count at every step.
    still = readings(ServoModel(["HeadYaw"], initial_positions=[0.1]))
    assert np.unique(still).size == 1


@pytest.mark.parametrize(
    ("options", "text"),
    [
        ({"sensor_noise_rad": -0.001}, "sensor_noise_rad must be >= 0"),
        ({"sensor_noise_rad": math.nan}, "sensor_noise_rad must be >= 0"),
        ({"noise_seed": -1}, "noise_seed must be an integer >= 0"),
        ({"noise_seed": 1.5}, "noise_seed must be an integer >= 0"),
        ({"noise_seed": True}, "noise_seed must be an integer >= 0"),
    ],
)
def test_bad_noise_options_are_refused_by_name(options: dict, text: str) -> None:
    with pytest.raises(ValueError, match=text):
        ServoModel(**options)
