# hsnac_thesis_layout_free_m20.yaml started from the weights of the layout-free HSNAC trained on the
# small preset (hsnac_small_layout_free_m20.yaml, its checkpoint chosen on small-preset validation
# episodes; committed in docs/results/warehouse/from_small/init/): train small, fine-tune on the
# large warehouse. The actors (per-target scorer, distance bias, per-sector scorer) take every weight;
# the critics read the layout-sized observation, so their first layers start fresh
# (training.init_from_mismatch: fresh). One trial per starting checkpoint and seed:
#   for S in 0 1 2; do I=$(ls -d docs/results/warehouse/from_small/init/seed${S}_it*); \
#     coopmarl train tune_configs/warehouse/hsnac_thesis_from_small_m20.yaml --set training.seed=$S \
#     --set training.init_from=$I --set training.name=hsnac_thesis_from_small_m20_s$S & done
#   docs/results/warehouse_transfer.md, section "Fine-tuned on the thesis preset"
base: hsnac_thesis_layout_free_m20.yaml
training:
  init_from: docs/results/warehouse/from_small/init/seed0_it300
  init_from_mismatch: fresh
  name: hsnac_thesis_from_small_m20
