#!/usr/bin/env bash
# Join a second Ray node (raylet) on this machine to the head started by start_head.sh.
#
#   cluster/join_node.sh [--num-cpus 1] [--name node2]
#
# The node authenticates with the same ~/.ray/auth_token (RAY_AUTH_MODE=token).
source "$(dirname "$0")/_common.sh"
NUM_CPUS=1
NAME=node2
while [ $# -gt 0 ]; do
  case "$1" in
    --num-cpus) NUM_CPUS="$2"; shift 2 ;;
    --name) NAME="$2"; shift 2 ;;
    *) echo "join_node.sh: unknown argument $1" >&2; exit 2 ;;
  esac
done
if [ ! -f "$STATE_DIR/address" ]; then
  echo "join_node.sh: no head recorded in $STATE_DIR; run cluster/start_head.sh first" >&2
  exit 1
fi
ADDRESS="$(cat "$STATE_DIR/address")"
PORT="${ADDRESS##*:}"
shopt -s nullglob
EXISTING=("$STATE_DIR"/node-*.pid)
COUNT=${#EXISTING[@]}
OFFSET=$((10 + 2 * COUNT))
setsid "$RAY" start --block --address="$ADDRESS" \
  --node-ip-address=127.0.0.1 --num-cpus="$NUM_CPUS" \
  --dashboard-agent-listen-port=$((PORT + OFFSET)) --metrics-export-port=$((PORT + OFFSET + 1)) \
  --disable-usage-stats >"$STATE_DIR/node-$NAME.log" 2>&1 &
PIDFILE="$STATE_DIR/node-$NAME.pid"
echo $! >"$PIDFILE"
if ! wait_for_nodes "$ADDRESS" $((COUNT + 2)) "${COOPMARL_CLUSTER_TIMEOUT:-90}" "$(cat "$PIDFILE")"; then
  echo "join_node.sh: node $NAME did not join; log: $STATE_DIR/node-$NAME.log" >&2
  tail -n 20 "$STATE_DIR/node-$NAME.log" >&2 || true
  exit 1
fi
