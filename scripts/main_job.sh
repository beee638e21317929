#!/usr/bin/env bash
# The main job on its embedded default: a small convMAAC sweep on the star network
# (tune_configs/maintenance/quickstart.yaml), then the best checkpoint evaluated on
# 100 episodes beside the corrective and preventive heuristics.
# Results: results/quickstart/ (TensorBoard logs, checkpoints, progress.csv per trial).
set -euo pipefail
cd "$(dirname "$0")/.."
CONFIG=${1:-tune_configs/maintenance/quickstart.yaml}
summary=$(.venv/bin/coopmarl tune "$CONFIG" --set "training.name=quickstart-$(date +%Y%m%d-%H%M%S)" --json | tail -n 1)
echo "$summary"
checkpoint=$(printf '%s' "$summary" | .venv/bin/python -c "import json,sys; print(json.load(sys.stdin)['best_checkpoint'])")
.venv/bin/coopmarl evaluate "$checkpoint" --episodes 100
