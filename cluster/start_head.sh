#!/usr/bin/env bash
# Start a local Ray head on loopback: token auth on, dashboard bound to 127.0.0.1.
#
#   cluster/start_head.sh [--port 6380] [--num-cpus 2]
#
# Prints the address to pass to `coopmarl tune --address` (and writes it to
# $COOPMARL_CLUSTER_DIR/address). Stop it with cluster/stop.sh.
source "$(dirname "$0")/_common.sh"
PORT=6380
NUM_CPUS=2
while [ $# -gt 0 ]; do
  case "$1" in
    --port) PORT="$2"; shift 2 ;;
    --num-cpus) NUM_CPUS="$2"; shift 2 ;;
    *) echo "start_head.sh: unknown argument $1" >&2; exit 2 ;;
  esac
done
if [ -f "$STATE_DIR/head.pid" ] && kill -0 "$(cat "$STATE_DIR/head.pid")" 2>/dev/null; then
  echo "start_head.sh: a head from $STATE_DIR is already running (pid $(cat "$STATE_DIR/head.pid")); run cluster/stop.sh" >&2
  exit 1
fi
# Fixed ports are offsets from --port so that two clusters on one machine
# (or one beside another user's Ray) do not collide; the rest Ray picks.
# Ray's socket paths must stay under 107 characters, so its temp dir is a short
# one under /tmp (recorded in $STATE_DIR/ray_temp), not inside $STATE_DIR.
RAY_TEMP="$(mktemp -d /tmp/cmray.XXXXXX)"
echo "$RAY_TEMP" >"$STATE_DIR/ray_temp"
# `--block` keeps `ray start` in the foreground as the parent of every Ray
# process of this node; setsid gives it its own process group, which stop.sh
# signals. The own `--temp-dir` keeps this cluster's session files apart.
setsid "$RAY" start --head --block \
  --node-ip-address=127.0.0.1 --port="$PORT" --num-cpus="$NUM_CPUS" \
  --dashboard-host=127.0.0.1 --dashboard-port=$((PORT + 1)) \
  --ray-client-server-port=$((PORT + 2)) --dashboard-agent-listen-port=$((PORT + 3)) \
  --metrics-export-port=$((PORT + 4)) --temp-dir="$RAY_TEMP" \
  --disable-usage-stats >"$STATE_DIR/head.log" 2>&1 &
PIDFILE="$STATE_DIR/head.pid"
echo $! >"$PIDFILE"
echo "127.0.0.1:$PORT" >"$STATE_DIR/address"
if ! wait_for_nodes "127.0.0.1:$PORT" 1 "${COOPMARL_CLUSTER_TIMEOUT:-90}" "$(cat "$PIDFILE")"; then
  echo "start_head.sh: the head did not come up; log: $STATE_DIR/head.log" >&2
  tail -n 20 "$STATE_DIR/head.log" >&2 || true
  exit 1
fi
echo "address: 127.0.0.1:$PORT   dashboard (when ray[default] is installed): http://127.0.0.1:$((PORT + 1))"
echo "clients: RAY_AUTH_MODE=token coopmarl tune CONFIG.yaml --address 127.0.0.1:$PORT"
