# A few-second AlphaZero run for tests and smoke checks: a 6 x 6 bin, 4 items, 16 simulations,
# a small network. Same sections as alphazero.yaml.
env:
  name: binpack
  config:
    bin_height: 6
    bin_width: 6
    num_items: 4
    generator: guillotine
    optimum_low: 2
    optimum_high: 6
    mcts: {num_simulations: 50}   # the plain-MCTS baseline beside `coopmarl evaluate`
algorithm:
  name: alphazero
  num_simulations: 16
  episodes_per_iteration: 8
  greedy_after: 1
  batch_size: 16
  num_epochs: 2
  channels: [8, 8]
  blocks_per_stage: 1
  hidden: 32
training:
  iterations: 2
  seed: 0
  num_env_runners: 0
  checkpoint_every: 1
  checkpoint_metric: env_runners/mean_reward
