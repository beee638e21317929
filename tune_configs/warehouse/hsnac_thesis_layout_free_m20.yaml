# The layout-free HSNAC of hsnac_small_layout_free_m20.yaml (actors over per-target and per-sector
# features only, distances in 20 m units), trained on the thesis preset itself from scratch with
# hsnac_thesis_fast.yaml's learning settings: the control for hsnac_thesis_from_small_m20.yaml, which
# starts the same networks from the small preset's weights. 100 iterations (200,000 env steps), 3 seeds.
#   coopmarl tune tune_configs/warehouse/hsnac_thesis_layout_free_m20.yaml
#   docs/results/warehouse_transfer.md, section "Fine-tuned on the thesis preset"
base: hsnac_thesis_fast.yaml
model:
  layout_free: true
  distance_scale_m: 20.0
  action_scorer_hidden: 32  # the small preset's (the default), so that its weights fit
training:
  iterations: 100
  checkpoint_every: 10
  keep_checkpoints: 30
  name: hsnac_thesis_layout_free_m20
tune:
  grid:
    training.seed: [0, 1, 2]
  max_concurrent_trials: 2
