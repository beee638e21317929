# Issue 19: transfer_tree1000_difference.yaml with model.credit: crew_difference: a served request is
# also charged for the crew it took from the waiting requests when they exceed the 222 crews. With
# plain difference credit the last checkpoints visit 1.03-2.5x as often as preventive
# (docs/results/maintenance_transfer.md); this asks whether the crews' share of that is the cause.
base: transfer_tree1000.yaml
model:
  credit: crew_difference
training:
  name: transfer_tree1000_crew_difference
tune:
  grid:
    training.seed: [0, 1]
  max_concurrent_trials: 2
