# Communication Carousel (thesis 5.2.3) on the 8x8 digits: 4 pairs, one
# rotation, then back to the original partner. Table 5.1 uses E = 75000; this
# is scaled down for a 2-core machine.
env:
  name: carousel
  config:
    dataset: digits
    split: train
    num_messages: 20
    num_pairs: 4
    episodes_per_partner: 2000
    rotations: 1
    rotation: cyclic
    eval_batch_size: 1000
