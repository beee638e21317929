# Issue 19: transfer_tree1000_difference.yaml's third seed, run alone after seeds 0 and 1 so that
# the row has the transfer table's 3 seeds.
base: transfer_tree1000_difference.yaml
training:
  name: transfer_tree1000_difference_seed2
tune:
  grid:
    training.seed: [2]
  max_concurrent_trials: 1
