# SNAC (thesis 4.6 baseline: HSNAC's worker networks, no manager) on the small warehouse (tune_configs/warehouse/small.yaml):
# 4 aisles x 2 faces x 8 bays = 64 item locations in 4 sectors, 4 AGVs, 2 pickers, 10 orders.
# No manager: each worker picks a masked target over the whole warehouse.
# Sections: env (envs.warehouse.WarehouseConfig), model (rllib_ext.warehouse_config.WarehouseModelSection),
# algorithm / training / tune (rllib_ext.training).
env:
  name: warehouse
  config:
    aisles: 4
    bays_per_side: 8
    cross_aisles: 2
    bay_width_m: 1.0
    rack_depth_m: 1.0
    num_sectors: 4
    packing_stations: 2
    idle_spots: 2
    num_agvs: 4
    num_pickers: 2
    num_orders: 10
    mean_order_lines: 3.0
    max_order_lines: 6
    time_limit_s: 3600.0
model:
  hierarchy: snac
  manager_hidden: [128, 128, 128]
  worker_hidden: [64, 64]
  critic_hidden: [64, 64]
  mask_manager: true
  manager_reward: sum
  distance_bias: true
algorithm:
  name: a2c
  gamma: 0.999  # per decision (macro-action), not per 5 s step: see docs/results/warehouse.md
  gae_lambda: 0.95
  actor_lr: 3.0e-4
  critic_lr: 1.0e-3
  entropy_coeff: 0.01
  grad_clip: 1.0
  train_batch_size: 500
training:
  iterations: 240
  seed: 0
  num_env_runners: 0
  checkpoint_every: 10
  keep_checkpoints: 2
  checkpoint_metric: env_runners/picker_pick_rate
