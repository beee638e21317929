# Table 3.6 at the thesis's budget, the thesis's row: commMAAC (attention actor over the neighbours'
# encodings, eq. 3.12-3.13, then the 2-layer LSTM; MAAC critic with its LSTM); otherwise
# table36_3000_thesis.yaml.
base: table36_3000_thesis.yaml
model:
  critic: maac
  actor: comm
training:
  name: table36_3000_thesis_comm
tune:
  grid:
    model.critic: [maac]
    env.config.topology: [complete, star]
    training.seed: [0, 1, 2]
