# Issue 19: the local actor trained on the 9-asset complete network itself (transfer_star.yaml's knobs
# and budget): the transfer table's target-trained row for the complete-9 column.
base: transfer_star.yaml
env:
  config: {topology: complete, include_asset_id: false}
training:
  name: transfer_complete
