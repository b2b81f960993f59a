# Mission configuration with every field at its default (see the docstrings of the
# config dataclasses in ipp3d.mission.config and the modules they come from).
# Load with `ipp3d mission --config configs/mission.yaml`; override with --set key=value.
budget: 10.0
max_steps: 256
obs_interval: 0.2
arrival_shot: true  # also observe on arrival (pure turns too); false: path shots only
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
  model: camera  # camera (ray-cast, occluding), pyramid (see-through voxel set) or rendered (depth images, docs/sensing.md)
  fov_h_deg: 90.0
  fov_v_deg: 90.0
  max_range: 0.24
  rays_per_axis: null  # derived from the resolution: 48 at resolution 50
  occlusion: true
  rendered:  # rendered model only
    width: 128  # pixels
    height: 128
    min_pixels: 4  # an apple showing this many pixels is detected
    match_radius_m: 1.0  # a detection matches the nearest true apple within this
    engine: auto  # auto (Embree packets, else embreex), packets or embreex: same images
    mesh:
      leaf_clusters: 14  # per crown, on a shell, plus one at the centre
      shell_fraction: 0.7
      cluster_fraction: 0.3
      apple_radius_voxels: 0.5
      leaf_subdivisions: 2
      apple_subdivisions: 1
    logodds:  # OctoMap's sensor model
      hit_prob: 0.7
      miss_prob: 0.4
      clamp_min: 0.1192
      clamp_max: 0.971
      occupied_prob: 0.5
  noise:  # rendered model only; all off (docs/sensing.md)
    depth_sigma0_m: 0.0  # range sigma = depth_sigma0_m + depth_k_per_m * d^2
    depth_k_per_m: 0.0
    miss_base: 0.0  # miss probability = base + per_m * d + occluded * occluded fraction
    miss_per_m: 0.0
    miss_occluded: 0.0
    false_per_image: 0.0  # Poisson mean
    position_sigma_m: 0.0  # per axis
gp:
  length_scale: 0.5
  nu: 0.5
  prior_var: 1.0
  noise_var: 0.0001
  yaw_scale: 0.7071067811865475
  initial_capacity: 256
graph:
  kind: dynamic  # dynamic (resampled around the robot) or global (CAtNIPP's roadmap)
  k: 20
  radius_min: 0.1
  radius_max: 0.3
  yaws:
  - 0.0
  - 1.5707963267948966
  - 3.141592653589793
  - 4.71238898038469
  yaw_cost: 0.05
  margin_voxels: 1
  max_sample_tries: 400
  sample_batch: 40
  global_positions: 200  # global graph only: roadmap positions (plus the start)
  global_neighbours: 20  # global graph only: k-NN links per position
  view_feature: false   # add a 10th node feature: the unknown fraction of the view (policies must match)
  margin: null  # clearance in metres instead of margin_voxels (ceil(margin / voxel_size) voxels)
reward:
  alpha: 1.0
  delta: 0.01
  beta: 1.0
  mu_th: 0.4
  trace_set: candidates
  workspace_grid: 8
localisation:  # pose drift (needs sensor.model: rendered); off
  position_sigma_m: 0.0  # metres per sqrt(metre flown), per axis
  yaw_sigma_rad: 0.0  # radians per sqrt(metre flown)
  clearance_sigmas: 0.0  # extra clearance, in drift standard deviations (0: the fixed margin)
