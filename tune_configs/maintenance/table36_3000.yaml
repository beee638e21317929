# Table 3.6 at the thesis's budget (issue 20), our tuned row: convMAAC and MAAC on both topologies,
# 3 seeds, 750 iterations x 400 env steps = 3,000 episodes of 100 steps per trial, A2C updates at our
# tuned rates (1e-3 / 3e-3), LSTM off, on the vector sampler (per-agent semantics: the same loss as the
# per-agent view, docs/results/vector_sampling.md). commMAAC and IAC: table36_3000_{comm,iac}.yaml.
# One gradient step per 400-env-step batch (minibatch_size: null), chosen after a first attempt with
# 400-agent-step minibatches (9 steps per batch, the 1,000-episode setting) collapsed: both its trials
# (convMAAC, seed 0) turned to requesting maintenance of every asset every step and ended at 0.25-0.29
# availability. That was before commit f2a783a, when the vector sampler bootstrapped at the time limit;
# rerun after it (mb400_terminated) neither trial collapsed (docs/results/maintenance_table36.md, "Every run").
#   python benchmarks/maintenance_table36.py run --work DIR   (then: collect --work DIR; report)
base: table36_sweep.yaml
algorithm:
  minibatch_size: null
training:
  iterations: 750
  sampler: vector
  checkpoint_every: 50
  keep_checkpoints: 1
  name: table36_3000
tune:
  grid:
    model.critic: [convmaac, maac]
    env.config.topology: [complete, star]
    training.seed: [0, 1, 2]
