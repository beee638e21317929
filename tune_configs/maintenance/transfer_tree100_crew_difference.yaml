# Issue 19: transfer_tree100_difference.yaml with model.credit: crew_difference (a served request is
# also charged for the crew it took from the waiting ones). On tree-100 plain difference credit gave
# worse greedy actors than the shared reward (docs/results/maintenance_transfer.md).
base: transfer_tree100_difference.yaml
model:
  credit: crew_difference
training:
  name: transfer_tree100_crew_difference
