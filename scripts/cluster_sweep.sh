#!/usr/bin/env bash
# A small real sweep on a local 2-core Ray cluster, end to end:
#   start a loopback head (token auth) -> coopmarl tune --address -> export the best
#   policy -> infer it without Ray -> plot the curves -> stop the cluster.
#
#   bash scripts/cluster_sweep.sh [CONFIG.yaml] [--set key=value ...]
#
# Default config: tune_configs/maintenance/convmaac_star.yaml shortened with
# training.iterations=$ITERATIONS (default 5) and a 2-seed grid. Output in $OUT
# (default results/cluster_sweep).
set -euo pipefail
cd "$(dirname "$0")/.."
CONFIG="${1:-tune_configs/maintenance/convmaac_star.yaml}"
[ $# -gt 0 ] && shift
OUT="${OUT:-results/cluster_sweep}"
ITERATIONS="${ITERATIONS:-5}"
PORT="${PORT:-6380}"
COOPMARL="${COOPMARL:-.venv/bin/coopmarl}"
PYTHON="${PYTHON:-.venv/bin/python}"
mkdir -p "$OUT" && OUT="$(cd "$OUT" && pwd)"
export COOPMARL_CLUSTER_DIR="${COOPMARL_CLUSTER_DIR:-$OUT/cluster}"
mkdir -p "$OUT"
start=$(date +%s)
bash cluster/start_head.sh --port "$PORT" --num-cpus 2
trap 'bash cluster/stop.sh' EXIT
"$COOPMARL" tune "$CONFIG" --address "127.0.0.1:$PORT" --json \
  --set training.iterations="$ITERATIONS" --set training.output_dir="$OUT" --set training.name=sweep \
  --set 'tune.grid={training.seed: [0, 1]}' "$@" | tail -n 1 > "$OUT/tune.json"
BEST=$("$PYTHON" -c "import json; print(json.load(open('$OUT/tune.json'))['best_checkpoint'])")
EXP=$("$PYTHON" -c "import json; print(json.load(open('$OUT/tune.json'))['experiment_dir'])")
rm -rf "$OUT/policy"
"$COOPMARL" export "$BEST" "$OUT/policy"
"$COOPMARL" infer "$OUT/policy" --episodes 20 --quiet | tee "$OUT/infer.txt"
"$COOPMARL" plot "$EXP" --out "$OUT/curves.png"
echo "done in $(( $(date +%s) - start )) s: $OUT/tune.json, $OUT/policy/, $OUT/infer.txt, $OUT/curves.png (+ curves.md)"
