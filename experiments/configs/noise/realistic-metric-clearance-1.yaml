# configs/realistic-orchard-metric.yaml with a drift-aware clearance of 1 standard deviations
# of the position drift (localisation.clearance_sigmas; docs/sensing.md).
budget: 712.5
obs_interval: 19.0
sensor:
  max_range: 22.8
graph:
  radius_min: 9.5
  radius_max: 28.5
  yaw_cost: 4.75
  margin_voxels: 2  # 1 m clearance at 0.5 m voxels
gp:
  length_scale: 47.5
  yaw_scale: 67.17514421272202  # 95 / sqrt(2)
localisation:
  clearance_sigmas: 1.0
