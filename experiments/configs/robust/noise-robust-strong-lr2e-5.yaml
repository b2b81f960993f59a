# Under a real camera: fine-tune the view-prior policy (dynamic-k20-view-prior-finetune, the
# first member of rl's default ensemble) with the rendered camera, the strong perception
# noise and the strong pose drift in every training episode (sensor.noise and
# localisation below are the `strong` level of docs/sensing.md), so that the policy plans
# on noisy detections and a drifting map as it will at deployment. Everything else is the
# fine-tuning recipe of the view-prior policy: the grid+random layout mix from world seeds
# >= 1,000,000, budgets 7-9, lr 5e-5 decaying. One rollout process and one torch thread:
# it leaves a core. This variant: lr 2e-5 and 40k interactions.
# Load with `ipp3d train --config experiments/configs/robust/noise-robust-strong-lr2e-5.yaml --out runs/noise-robust-strong-lr2e-5`.
# Every field is optional (defaults: docs/design.md, Training); unknown keys are an error.

seed: 1000000              # seeds network init, minibatch order and every episode
total_steps: 40000         # environment interactions of the fine-tuning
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
  lr: 2.0e-5               # below the 5e-5 of noise-robust-strong.yaml, whose snapshots did not beat update 0 on validation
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
  layout: grid+random
  budget_low: 7.0
  budget_high: 9.0
  max_steps: 256

mission:
  sensor:
    model: rendered        # 128 x 128 depth and instance images, log-odds fusion
    noise:                 # the `strong` perception noise
      depth_sigma0_m: 0.02
      depth_k_per_m: 0.003
      miss_base: 0.1
      miss_per_m: 0.02
      miss_occluded: 0.6
      false_per_image: 1.0
      position_sigma_m: 0.3
  localisation:            # the `strong` pose drift
    position_sigma_m: 0.15
    yaw_sigma_rad: 0.01
  graph:
    k: 20
    view_feature: true
  reward:
    alpha: 1.0
    delta: 0.1
    mu_th: 0.4
    trace_set: candidates
