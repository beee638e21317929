# hsnac_small_layout_free.yaml with the observations' distances in units of 20 m (model.distance_scale_m)
# instead of the layout's largest shortest path. 20 m is the small preset's largest (20.04 m), so on the
# layout it trains on the features are as before; on the thesis preset (largest 56.7 m) a feature keeps
# its meaning in metres to walk, where the default would shrink every walk by 2.8x.
# docs/results/warehouse_transfer.md: the default's transferred pickers walk 8x as far as PDM's there.
base: hsnac_small_layout_free.yaml
model:
  distance_scale_m: 20.0
training:
  name: hsnac_small_layout_free_m20
