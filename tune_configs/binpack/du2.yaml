# Bin packing with fixed per-RU demands: Bristol DU2, 10 RUs, CPU blocks of 6 cores (thesis Table 3.3).
# Heights are the measured demands; durations ~ U{1..5}, redrawn until the load is at most half the bin.
# Fields of env.config: envs.binpack.BinPackConfig.
env:
  name: binpack
  config:
    bin_height: 15
    bin_width: 15
    num_items: 10
    generator: fixed_demand
    heights: [4, 1, 2, 1, 3, 4, 1, 1, 3, 3]
    duration_low: 1
    duration_high: 5
    max_fill: 0.5
