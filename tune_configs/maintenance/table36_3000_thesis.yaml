# Table 3.6 at the thesis's budget, the thesis's row (issue 20): the thesis's architecture and rates.
# The actor is a 2-layer FCN followed by a 2-layer LSTM; the MAAC and convMAAC critics end in a
# 2-layer LSTM (thesis 3.3.5); Table 3.5's rates, actor 1e-4 / critic 5e-4, gradient clip 1.0.
# 3,000 episodes of 100 steps, 3 seeds, both topologies, on the vector sampler (per-agent
# semantics). 400-agent-step minibatches (about 9 A2C steps per 400-env-step batch), the setting the
# diag_thesis_rates run (LSTM off) trained well with. The critic LSTM starts each training sequence
# (max_seq_len 20) from a zero state. commMAAC: table36_3000_thesis_comm.yaml. IAC:
# table36_3000_thesis_iac.yaml (its local critic trains on RLlib's stock per-agent EnvRunner).
base: table36_3000.yaml
algorithm:
  actor_lr: 1.0e-4
  critic_lr: 5.0e-4
  grad_clip: 1.0
  minibatch_size: 400
model:
  use_lstm: true
  critic_lstm: true
training:
  name: table36_3000_thesis
