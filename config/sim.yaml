# The sim node's parameters with their defaults (nodes/sim.py documents each).
# Use: sim --ros-args --params-file config/sim.yaml
# To close the loop with the predictor, set command_topic to
# /predictor/next_joint_command (or trajectory_topic to /predictor/trajectory).
sim:
  ros__parameters:
    rate_hz: 100.0
    joint_states_topic: /joint_states
    command_topic: /joint_commands
    trajectory_topic: /joint_trajectory
    # First-order servo lag (s); 0 follows commands at once.
    time_constant_s: 0.04
    # 2 pi / 4096: the NAO's 12-bit magnetic rotary encoders; 0 publishes exact angles.
    encoder_resolution_rad: 0.0015339807878856412
    # Encoder read noise (rad, standard deviation) before rounding to the grid; 0: none.
    # 0.000767 (half a count, nao_gpdm.synth.SENSOR_NOISE_RAD) makes still joints jitter
    # by one or two counts as a NAO's do.
    sensor_noise_rad: 0.0
    noise_seed: 0
    # Start pose, one value per joint name (write floats: 0.0, not 0);
    # [] leaves it unset: zeros clamped into the joint limits.
    initial_positions: []
    joint_names:
      - HeadYaw
      - HeadPitch
      - LShoulderPitch
      - LShoulderRoll
      - LElbowYaw
      - LElbowRoll
      - LWristYaw
      - LHand
      - LHipYawPitch
      - LHipRoll
      - LHipPitch
      - LKneePitch
      - LAnklePitch
      - LAnkleRoll
      - RHipYawPitch
      - RHipRoll
      - RHipPitch
      - RKneePitch
      - RAnklePitch
      - RAnkleRoll
      - RShoulderPitch
      - RShoulderRoll
      - RElbowYaw
      - RElbowRoll
      - RWristYaw
      - RHand
