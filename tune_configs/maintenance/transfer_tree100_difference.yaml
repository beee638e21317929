# Issue 19: transfer_tree100_whole.yaml (convMAAC, the id-free local actor, vector sampler, one
# gradient step per 400-env-step batch) with model.credit: difference: each asset learns from its
# difference reward against its own node's value, instead of the shared reward against the
# network's. 354 iterations, the budget of the tree-100+t rerun it is compared with (1,416 episodes).
base: transfer_tree100_whole.yaml
model:
  credit: difference
training:
  iterations: 354
  name: transfer_tree100_difference
tune:
  grid:
    training.seed: [0, 1, 2]
  max_concurrent_trials: 2
