# Same learning with either sampler (issue 16): the small-preset HSNAC config (hsnac_small.yaml) for
# 30 iterations x 1000 env steps with 4 env copies per runner, on 3 seeds, with RLlib's stock
# MultiAgentEnvRunner and with training.sampler: vector (rllib_ext.ma_vector_runner).
# docs/results/vector_sampling.md compares the two groups' final picker pick rate against their seed spread.
#   coopmarl tune tune_configs/warehouse/sampler_agreement.yaml --json
base: hsnac_small.yaml
training:
  name: warehouse-sampler-agreement
  output_dir: results
  iterations: 30
  num_envs_per_env_runner: 4
  checkpoint_every: 30
  keep_checkpoints: 1
tune:
  grid:
    training.sampler: [rllib, vector]
    training.seed: [0, 1, 2]
