# Issue 19: convMAAC (GCN critic, parameters independent of N) with the id-free local actor trained on
# the 1,000-asset tree itself, crews at the thesis's ratio (222), on the vector sampler with one
# gradient step per 400-env-step batch (transfer_tree100_whole.yaml's setting). One seed, 120
# iterations = 480 episodes, a checkpoint every 10 iterations, all kept: benchmarks/maintenance_transfer.py
# progress runs each one greedily beside preventive (time to first beat it).
base: transfer_tree100_whole.yaml
env:
  config: {topology: tree, num_assets: 1000, crew_limit: 222, include_asset_id: false}
training:
  iterations: 120
  checkpoint_every: 10
  keep_checkpoints: 12
  name: transfer_tree1000
tune:
  grid:
    training.seed: [0]
