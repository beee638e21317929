# Issue 19: a policy trained on the 100-asset tree itself, the transfer table's target-trained row.
# transfer_tree100{,_lr}.yaml took about 100 A2C steps per 400-env-step batch (the 400-agent-step
# minibatch is 4 env steps at N = 100) and collapsed to visiting every asset every step. Here: one
# gradient step per batch (minibatch_size: null), the setting that kept Table 3.6's 3,000-episode
# runs stable (docs/results/maintenance_table36.md), for 250 iterations = 1,000 episodes.
base: transfer_tree100.yaml
algorithm:
  minibatch_size: null
training:
  iterations: 250
  checkpoint_every: 25
  keep_checkpoints: 1
  name: transfer_tree100_whole
