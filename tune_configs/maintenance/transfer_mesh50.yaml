# Issue 19: the local actor trained on the 50-asset custom mesh of benchmarks/maintenance_transfer.py
# (2 cores, 8 ring-linked aggregation routers, 40 base stations; 11 crews), the transfer table's
# target-trained row for that column. transfer_tree100_whole.yaml's setting: vector sampler, one
# gradient step per 400-env-step batch, 750 iterations = 3,000 episodes.
base: transfer_tree100_whole.yaml
env:
  config:
    topology: custom
    num_assets: 50
    crew_limit: 11
    include_asset_id: false
    dependencies: [[2, 0], [3, 1], [4, 0], [5, 1], [6, 0], [7, 1], [8, 0], [9, 1],
                   [10, 2], [11, 2], [12, 2], [13, 2], [14, 2], [15, 3], [16, 3], [17, 3], [18, 3], [19, 3],
                   [20, 4], [21, 4], [22, 4], [23, 4], [24, 4], [25, 5], [26, 5], [27, 5], [28, 5], [29, 5],
                   [30, 6], [31, 6], [32, 6], [33, 6], [34, 6], [35, 7], [36, 7], [37, 7], [38, 7], [39, 7],
                   [40, 8], [41, 8], [42, 8], [43, 8], [44, 8], [45, 9], [46, 9], [47, 9], [48, 9], [49, 9]]
    network_edges: [[2, 0], [3, 1], [4, 0], [5, 1], [6, 0], [7, 1], [8, 0], [9, 1], [10, 2], [11, 2],
                    [12, 2], [13, 2], [14, 2], [15, 3], [16, 3], [17, 3], [18, 3], [19, 3], [20, 4], [21, 4],
                    [22, 4], [23, 4], [24, 4], [25, 5], [26, 5], [27, 5], [28, 5], [29, 5], [30, 6], [31, 6],
                    [32, 6], [33, 6], [34, 6], [35, 7], [36, 7], [37, 7], [38, 7], [39, 7], [40, 8], [41, 8],
                    [42, 8], [43, 8], [44, 8], [45, 9], [46, 9], [47, 9], [48, 9], [49, 9], [2, 3], [3, 4],
                    [4, 5], [5, 6], [6, 7], [7, 8], [8, 9], [9, 2], [0, 1]]
training:
  name: transfer_mesh50
