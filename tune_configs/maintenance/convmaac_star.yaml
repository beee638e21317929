# convMAAC (GCN centralised critic) with the A2C update of thesis Algorithm 3,
# star topology. Sections: envs.maintenance.MaintenanceConfig (env.config) and
# rllib_ext.training.{AlgorithmSection,ModelSection,TrainingSection,TuneSection}.
env:
  name: maintenance
  config: {topology: star}
algorithm:
  name: a2c
  actor_lr: 1.0e-4
  critic_lr: 5.0e-4
  grad_clip: 1.0
  train_batch_size: 2000
model:
  critic: convmaac
training:
  iterations: 50
  seed: 0
  num_env_runners: 0
  checkpoint_every: 10
tune:
  grid:
    training.seed: [0, 1]
    algorithm.actor_lr: [1.0e-4, 3.0e-4]
