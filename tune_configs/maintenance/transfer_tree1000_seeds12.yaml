# Issue 19: transfer_tree1000.yaml's seeds 1 and 2 (2026-12-25), so that the tree-1,000 row has the
# transfer table's 3 seeds. The same config otherwise: convMAAC, the id-free local actor, vector
# sampler, one gradient step per 400-env-step batch, 300 iterations = 1,200 episodes, a checkpoint
# every 20 iterations.
base: transfer_tree1000.yaml
training:
  name: transfer_tree1000_seeds12
tune:
  grid:
    training.seed: [1, 2]
  max_concurrent_trials: 2
