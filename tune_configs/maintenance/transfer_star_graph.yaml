# Issue 19: the graph-aware decentralised actor (model.actor: graph) trained on the 9-asset star with
# transfer_star.yaml's knobs and budget (60 iterations x 4 episodes, seeds 0-2). Each asset reads its
# own observation and 2 rounds of GCN messages from its network neighbours; no asset id, no
# parameter that depends on N, so the exported actor runs on any network (it takes the graph as an
# input). Trains on the vector sampler's joint samples (per-agent semantics: the same A2C loss).
base: transfer_star.yaml
model:
  actor: graph
  graph_rounds: 2
training:
  sampler: vector
  name: transfer_star_graph
