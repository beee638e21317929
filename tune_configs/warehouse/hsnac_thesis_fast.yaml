# hsnac_thesis.yaml (HSNAC at the thesis preset, Table 4.1) on the fast training path of issue 16:
# workers see one slot per legal target (model.target_layout: legal, the same policy as the dense
# layout: tests/rllib/test_warehouse_env_modules.py) and 8 warehouses are sampled in lockstep by the
# vector sampler (whose 8 warehouses build their observations in one pass, envs/warehouse/vector.py).
# About 3.7x the stock path's warehouse steps sampled and trained per second
# (docs/results/vector_sampling.md, warehouse_run7.json; 3.4x in warehouse_run4.json, before that view).
base: hsnac_thesis.yaml
model:
  target_layout: legal
  action_scorer_hidden: 8  # kept from hsnac_thesis.yaml (the scorer now runs on the legal targets only)
training:
  sampler: vector
  num_envs_per_env_runner: 8
  iterations: 300
