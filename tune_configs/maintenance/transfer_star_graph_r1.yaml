# Issue 19: the graph actor with one round of messages (transfer_star_graph.yaml has 2), at the star's
# actor rate and the lower one that validation chose for 2 rounds; same budget (240 episodes).
base: transfer_star_graph.yaml
model:
  graph_rounds: 1
training:
  name: transfer_star_graph_r1
tune:
  grid:
    algorithm.actor_lr: [1.0e-3, 3.0e-4]
    training.seed: [0, 1, 2]
