# HSNAC (thesis 4.5.2) at the thesis preset (tune_configs/warehouse/thesis.yaml, Table 4.1):
# 22 aisles x 2 faces x 29 bays = 1276 item locations in 22 sectors, 16 AGVs, 8 pickers, 80 orders of ~5 lines.
# A manager assigns each worker that needs a target a sector; the worker picks a masked target in it.
# Sections: env (envs.warehouse.WarehouseConfig), model (rllib_ext.warehouse_config.WarehouseModelSection),
# algorithm / training / tune (rllib_ext.training).
base: thesis.yaml  # the env section
# Learning settings (measured in docs/results/warehouse.md, section "HSNAC and SNAC that learn"):
# per-target action features + per-sector manager features, semi-MDP discount (gamma per 5 s step),
# PPO, each manager head rewarded with its own worker's reward. The thesis-literal setup is
#   --set model.action_features=false --set model.smdp_discount=false --set model.manager_reward=sum
#   --set algorithm.name=a2c --set algorithm.num_epochs=1
model:
  hierarchy: hsnac
  manager_hidden: [128, 128, 128]
  worker_hidden: [64, 64]
  critic_hidden: [64, 64]
  mask_manager: true
  manager_reward: worker
  distance_bias: true
  action_features: true
  smdp_discount: true
  action_scorer_hidden: 8  # the dense layout scores all 1,284 targets: keep it small (learner cost)
algorithm:
  name: ppo
  gamma: 0.99  # per warehouse step (smdp_discount)
  gae_lambda: 0.95
  actor_lr: 2.0e-3  # 3e-3 (the small presets') collapsed to deterministic, deadlocking workers here
  critic_lr: 1.0e-3
  entropy_coeff: 0.03
  grad_clip: 1.0
  train_batch_size: 2000
  minibatch_size: 500
  num_epochs: 3
training:
  iterations: 200  # the measured run stopped at 101 (62 min)
  seed: 0
  num_env_runners: 0
  checkpoint_every: 10
  keep_checkpoints: 2
  checkpoint_metric: env_runners/picker_pick_rate
