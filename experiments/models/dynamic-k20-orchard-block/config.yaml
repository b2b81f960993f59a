seed: 1000000
total_steps: 60000
episodes_per_update: 12
workers: 0
torch_threads: 1
checkpoint_every_s: 180.0
tensorboard: false
keep_snapshots: true
init_from: dynamic-k20-view-prior-finetune
ppo:
  clip: 0.2
  epochs: 8
  minibatch: 64
  lr: 2.0e-05
  lr_decay: 0.96
  lr_decay_every: 32
  gamma: 1.0
  gae_lambda: 0.95
  value_coef: 0.5
  entropy_coef: 0.0
  max_grad_norm: 10.0
  normalize_advantages: true
  target_kl: null
policy:
  embed_dim: 128
  n_heads: 4
  n_layers: 1
  ff_dim: 512
  tanh_clip: 10.0
  ucb_beta: 1.0
  tokens: node
  n_yaws: 4
  view_feature: true
  view_prior: 0.1
imitation:
  episodes: 0
  epochs: 4
  batch_episodes: 16
  lr: 0.001
  value_coef: 0.5
  teacher_beta: 1.0
episode:
  layout: orchard-block
  budget_low: 400.0
  budget_high: 400.0
  max_steps: 512
  budget_horizon: 125.0
mission:
  budget: 10.0
  max_steps: 1000
  obs_interval: 2.5
  arrival_shot: true
  initial_scan: true
  orchard:
    n_trees: 25
    tree_width: 0.06
    height_range:
    - 0.2
    - 0.99
    targets_range:
    - 200
    - 250
    expected_targets: 225.0
    resolution: 50
    min_spacing: 0.1
    centre_margin: 0.06
    grid_centres:
    - 0.1
    - 0.3
    - 0.5
    - 0.7
    - 0.9
    fruit_min_height: 0.1
    start:
    - 0.0
    - 0.0
    - 0.0
    - 1.5707963267948966
    max_layout_tries: 10000
  sensor:
    model: camera
    fov_h_deg: 90.0
    fov_v_deg: 90.0
    max_range: 3.0
    rays_per_axis: null
    occlusion: true
    rendered:
      width: 128
      height: 128
      min_pixels: 4
      match_radius_m: 1.0
      mesh:
        leaf_clusters: 14
        shell_fraction: 0.7
        cluster_fraction: 0.3
        apple_radius_voxels: 0.5
        leaf_subdivisions: 2
        apple_subdivisions: 1
      logodds:
        hit_prob: 0.7
        miss_prob: 0.4
        clamp_min: 0.1192
        clamp_max: 0.971
        occupied_prob: 0.5
    noise:
      depth_sigma0_m: 0.0
      depth_k_per_m: 0.0
      miss_base: 0.0
      miss_per_m: 0.0
      miss_occluded: 0.0
      false_per_image: 0.0
      position_sigma_m: 0.0
  gp:
    length_scale: 6.25
    nu: 0.5
    prior_var: 1.0
    noise_var: 0.0001
    yaw_scale: 8.838834764831843
    initial_capacity: 256
  graph:
    kind: dynamic
    k: 20
    radius_min: 1.25
    radius_max: 3.75
    yaws:
    - 0.0
    - 1.5707963267948966
    - 3.141592653589793
    - 4.71238898038469
    yaw_cost: 0.625
    margin_voxels: 2
    max_sample_tries: 400
    sample_batch: 40
    global_positions: 200
    global_neighbours: 20
    view_feature: true
    margin: null
  reward:
    alpha: 1.0
    delta: 0.1
    beta: 1.0
    mu_th: 0.4
    trace_set: candidates
    workspace_grid: 8
  localisation:
    position_sigma_m: 0.0
    yaw_sigma_rad: 0.0
    clearance_sigmas: 0.0
