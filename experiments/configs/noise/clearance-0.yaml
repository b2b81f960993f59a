# The main protocol's mission (budget 10) with a drift-aware clearance of 0 standard
# deviations of the position drift (localisation.clearance_sigmas; docs/sensing.md).
# Load with `python benchmarks/noise_levels.py --config experiments/configs/noise/clearance-0.yaml ...`.
budget: 10.0
localisation:
  clearance_sigmas: 0.0
