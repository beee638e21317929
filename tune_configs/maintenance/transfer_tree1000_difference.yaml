# Issue 19: transfer_tree1000.yaml (convMAAC on the 1,000-asset tree, 222 crews, vector sampler, one
# gradient step per 400-env-step batch, a checkpoint every 20 iterations) with model.credit:
# difference: each asset learns from its difference reward against its own node's value. With the
# shared reward none of 3 seeds beat preventive within 1,200 episodes (docs/results/maintenance_transfer.md).
base: transfer_tree1000.yaml
model:
  credit: difference
training:
  name: transfer_tree1000_difference
tune:
  grid:
    training.seed: [0, 1]
  max_concurrent_trials: 2
