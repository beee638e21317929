# Issue 19: transfer_star_graph.yaml at the star's actor learning rate (1e-3) ended 2 of its 3 seeds
# requesting maintenance of every asset at every step. This sweep tries two lower actor rates, same
# budget; benchmarks/maintenance_transfer.py picks one run on validation episodes (never the table's).
base: transfer_star_graph.yaml
training:
  name: transfer_star_graph_lr
tune:
  grid:
    algorithm.actor_lr: [1.0e-4, 3.0e-4]
    training.seed: [0, 1, 2]
