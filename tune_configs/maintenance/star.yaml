# Network maintenance, star topology (8 base stations behind 1 router), thesis 3.3.
# Fields of env.config: envs.maintenance.MaintenanceConfig.
env:
  name: maintenance
  config:
    topology: star
    num_assets: 9
    crew_limit: 2
    episode_length: 100
