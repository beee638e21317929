# Warehouse order picking, small layout for tests and quick runs (thesis 4 mechanics).
# 4 aisles x 2 faces x 8 bays = 64 item locations, 4 AGVs, 2 pickers, 10 orders.
# Fields of env.config: envs.warehouse.WarehouseConfig.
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
