# Referential game on scikit-learn's bundled 8x8 digits (nothing to download).
# Env section only; the learner sections come with the RLlib half of issue 8.
#   coopmarl baseline tune_configs/referential/digits.yaml --policy oracle --episodes 10
env:
  name: referential
  config:
    dataset: digits
    split: train
    split_seed: 0
    num_messages: 20        # |M| (thesis 5.3 sweeps 10, 20, 30, 40)
    eval_batch_size: 1000   # games per baseline/evaluation batch B
