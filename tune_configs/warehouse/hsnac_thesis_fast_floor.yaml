# hsnac_thesis_fast.yaml with an entropy floor (issue 20). Trained to 600 iterations, that config's
# runs turned near-deterministic and two of three seeds deadlocked (docs/results/warehouse.md, "Thesis
# preset on the fast path"): the workers' mean policy entropy fell to 0.005-0.01 nats. Here every
# decision whose entropy is below 0.1 nats pays 1.0 x its shortfall (algorithm.entropy_floor); nothing
# else changes. The floor was set once, before the run, not tuned.
base: hsnac_thesis_fast.yaml
algorithm:
  entropy_floor: 0.1
  entropy_floor_coeff: 1.0
training:
  iterations: 600
  keep_checkpoints: 100  # every 10th iteration kept, so a checkpoint can be chosen on validation episodes
