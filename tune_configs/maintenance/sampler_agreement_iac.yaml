# sampler_agreement.yaml with the IAC critic (issue 16): each asset's own value, on RLlib's stock
# EnvRunner (per-agent view) and on the vector sampler (per-asset values and GAE on joint samples).
# Final availability and return of the two groups against their seed spread in
# docs/results/vector_sampling.md.
#   coopmarl tune tune_configs/maintenance/sampler_agreement_iac.yaml --json
#   .venv/bin/python scripts/vector_sampling_report.py --collect results/sampler-agreement-iac
base: sampler_agreement.yaml
model:
  critic: iac
training:
  name: sampler-agreement-iac
