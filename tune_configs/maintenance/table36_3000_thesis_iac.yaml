# Table 3.6 at the thesis's budget, the thesis's row for IAC (issue 20): the thesis's architecture
# (thesis 3.3.5: the actor a 2-layer FCN then a 2-layer LSTM; IAC's critic "a similar structure to
# convMAAC and MAAC", so its local critic ends in a 2-layer LSTM too) at Table 3.5's IAC rates,
# actor 5e-5 / critic 5e-4, gradient clip 0.5. 400-agent-step minibatches, as the other thesis-setup
# rows (table36_3000_thesis.yaml). IAC's local critic trains on RLlib's stock per-agent EnvRunner
# (the vector sampler took centralised critics only when these runs were made; it takes IAC since
# 2026-12-24, but the committed rows are from the stock path); otherwise table36_3000.yaml's budget, seeds
# and test episodes.
base: table36_3000_iac.yaml
algorithm:
  actor_lr: 5.0e-5
  critic_lr: 5.0e-4
  grad_clip: 0.5
  minibatch_size: 400
model:
  use_lstm: true
  critic_lstm: true
training:
  name: table36_3000_thesis_iac
