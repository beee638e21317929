# Issue 19: the control for transfer_star_graph.yaml: the local actor (transfer_star.yaml, unchanged)
# on the same vector sampler, so that the graph actor's row differs from it in the actor only.
base: transfer_star.yaml
training:
  sampler: vector
  name: transfer_star_vector
