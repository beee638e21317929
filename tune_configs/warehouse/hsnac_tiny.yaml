# A tiny HSNAC run for tests: small warehouse with 4 orders, 2 sectors, narrow networks, 2 iterations.
env:
  name: warehouse
  config: {aisles: 2, bays_per_side: 4, cross_aisles: 2, bay_width_m: 1.0, rack_depth_m: 1.0, num_sectors: 2,
           packing_stations: 1, idle_spots: 1, num_agvs: 2, num_pickers: 1, num_orders: 4,
           mean_order_lines: 2.0, max_order_lines: 3, time_limit_s: 1800.0}
model: {hierarchy: hsnac, manager_hidden: [32, 32, 32], worker_hidden: [16, 16], critic_hidden: [16, 16]}
algorithm: {name: a2c, gae_lambda: 0.95, train_batch_size: 200}
training: {iterations: 2, checkpoint_every: 1, keep_checkpoints: 1, checkpoint_metric: env_runners/picker_pick_rate}
