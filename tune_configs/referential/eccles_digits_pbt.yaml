# Population-based training of the Eccles entropy terms on the 8x8 digits (thesis 5.3,
# Fig. 5.11 hand-designs this schedule): a population of 4 seeds, |M| = 20; every 20 epochs
# the bottom quarter by validation accuracy (never test) copies a top-quarter trial's
# speaker and listener (weights and Adam state) and continues with its entropy weights,
# mutated. The schedule PBT found is in results/eccles_digits_pbt/pbt_policy_*.txt;
#   coopmarl tune tune_configs/referential/eccles_digits_pbt.yaml
#   coopmarl replay results/eccles_digits_pbt --trial best      # replays the best trial's schedule
base: eccles_digits.yaml
training:
  name: eccles_digits_pbt
tune:
  grid:
    env.config.num_messages: [20]
    training.seed: [0, 1, 2, 3]
  scheduler:
    name: pbt
    perturbation_interval: 20
    quantile: 0.25
    mutations:
      algorithm.entropy_weight: {loguniform: [4.0, 64.0]}          # lambda, the batch-marginal entropy term
      algorithm.entropy_target_weight: {uniform: [0.0, 0.6]}       # beta, the per-sample entropy target
      algorithm.listener_entropy_coeff: {loguniform: [0.02, 0.5]}
  search: {name: random, seed: 0}
  metric: comm/validation_accuracy
  mode: max
