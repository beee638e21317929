# Issue 19: transfer_tree1000_crew_difference.yaml's seed 2, run as its own sweep beside seeds 0-1.
base: transfer_tree1000_crew_difference.yaml
training:
  name: transfer_tree1000_crew_difference_seed2
tune:
  grid:
    training.seed: [2]
  max_concurrent_trials: 1
