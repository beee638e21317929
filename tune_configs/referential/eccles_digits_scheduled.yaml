# Referential game on the 8x8 digits with the scheduled entropy weight (thesis 5.3.2,
# eq. 5.6): lambda(t) = lambda max(1 - t/c, 0) with c = 120 epochs (the thesis sweeps
# c = 100..500 of 500 epochs; 120 of 200 keeps the ratio of the author's 300 of 500).
#   coopmarl train tune_configs/referential/eccles_digits_scheduled.yaml
#   coopmarl tune  tune_configs/referential/eccles_digits_scheduled.yaml     # |M| x seed grid
# One iteration = one epoch of the 1,412-image training split (23 gradient steps
# of 64 games). Scaled down from the thesis (500 epochs of 55k MNIST images):
# 200 epochs here, heads 256 wide instead of 1024 (8x8 inputs give 256 features).
env:
  name: referential
  config:
    dataset: digits
    split: train          # the learner also evaluates on validation and test
    split_seed: 0
    num_messages: 20      # |M|
    eval_batch_size: 1000 # games per `coopmarl evaluate` episode
algorithm:
  name: eccles
  batch_size: 64
  lr: 1.0e-3
  grad_clip: 1.0
  # Our tuned learner (docs/results/referential.md); the section defaults are the
  # author's weights (batch 32, lr 3e-4, ps_coeff 0.1, listener entropy 0.03 summed).
  reward_baseline: batch_mean   # REINFORCE baseline: each agent's batch-mean reward
  loss_reduction: mean          # per-game terms averaged over the batch, not summed
  ps_coeff: 1.0                 # positive signalling weight (author: 0.1)
  listener_entropy_coeff: 0.2   # per-game listener entropy bonus (author: 0.03 / batch)
  entropy_schedule: linear      # thesis eq. 5.6
  entropy_weight: 32.0
  entropy_schedule_epochs: 120
  eval_games: 1000
model:
  head_hidden: 256
training:
  iterations: 200
  seed: 0
  num_env_runners: 0
  checkpoint_every: 25
  keep_checkpoints: 2
  checkpoint_metric: comm/validation_accuracy
tune:
  grid:
    env.config.num_messages: [10, 20, 30, 40]   # thesis Fig. 5.8
    training.seed: [0, 1, 2]
  metric: comm/validation_accuracy
  mode: max
