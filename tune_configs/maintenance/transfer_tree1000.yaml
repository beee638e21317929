# Issue 19: convMAAC (GCN critic, parameters independent of N) with the id-free local actor trained on
# the 1,000-asset tree itself, crews at the thesis's ratio (222), on the vector sampler with one
# gradient step per 400-env-step batch (transfer_tree100_whole.yaml's setting). One seed, 300
# iterations = 1,200 episodes (about 14 s per iteration on 2 cores), a checkpoint every 20 iterations,
# all kept: benchmarks/maintenance_transfer.py progress runs each one greedily beside preventive (time
# to first beat it). A first 120-iteration run was stopped at iteration 31 (greedy: every asset
# visited every step at iterations 10-30) to give the run the budget tree-100 needed (200-350).
base: transfer_tree100_whole.yaml
env:
  config: {topology: tree, num_assets: 1000, crew_limit: 222, include_asset_id: false}
training:
  iterations: 300
  checkpoint_every: 20
  keep_checkpoints: 15
  name: transfer_tree1000
tune:
  grid:
    training.seed: [0]
