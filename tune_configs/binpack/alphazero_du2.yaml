# AlphaZero + Ranked Reward on the fixed-demand DU2 instances (thesis Table 3.3): the same
# algorithm section as alphazero.yaml; the env section is tune_configs/binpack/du2.yaml's.
# Meant for fine-tuning a synthetic-trained checkpoint (docs/results/binpack.md):
#   benchmarks/binpack_alphazero.py --config tune_configs/binpack/alphazero_du2.yaml --resume CKPT --reset-buffer
env:
  name: binpack
  config:
    bin_height: 15
    bin_width: 15
    num_items: 10
    generator: fixed_demand
    heights: [4, 1, 2, 1, 3, 4, 1, 1, 3, 3]
    duration_low: 1
    duration_high: 5
    max_fill: 0.5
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
