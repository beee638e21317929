# The README's main job: a small but real sweep. convMAAC (GCN centralised critic,
# A2C updates) on the star topology, 2 seeds x 40 iterations x 400 env steps
# (160 episodes each), 2 trials at once on 2 cores. About a minute on an idle machine.
env:
  name: maintenance
  config: {topology: star}
algorithm:
  name: a2c
  actor_lr: 1.0e-3
  critic_lr: 3.0e-3
  train_batch_size: 400
  minibatch_size: 400     # agent steps: about 9 sequential A2C steps per 400-env-step batch
model:
  critic: convmaac
training:
  iterations: 40
  num_env_runners: 0
  num_envs_per_env_runner: 4
  checkpoint_every: 10
  keep_checkpoints: 2
  output_dir: results
  name: quickstart
tune:
  grid:
    training.seed: [0, 1]
