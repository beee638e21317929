#!/usr/bin/env bash
# Stop the nodes that start_head.sh / join_node.sh started (from their PID
# files in $COOPMARL_CLUSTER_DIR) and nothing else: each node's process group
# gets SIGTERM, then SIGKILL after a grace period.
source "$(dirname "$0")/_common.sh"
GRACE="${COOPMARL_CLUSTER_GRACE:-15}"
stop_group() {  # PIDFILE
  local pid
  pid="$(cat "$1")"
  if kill -0 "$pid" 2>/dev/null; then
    kill -TERM -- "-$pid" 2>/dev/null || true
    for _ in $(seq 1 $((GRACE * 4))); do
      pgrep -g "$pid" >/dev/null 2>&1 || break
      sleep 0.25
    done
    if pgrep -g "$pid" >/dev/null 2>&1; then
      kill -KILL -- "-$pid" 2>/dev/null || true
      for _ in $(seq 1 40); do  # until the killed processes are reaped
        pgrep -g "$pid" >/dev/null 2>&1 || break
        sleep 0.25
      done
    fi
    echo "stopped $(basename "$1" .pid) (process group $pid)"
  fi
  rm -f "$1"
}
shopt -s nullglob
for f in "$STATE_DIR"/node-*.pid; do stop_group "$f"; done   # workers first, then the head
[ -f "$STATE_DIR/head.pid" ] && stop_group "$STATE_DIR/head.pid"
rm -f "$STATE_DIR/address"
if [ -f "$STATE_DIR/ray_temp" ]; then  # the head's session files (logs are in $STATE_DIR/*.log too)
  rm -rf "$(cat "$STATE_DIR/ray_temp")"
  rm -f "$STATE_DIR/ray_temp"
fi
