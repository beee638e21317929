# Warehouse order picking at the scale of thesis 4.6 (Table 4.1):
# 22 aisles x 2 faces x 29 bays = 1276 item locations, 16 AGVs, 8 pickers,
# 80 orders of on average 5 order-lines, 1:3 scale, 1.66 m/s, 5 s per step.
# Fields of env.config: envs.warehouse.WarehouseConfig (these are its defaults).
env:
  name: warehouse
  config:
    aisles: 22
    bays_per_side: 29
    cross_aisles: 4
    bay_width_m: 0.4
    aisle_width_m: 1.0
    rack_depth_m: 0.5
    cross_aisle_width_m: 1.0
    packing_stations: 4
    idle_spots: 4
    num_sectors: 22
    num_agvs: 16
    num_pickers: 8
    speed_mps: 1.66
    step_seconds: 5.0
    num_orders: 80
    mean_order_lines: 5.0
    max_order_lines: 12
    pick_seconds: 15.0
    delivery_seconds: 5.0
    time_limit_s: 7200.0
