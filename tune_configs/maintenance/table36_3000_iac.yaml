# Table 3.6 at the thesis's budget, our tuned row: IAC (each agent's critic sees only its own
# observation). When these runs were made the vector sampler needed a centralised critic, so IAC
# trains on RLlib's stock EnvRunner in the per-agent view (kept, so the config reproduces the
# committed rows; the vector sampler takes IAC since 2026-12-24); otherwise table36_3000.yaml.
base: table36_3000.yaml
training:
  sampler: rllib
  name: table36_3000_iac
tune:
  grid:
    model.critic: [iac]
    env.config.topology: [complete, star]
    training.seed: [0, 1, 2]
