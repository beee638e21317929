# hsnac_thesis_fast_latefloor.yaml with a tenth of the floor's weight (issue 20). With coefficient 1.0
# (33x the entropy bonus of 0.03 on every decision below the floor) the runs continued from iteration 200
# fell from 122-126 to 112-116 lines/h in the training episodes within 40-50 iterations, the level the floor
# of 0.1 from the start held (docs/results/warehouse.md, Parts 4-5). Here a decision below 0.05 nats pays
# 0.1 x its shortfall, about 3x the bonus. Set once, from those training curves, and not tuned; 300 more
# iterations (500 in all), what fits the session.
base: hsnac_thesis_fast_latefloor.yaml
algorithm:
  entropy_floor_coeff: 0.1
training:
  iterations: 300
