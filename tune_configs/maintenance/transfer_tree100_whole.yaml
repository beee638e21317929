# Issue 19: a policy trained on the 100-asset tree itself, the transfer table's target-trained row.
# transfer_tree100{,_lr}.yaml took about 100 A2C steps per 400-env-step batch (the 400-agent-step
# minibatch is 4 env steps at N = 100) and collapsed to visiting every asset every step. Here: one
# gradient step per batch (minibatch_size: null), the setting that kept Table 3.6's 3,000-episode
# runs stable (docs/results/maintenance_table36.md), for 750 iterations = 3,000 episodes (Table 3.6's
# budget). A first 250-iteration sweep was stopped at iteration ~140, its policy still near uniform.
base: transfer_tree100.yaml
algorithm:
  minibatch_size: null
training:
  iterations: 750
  checkpoint_every: 50
  keep_checkpoints: 1
  name: transfer_tree100_whole
