# Issue 19: the graph actor (1 round of messages, the setting validation chose on the star) trained on
# the 100-asset tree itself: transfer_tree100_whole.yaml's config, seeds and 354 iterations (the
# tree-100+t rerun's budget) with model.actor: graph, so the row compares with the local actor there.
base: transfer_tree100_whole.yaml
model:
  actor: graph
  graph_rounds: 1
training:
  iterations: 354
  name: transfer_tree100_graph
tune:
  max_concurrent_trials: 1
