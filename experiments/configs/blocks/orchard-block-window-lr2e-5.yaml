# Beyond the unit cube: fine-tune the view-prior policy (dynamic-k20-view-prior-finetune, a
# member of rl's default ensemble) on orchard blocks (`orchard-block` worlds from seeds
# >= 1,000,000; never the validation 2000-2029 or test 1000-1009 blocks) on the block
# protocol itself: the block's mission (configs/orchard-block.yaml: 3 m camera, every
# length x 12.5 of the unit cube's), 400 m episodes, and the budget shown through the
# 125 m window the planner flies with (`rl.budget_horizon=125`, episode.budget_horizon).
# The same as orchard-block-window.yaml at a lower learning rate (2e-5 instead of 5e-5) and
# 60k interactions: that run's validation peaked at update 5 (17k interactions) and fell
# from update 15 on. One rollout process and one torch thread: it leaves a core.
# Load with `ipp3d train --config experiments/configs/blocks/orchard-block-window-lr2e-5.yaml --out runs/orchard-block-window-lr2e-5`.
# Every field is optional (defaults: docs/design.md, Training); unknown keys are an error.

seed: 1000000              # seeds network init, minibatch order and every episode
total_steps: 60000              # environment interactions of the fine-tuning
init_from: dynamic-k20-view-prior-finetune
episodes_per_update: 12    # episodes per PPO update
workers: 0                 # rollouts in the training process
torch_threads: 1           # one core for the run, one left free
checkpoint_every_s: 180.0  # wall-clock seconds between atomic checkpoints
tensorboard: false
keep_snapshots: true       # keep every checkpoint's policy under <out>/snapshots/ for selection

ppo:
  clip: 0.2
  epochs: 8
  minibatch: 64
  lr: 2.0e-5               # below the 5e-5 of orchard-block-window.yaml, whose validation peaked at update 5 and fell after update 15
  lr_decay: 0.96
  lr_decay_every: 32
  gamma: 1.0
  gae_lambda: 0.95
  value_coef: 0.5
  entropy_coef: 0.0
  max_grad_norm: 10.0
  normalize_advantages: true

policy:                    # must match the init_from network
  embed_dim: 128
  n_heads: 4
  n_layers: 1
  ff_dim: 512
  tanh_clip: 10.0
  ucb_beta: 1.0
  view_feature: true
  view_prior: 0.1

episode:
  layout: orchard-block
  budget_low: 400.0        # the protocol's budget
  budget_high: 400.0
  max_steps: 512           # a 400 m mission takes about 350 actions
  budget_horizon: 125.0    # the window of rl.budget_horizon=125

mission:                   # configs/orchard-block.yaml, with the policy's graph and reward
  max_steps: 1000
  obs_interval: 2.5
  sensor:
    max_range: 3.0
  graph:
    k: 20
    view_feature: true
    radius_min: 1.25
    radius_max: 3.75
    yaw_cost: 0.625
    margin_voxels: 2
  gp:
    length_scale: 6.25
    yaw_scale: 8.838834764831843
  reward:
    alpha: 1.0
    delta: 0.1
    mu_th: 0.4
    trace_set: candidates
