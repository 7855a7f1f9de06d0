# The trainer node's parameters with their defaults (nodes/trainer.py documents each).
# Use: trainer --ros-args --params-file config/trainer.yaml [-p name:=value ...]
# Relative paths are taken from the directory the trainer runs in (here: the repository).
trainer:
  ros__parameters:
    # Bag directories (or .mcap files); a directory that is not a bag stands for the
    # bags inside it. One training sequence per bag.
    bags:
      - bags/walk_forward
    output: models/walk_forward.npz
    topic: /joint_states
    # Resampling rate (Hz) = the model's time step; the predictor reads it from the model.
    # 0.0: the rate the first bag was recorded at.
    rate_hz: 0.0
    # Frames start_frame .. start_frame + n_frames of each bag are fitted (the paper:
    # the first 500); the rest is held out and scored in the report.
    start_frame: 0
    n_frames: 500
    # pca | autoencoder | linear | polynomial | tanh | rbf | rbf_ht_a | rbf_ht_b
    # (pca: the product's, Wang's initialisation; rbf_ht_a: the paper's kernel PCA)
    reduction: pca
    # Its parameters as name=value, e.g. ['sigma=3.5', 'xi2=10.0']; none: RBF-HT set A.
    # Merged into the product's standardize=0.01 (a 0.01 rad floor on each joint's
    # scale); 'standardize=true' is the paper's plain z-score.
    reduction_params: []
    n_components: 3
    # true: B-GPDM, false: GPDM.
    balanced: true
    # 2: x_t = f(x_t-1, x_t-2) (the product's, it carries velocity); 1: the paper's.
    dynamics_order: 2
    # free (the paper's) | fixed | anneal: the dynamics kernel's hyper-parameters held
    # for the first half of the fit, then free.
    dynamics_schedule: anneal
    # Least observation noise (std, rad) assumed on any joint (the product's default,
    # see the README); 0.0: none (the paper's).
    joint_noise_floor: 0.01
    # Algorithm 3's I (outer iterations) and L (optimiser steps per iteration).
    n_outer: 50
    n_inner: 10
    optimizer: L-BFGS-B
    seed: 0
    # More fits from the initial latent perturbed (seeded by seed), the lowest objective
    # kept; 0: one fit (the paper configuration uses 2).
    n_restarts: 0
    # exact (METHOD.md section 3) | sparse: both GPs through inducing_points inducing
    # inputs, O(N M^2) per evaluation instead of O(N^3), for long recordings.
    approximation: exact
    inducing_points: 100
    # stacked: the published predictions mix the GPDM's with the last pose's, constant
    # velocity's and the ridge AR's, per horizon, weights fitted by five blocked folds
    # of cross-validation (five more fits); none: the GPDM's alone (the paper's).
    correction: stacked
    # true: where the fit's mean rollout (what generate mode publishes) does not keep the
    # training cycle, refit with more dynamics noise and keep the first refit that does.
    cycle_check: true
    # true: refuse a bag with more than 1 % bad messages (NaN, malformed, outlier
    # stamps, ...); false: drop them and train on the good ones around them.
    strict: false
    # Wait for this many /diagnostics subscribers (at most the timeout, s) before starting.
    wait_for_subscribers: 0
    wait_for_subscribers_timeout: 5.0
    # The modelled joints (METHOD.md section 1: 25 DOF minus the hands, RHipYawPitch
    # folded into LHipYawPitch); [all]: every joint of the first bag.
    joint_names:
      - HeadYaw
      - HeadPitch
      - LShoulderPitch
      - LShoulderRoll
      - LElbowYaw
      - LElbowRoll
      - LWristYaw
      - LHipYawPitch
      - LHipRoll
      - LHipPitch
      - LKneePitch
      - LAnklePitch
      - LAnkleRoll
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
