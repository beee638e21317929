# The hand-designed entropy schedule of thesis 5.3.2 (Fig. 5.11) and its neighbours on the
# 8x8 digits, |M| = 20, 3 seeds each: lambda(t) = 32 max(1 - t/c, 0) with c in {100, 120, 150}
# epochs of 200 (120 keeps the author's ratio, 300 of 500). "Our tuned schedule" is the c with
# the best mean final validation accuracy (never test): benchmarks/referential_pbt.py.
#   coopmarl tune tune_configs/referential/eccles_digits_schedules.yaml
base: eccles_digits_scheduled.yaml
training:
  name: eccles_digits_schedules
tune:
  grid:
    env.config.num_messages: [20]
    algorithm.entropy_schedule_epochs: [100, 120, 150]
    training.seed: [0, 1, 2]
