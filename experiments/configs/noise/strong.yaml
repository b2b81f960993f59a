# The main protocol's mission (budget 10) under the `strong` noise level of docs/sensing.md:
# the rendered camera (128 x 128) with the strong perception noise and pose drift, as
# benchmarks/noise_levels.py flies it. For validating a policy under noise, e.g.
# `ipp3d validate runs/noise-robust-strong --config experiments/configs/noise/strong.yaml`.
budget: 10.0
sensor:
  model: rendered
  noise:
    depth_sigma0_m: 0.02
    depth_k_per_m: 0.003
    miss_base: 0.1
    miss_per_m: 0.02
    miss_occluded: 0.6
    false_per_image: 1.0
    position_sigma_m: 0.3
localisation:
  position_sigma_m: 0.15
  yaw_sigma_rad: 0.01
