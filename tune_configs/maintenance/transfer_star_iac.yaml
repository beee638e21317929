# Issue 19, the control of transfer_family.yaml: the same id-free local actor, IAC critic, rates,
# batches and budget (200 iterations = 800 episodes per seed), trained on the 9-asset star alone.
base: transfer_family.yaml
env:
  config: {topology: star, include_asset_id: false, family: null}
training:
  name: transfer_star_iac
