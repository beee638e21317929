# Table 3.6 at the thesis's budget, our tuned row: commMAAC (MAAC critic, attention actor over the
# neighbours' encodings, eq. 3.12-3.13), otherwise table36_3000.yaml.
base: table36_3000.yaml
model:
  critic: maac
  actor: comm
training:
  name: table36_3000_comm
tune:
  grid:
    model.critic: [maac]
    env.config.topology: [complete, star]
    training.seed: [0, 1, 2]
