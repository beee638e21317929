# The second stage of an entropy floor switched on late (issue 20). Without a floor,
# hsnac_thesis_fast.yaml learns to about 122-125 lines/h by iteration 200 and then two of three seeds
# turn near-deterministic and deadlock (docs/results/warehouse.md, Part 2); a floor of 0.1 from the start
# stops that but holds the policies at PDM's level (Part 4). Here a run of hsnac_thesis_fast.yaml stops at
# iteration 200 and this config continues from its checkpoint (training.init_from, set on the command
# line) for 400 more iterations with a lower floor: every decision whose entropy is below 0.05 nats
# pays its shortfall. The optimizers start fresh (init_from carries the weights only). The floor and
# the switch-on point were set once, before the runs, from the training entropies of Parts 2 and 4.
base: hsnac_thesis_fast.yaml
algorithm:
  entropy_floor: 0.05
  entropy_floor_coeff: 1.0
training:
  iterations: 400
  keep_checkpoints: 100  # every 10th iteration kept, so a checkpoint can be chosen on validation episodes
