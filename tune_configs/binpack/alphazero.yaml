# AlphaZero-style self-play with Ranked Reward on synthetic instances (thesis 3.1.2, Table 3.1).
# Sections: envs.binpack.BinPackConfig (env.config), rllib_ext.alphazero.config.AlphaZeroSection
# (algorithm), rllib_ext.training.{TrainingSection,TuneSection}. The thesis ran 300 iterations x 20
# self-play games in 7 GPU hours; on the 2-core box one iteration takes ~10-20 s (see docs/results/binpack.md).
env:
  name: binpack
  config:
    bin_height: 15
    bin_width: 15
    num_items: 10
    generator: guillotine
    optimum_low: 2
    optimum_high: 15
algorithm:
  name: alphazero
  num_simulations: 200      # per move (Table 3.1)
  c_puct: 1.0
  buffer_size: 100          # Ranked-Reward buffer (Table 3.1)
  alpha: 0.75               # 75th percentile
  buffer_eviction: smallest # authors' code; `oldest` = the thesis text
  episodes_per_iteration: 20
  greedy_after: 50
  sample_window: 1
  lr: 1.0e-3
  batch_size: 64
  num_epochs: 10
  channels: [16, 32, 32]    # IMPALA-style ResNet, FC 256 (authors' code)
  hidden: 256
training:
  iterations: 300
  seed: 0
  num_env_runners: 1        # self-play in one actor, the learner in the trial's process
  checkpoint_every: 10
  keep_checkpoints: 3
  checkpoint_metric: env_runners/mean_reward
tune:
  metric: env_runners/mean_reward
  grid:
    training.seed: [0, 1]
