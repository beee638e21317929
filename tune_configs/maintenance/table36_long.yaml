# The longer Table 3.6 run for the centralised critics: MAAC and convMAAC on both
# topologies, 3 seeds each, A2C updates in the joint view (the fast path, same
# gradient as the per-agent view), 250 iterations x 400 env steps (= 1,000 episodes,
# a third of the thesis's 3,000) per trial.
# Recorded finding: with 44-step minibatches these long joint runs oscillate (maintenance
# frequency 0.5 to 9 visits per step; docs/results/maintenance_learning.md). Use
# minibatch_size >= 100 in the joint view, or the per-agent view, for long runs.
# IAC has no joint view; its matching run is table36_sweep.yaml with
#   --set training.iterations=250 and a grid over model.critic: [iac].
# Run:  coopmarl tune tune_configs/maintenance/table36_long.yaml
# then: python benchmarks/maintenance_learning.py results/table36_long results/table36_iac_long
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
  minibatch_size: 44      # network steps: about 9 sequential A2C steps per batch, as 400 agent steps per-agent
model:
  critic: convmaac
training:
  iterations: 250
  agent_view: joint
  num_env_runners: 0
  num_envs_per_env_runner: 4
  checkpoint_every: 25
  keep_checkpoints: 1
  checkpoint_metric: training_iteration
  output_dir: results
  name: table36_long
tune:
  grid:
    model.critic: [convmaac, maac]
    env.config.topology: [complete, star]
    training.seed: [0, 1, 2]
  max_concurrent_trials: 2
