# Referential game on MNIST from ../shared/data/mnist (only the 10k test file is
# there: the loader splits it 7857/714/1429 train/validation/test and records
# that in the dataset metadata). Author's architecture: 1024 CNN features, heads
# 1024 wide. One iteration = one epoch (246 gradient steps of 32 games).
#   coopmarl train tune_configs/referential/eccles_mnist.yaml
#   coopmarl tune  tune_configs/referential/eccles_mnist.yaml   # schedule x seed grid (thesis Fig. 5.11)
# Run from the repository root (data_dir is relative), or --set env.config.data_dir=...
env:
  name: referential
  config:
    dataset: mnist
    data_dir: ../shared/data/mnist
    split: train
    split_seed: 0
    num_messages: 20
    eval_batch_size: 1000
algorithm:
  name: eccles
  entropy_schedule: constant
  entropy_weight: 32.0
  entropy_schedule_epochs: 300   # the author's c (500-epoch runs); scale with training.iterations
model:
  head_hidden: 1024
training:
  iterations: 500
  seed: 0
  num_env_runners: 0
  checkpoint_every: 25
  keep_checkpoints: 2
  checkpoint_metric: comm/validation_accuracy
tune:
  grid:
    algorithm.entropy_schedule: [constant, linear, none]   # baseline, scheduled, no entropy
    training.seed: [0, 1, 2]
  metric: comm/validation_accuracy
  mode: max
