# Issue 19's warehouse stretch: an HSNAC manager and workers trained on the small warehouse
# (tune_configs/warehouse/small.yaml: 4 aisles, 4 AGVs, 2 pickers, 4 sectors) and run, without
# retraining, on the thesis preset (thesis.yaml: 22 aisles, 16 AGVs, 8 pickers, 22 sectors).
# model.layout_free: the actors read only the per-target action features (workers) and the
# per-sector features (manager); the FC trunks over the layout-sized observation feed the critics
# alone, so the exported artefact runs on any layout (`coopmarl infer ARTEFACT thesis.yaml`).
# Otherwise hsnac_small.yaml's learning settings, on the vector sampler with the legal-target
# layout (the same decision process, smaller batches), 3 seeds.
#   coopmarl tune tune_configs/warehouse/hsnac_small_layout_free.yaml
#   python benchmarks/warehouse_transfer.py ...   (docs/results/warehouse_transfer.md)
base: hsnac_small.yaml
model:
  layout_free: true
  target_layout: legal
training:
  sampler: vector
  num_envs_per_env_runner: 8
  iterations: 300
  checkpoint_every: 10
  keep_checkpoints: 30
  name: hsnac_small_layout_free
tune:
  grid:
    training.seed: [0, 1, 2]
  max_concurrent_trials: 2
