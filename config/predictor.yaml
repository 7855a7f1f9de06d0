# The predictor node's parameters with their defaults (nodes/predictor.py documents each).
# Use: predictor --ros-args --params-file config/predictor.yaml -p model:=walk.npz
# (or: nao-gpdm predict walk.npz --params-file config/predictor.yaml).
# `model` has no sensible default: it is left empty here and must be given on the
# command line as -p model:=... AFTER --params-file (the later one wins); left
# empty, the node exits 64 (bad parameter).
predictor:
  ros__parameters:
    model: ""
    # filter: predict from each JointState on joint_states_topic;
    # generate: publish the model's own rollout at its rate, no input needed.
    mode: filter
    # Poses predicted ahead (trajectory points).
    horizon: 10
    # Model step rate in Hz; 0.0 uses the rate recorded in the model file.
    rate_hz: 0.0
    # A stamp gap longer than this (s) restarts the filter without a prior.
    reset_gap_s: 0.5
    # Clip outputs to the NAO joint limits (needs NAO joint names in the model).
    clamp: true
    # Fewest finite model joints an input needs; 0: half the model's joints.
    min_observed: 0
    joint_states_topic: /joint_states
    # "~" is the node's namespace: /predictor/... by default.
    latent_topic: ~/latent
    next_latent_topic: ~/next_latent
    latent_state_topic: ~/latent_state
    next_latent_state_topic: ~/next_latent_state
    joint_command_topic: ~/next_joint_command
    trajectory_topic: ~/trajectory
    markers_topic: ~/markers
    diagnostics_topic: /diagnostics
    frame_id: nao_gpdm_latent
    # Periods in s (write floats: 1.0, not 1); 0.0 turns the output off.
    markers_period_s: 1.0
    diagnostics_period_s: 1.0
    # Input subscription: reliable | best_effort.
    input_reliability: reliable
    # History depth of the input subscription and the outputs.
    qos_depth: 1000
    # Generate mode's start latent, one value per latent dimension (write floats);
    # left unset here: the first training latent. Give it as -p start_latent:=[0.1,0.2,0.3].
    # start_latent: [0.0, 0.0, 0.0]
    # Generate mode: poses to publish; 0 publishes forever.
    generate_steps: 0
    # generate mode: start once the joint commands have this many subscribers (0: at once)
    wait_for_subscribers: 0
