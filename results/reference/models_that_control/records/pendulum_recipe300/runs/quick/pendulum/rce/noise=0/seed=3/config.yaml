model:
  name: rce
  params:
    u_perturb_std: 0.01
    middle_weight_start: 1.0
    middle_weight_end: 1.0
    middle_weight_epochs: 0
env:
  name: pendulum
  n_z: 3
  n_train: 5000
  n_test: 1000
  T: 100
  mpc_horizon: 12
  net:
    kind: mlp
    encoder_hidden:
    - 500
    - 500
    decoder_hidden:
    - 500
    - 500
    conv_channels: []
    conv_strides: []
    conv_kernel: 5
    decoder_channels: []
    decoder_reshape_channels: 10
  transition:
    l1: 200
    l2: 10
    l3: 200
    l5: 30
    l6: 30
  physics:
    action_limit: 2.0
    action_repeat: 5
    state_box:
    - - -3.141592653589793
      - 3.141592653589793
    - - -8.0
      - 8.0
    start_box:
    - - 3.041592653589793
      - 3.241592653589793
    - - -0.5
      - 0.5
    goal_angle: 0.523598775598299
    goal_kappa: 0.0
    noise_unit:
    - 0.02
    - 0.05
    cost_q:
    - 1.0
    - 0.1
    cost_r: 0.3
    pole_radius: 0.05
    episode_steps: 100
  blur:
    sigma: 0.0
    fraction: 0.3
  eigenmap_epochs: 0
  eigenmap_graph: overlap
  eigenmap_neighbours: 15
  rollout_steps: 1
  rollout_weight: 1.0
  rollout_targets: fixed
  model_params:
    rce:
      middle_weight_start: 10.0
      middle_weight_end: 1.0
      middle_weight_epochs: 50
profile:
  name: quick
  epochs: 300
  batch_size: 128
  lr: 0.0005
  weight_decay: 0.001
  warmup_epochs: 0
  prior_kl: 0.01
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
  name: table2
  table: 2
  title: RCE and E2C Comparison -- Inverted Pendulum (Acrobat)
  models: rce,e2c
  references: oracle,random
  noise: 0,1,2
  paper:
  - model: rce
    noise: 0
    recon:
    - 43.1
    - 13.2
    pred:
    - 48.1
    - 17.2
    plan:
    - 14.2
    - 4.6
    success: 95
  - model: e2c
    noise: 0
    recon:
    - 73.2
    - 20.1
    pred:
    - 79.6
    - 32.6
    plan:
    - 16.1
    - 2.9
    success: 90
  - model: rce
    noise: 1
    recon:
    - 61.1
    - 16.2
    pred:
    - 70.2
    - 36.1
    plan:
    - 17.3
    - 7.1
    success: 85
  - model: e2c
    noise: 1
    recon:
    - 97.1
    - 34.1
    pred:
    - 109.7
    - 58.2
    plan:
    - 29.9
    - 9.2
    success: 60
  - model: rce
    noise: 2
    recon:
    - 92.11
    - 35.4
    pred:
    - 106.4
    - 53.2
    plan:
    - 27.5
    - 6.6
    success: 70
  - model: e2c
    noise: 2
    recon:
    - 140.2
    - 47.1
    pred:
    - 179.5
    - 61.1
    plan:
    - 40.7
    - 11.8
    success: 40
noise: 0.0
seed: 3
device: cpu
precision: fp32
threads: 1
results_dir: /work/runs/s9A
progress: false
overwrite: false
checkpoint_every: 10
keep_checkpoints:
- 100
- 200
bad_checkpoint: error
record: true
