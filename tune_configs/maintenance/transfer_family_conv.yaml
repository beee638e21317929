# Issue 19: transfer_family.yaml with the convMAAC critic instead of IAC's local one. Every episode
# draws a tree or a star of 5-50 assets; the critic's GCN runs over each sample's own network (the
# per-agent view's family_state: the drawn network's state and normalised adjacency, zero-padded to
# 50 assets). The actor is the same id-free local actor, so the export runs on any network. A2C at
# Table 3.6's tuned rates, one gradient step per 400-env-step batch, 750 iterations = 3,000 episodes
# per seed, every 50th iteration's checkpoint kept (the 200-iteration one compares with the IAC
# family row at 800 episodes). Evaluated by benchmarks/maintenance_transfer.py.
base: transfer_family.yaml
model:
  critic: convmaac
training:
  iterations: 750
  keep_checkpoints: 16
  name: transfer_family_conv
