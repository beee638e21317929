# AlphaZero with Ranked Reward as measured on the 2-core box (docs/results/binpack.md, section
# "AlphaZero at the thesis's game budget"): the thesis's 300 iterations x 20 games in 14-43 min (depending on load).
# Differences from alphazero.yaml (Table 3.1 / the authors' code), each one ours:
#   self-play searches 64 simulations per move (evaluation 200, like the thesis);
#   the learner trains 4 epochs over the last 4 iterations' samples;
#   Dirichlet noise (alpha 0.3, weight 0.25) on each self-play root;
#   evaluation values finished packings by 2r - 1 and mixes one random playout into each
#   leaf value with weight 0.5 (chosen on the validation instances episode_seeds(1, 100));
#   evaluation returns the best finished packing its search met (eval_keep_best) with a wider
#   search (eval_c_puct 2, also chosen on the validation instances). The benchmark prints the
#   played packings ("alphazero, played packing") and MCTS with the same switch beside it.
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
  num_simulations: 64
  eval_simulations: 200
  c_puct: 1.0
  buffer_size: 100
  alpha: 0.75
  buffer_eviction: smallest
  episodes_per_iteration: 20
  greedy_after: 50
  root_noise_alpha: 0.3
  root_noise_fraction: 0.25
  sample_window: 4
  lr: 1.0e-3
  batch_size: 64
  num_epochs: 4
  eval_terminal_value: reward
  eval_rollout_mix: 0.5
  eval_keep_best: true
  eval_c_puct: 2.0
  channels: [16, 32, 32]
  hidden: 256
training:
  iterations: 300
  seed: 0
  num_env_runners: 1
  checkpoint_every: 5
  keep_checkpoints: 3
  checkpoint_metric: env_runners/mean_reward
