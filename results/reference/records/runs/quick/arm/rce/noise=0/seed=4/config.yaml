model:
  name: rce
  params:
    u_perturb_std: 0.01
    middle_weight_start: 1.0
    middle_weight_end: 1.0
    middle_weight_epochs: 0
env:
  name: arm
  n_z: 8
  n_train: 15000
  n_test: 1000
  T: 100
  mpc_horizon: 20
  net:
    kind: conv
    encoder_hidden:
    - 500
    decoder_hidden:
    - 500
    conv_channels:
    - 16
    - 16
    - 16
    - 10
    conv_strides:
    - 1
    - 2
    - 2
    - 2
    conv_kernel: 5
    decoder_channels:
    - 16
    - 16
    - 16
    decoder_reshape_channels: 10
  transition:
    l1: 400
    l2: 10
    l3: 400
    l5: 40
    l6: 40
  physics:
    link_lengths:
    - 0.35
    - 0.3
    - 0.25
    link_masses:
    - 1.0
    - 0.7
    - 0.4
    link_radius: 0.035
    effector_radius: 0.06
    joint_range: 2.5
    damping: 0.5
    timestep: 0.01
    action_limit: 1.0
    action_repeat: 5
    state_box:
    - - -2.4
      - 2.4
    - - -2.4
      - 2.4
    - - -2.4
      - 2.4
    - - -2.0
      - 2.0
    - - -2.0
      - 2.0
    - - -2.0
      - 2.0
    task_box:
    - - -2.0
      - 2.0
    - - -2.0
      - 2.0
    - - -2.0
      - 2.0
    min_start_goal_distance: 0.3
    goal_radius: 0.08
    goal_kappa: 0.0
    noise_unit:
    - 0.005
    - 0.005
    - 0.005
    - 0.02
    - 0.02
    - 0.02
    cost_q:
    - 1.0
    - 1.0
    - 1.0
    - 0.01
    - 0.01
    - 0.01
    cost_r: 0.1
    view_half: 1.0
    episode_steps: 100
    image_size: 64
  blur:
    sigma: 0.0
    fraction: 0.3
  eigenmap_epochs: 0
  eigenmap_graph: overlap
  eigenmap_neighbours: 15
  rollout_steps: 1
  rollout_weight: 1.0
  rollout_targets: fixed
  model_params: {}
profile:
  name: quick
  epochs: 10
  batch_size: 32
  lr: 0.001
  weight_decay: 0.0
  warmup_epochs: 0
  prior_kl: 0.0
  width_scale: 1.0
  n_train: null
  n_test: null
  T: null
  mpc_horizon: null
  ilqr_iters: 5
  seeds: 5
plan:
  episodes: 1
  latent_cost: normalised
  latent_q: 1.0
  latent_r: 0.01
  final_weight: 1.0
  jacobian: model
  initial_guesses: 1
train:
  parallel_seeds: 1
  last_seed: null
experiment:
  name: table4
  table: 4
  title: RCE and E2C Comparison -- Robot Arm
  models: rce,e2c
  references: oracle,random
  noise: 0,1
  paper:
  - model: rce
    noise: 0
    recon:
    - 60.5
    - 27.1
    pred:
    - 69.9
    - 32.2
    plan:
    - 81.3
    - 35.5
    success: 90
  - model: e2c
    noise: 0
    recon:
    - 71.3
    - 19.5
    pred:
    - 83.4
    - 28.6
    plan:
    - 90.23
    - 47.38
    success: 90
  - model: rce
    noise: 1
    recon:
    - 96.5
    - 34.4
    pred:
    - 112.6
    - 42.2
    plan:
    - 106.2
    - 50.8
    success: 80
  - model: e2c
    noise: 1
    recon:
    - 138.1
    - 42.5
    pred:
    - 172.2
    - 58.3
    plan:
    - 155.2
    - 70.1
    success: 65
noise: 0.0
seed: 4
device: cpu
precision: fp32
threads: 1
results_dir: /work/runs/laneA
progress: false
overwrite: false
checkpoint_every: 10
keep_checkpoints: []
bad_checkpoint: error
record: true
