# Communication Carousel (thesis 5.2.3), single-head baseline: 4 pairs of
# independent Eccles REINFORCE agents; E episodes with the first partner, one
# rotation, then back to the original partner for E more. One episode = one game
# per pair; each gradient step plays 32 episodes. Scaled from Table 5.1
# (E = 75,000) to E = 9,600 (300 gradient steps per phase) on the 8x8 digits.
#   coopmarl train tune_configs/carousel/eccles_single_head.yaml
# Per iteration: comm/train_reward (reward with the current partner),
# comm/train_reward_per_pair, comm/phase; at episodes 0, E, 2E, 3E the pairwise
# reward matrix of all speaker x listener pairings (comm/pairwise_reward and a
# PNG heatmap pairwise_episode_*.png in the trial directory).
env:
  name: carousel
  config:
    dataset: digits
    split: train
    num_messages: 20
    num_pairs: 4
    episodes_per_partner: 9600   # a multiple of algorithm.batch_size
    rotations: 1
    rotation: cyclic
    eval_batch_size: 1000
algorithm:
  name: eccles
  batch_size: 32
  updates_per_iteration: 50      # 1,600 episodes per iteration: 24 iterations = 3 E
  eval_games: 500
  pairwise_games: 100            # thesis Fig. 5.6: 100 episodes per pairing
model:
  head_hidden: 256
  multi_head: false
training:
  iterations: 24
  seed: 0
  num_env_runners: 0
  checkpoint_every: 6
  keep_checkpoints: 2
  checkpoint_metric: training_iteration
