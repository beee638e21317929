# Referential game on MNIST from local IDX files. data_dir is resolved against
# the working directory: this path assumes you run from the repository root
# next to ../shared/data/mnist; set your own with --set env.config.data_dir=...
# With only the 10k test file present the loader splits it 7857/714/1429 and
# records that in the dataset metadata (test_file_only: true).
env:
  name: referential
  config:
    dataset: mnist
    data_dir: ../shared/data/mnist
    split: train
    split_seed: 0
    num_messages: 20
    eval_batch_size: 1000
