# Issue 19: one id-free, parameter-shared local actor trained on a FAMILY of networks rather than
# one: every episode draws a tree or a star of 5-50 assets (trees branch 2, 4 or 8), crews at the
# thesis's 2 per 9 assets, and the reward is divided by the drawn size (env.config.family,
# envs.maintenance.core.NetworkFamily). The critic must be local (IAC): a centralised critic's
# input is laid out over one network's assets. A2C at Table 3.6's tuned rates, one gradient step
# per 400-env-step batch, 200 iterations = 800 episodes per seed. Its control, the same settings
# on the 9-asset star alone: transfer_star_iac.yaml. Both are evaluated on every target network by
# benchmarks/maintenance_transfer.py (docs/results/maintenance_transfer.md).
env:
  name: maintenance
  config:
    include_asset_id: false
    family: {topologies: [tree, star], min_assets: 5, max_assets: 50, branching: [2, 4, 8]}
algorithm:
  name: a2c
  actor_lr: 1.0e-3
  critic_lr: 3.0e-3
  grad_clip: 1.0
  entropy_coeff: 0.01
  train_batch_size: 400
  minibatch_size: null    # one A2C step per batch (the Table 3.6 setting)
model:
  critic: iac
training:
  iterations: 200
  num_env_runners: 0
  num_envs_per_env_runner: 4
  checkpoint_every: 50
  keep_checkpoints: 1
  checkpoint_metric: training_iteration
  output_dir: results
  name: transfer_family
tune:
  grid:
    training.seed: [0, 1, 2]
  max_concurrent_trials: 2
