# O-RAN RU -> DU resource assignment as 2-D bin packing, synthetic instances (thesis 3.1, Tables 3.1-3.2).
# Fields of env.config: envs.binpack.BinPackConfig (nested mcts: envs.binpack.MCTSConfig).
env:
  name: binpack
  config:
    bin_height: 15        # C'
    bin_width: 15         # D' = D*
    num_items: 10
    generator: guillotine # cut a C* x D* rectangle, C* ~ U{2..15}
    optimum_low: 2
    optimum_high: 15
    mcts:                 # the plain-MCTS baseline (--policy mcts)
      num_simulations: 200
      rule: uct
      exploration: 0.5
