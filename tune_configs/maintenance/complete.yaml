# Network maintenance, complete topology (9 independent base stations), thesis 3.3.
# Fields of env.config: envs.maintenance.MaintenanceConfig.
env:
  name: maintenance
  config:
    topology: complete
    num_assets: 9
    crew_limit: 2
    episode_length: 100
