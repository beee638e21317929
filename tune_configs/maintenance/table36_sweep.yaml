# The Table 3.6 reproduction: MAAC, convMAAC and IAC on both topologies, 3 seeds each,
# (docs/results/maintenance_learning.md reports it with --set training.iterations=250),
# A2C updates, 80 iterations x 400 env steps (= 320 episodes) per trial.
# Run:  coopmarl tune tune_configs/maintenance/table36_sweep.yaml
# then: python benchmarks/maintenance_learning.py EXPERIMENT_DIR
env:
  name: maintenance
  config: {topology: complete}
algorithm:
  name: a2c
  actor_lr: 1.0e-3
  critic_lr: 3.0e-3
  grad_clip: 1.0
  entropy_coeff: 0.01
  train_batch_size: 400
  minibatch_size: 400     # agent steps: about 9 sequential A2C steps per 400-env-step batch
model:
  critic: convmaac
training:
  iterations: 80
  num_env_runners: 0
  num_envs_per_env_runner: 4
  checkpoint_every: 25
  keep_checkpoints: 1
  checkpoint_metric: training_iteration
  output_dir: results
  name: table36
tune:
  grid:
    model.critic: [convmaac, maac, iac]
    env.config.topology: [complete, star]
    training.seed: [0, 1, 2]
  max_concurrent_trials: 2
