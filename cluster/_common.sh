# Shared settings for the local-cluster scripts (sourced, not run).
# State (PIDs, logs, addresses) lives in COOPMARL_CLUSTER_DIR so that
# stop.sh stops exactly what start_head.sh / join_node.sh started and never
# touches another Ray on the same machine (no global `ray stop`).
set -euo pipefail
CLUSTER_SCRIPTS="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
REPO_ROOT="$(dirname "$CLUSTER_SCRIPTS")"
STATE_DIR="${COOPMARL_CLUSTER_DIR:-${TMPDIR:-/tmp}/coopmarl-cluster-$(id -u)}"
if [ -z "${RAY:-}" ]; then
  if [ -x "$REPO_ROOT/.venv/bin/ray" ]; then RAY="$REPO_ROOT/.venv/bin/ray"; else RAY="$(command -v ray)"; fi
fi
PYTHON="${PYTHON:-$(dirname "$RAY")/python}"
[ -x "$PYTHON" ] || PYTHON="$(command -v python3)"
# Ray 2.60 heads run with token authentication; every client and joining node
# must send the token from ~/.ray/auth_token, which Ray only does in token mode.
export RAY_AUTH_MODE=token
mkdir -p "$STATE_DIR"

# wait_for_nodes ADDRESS N TIMEOUT_S PID: poll until the cluster at ADDRESS has
# N alive nodes; give up early when the `ray start` process PID has exited.
wait_for_nodes() {
  "$PYTHON" - "$1" "$2" "$3" "$4" <<'PY'
import os, socket, sys, time
address, want, timeout, pid = sys.argv[1], int(sys.argv[2]), float(sys.argv[3]), int(sys.argv[4])

def alive(pid):
    try:
        os.kill(pid, 0)
    except OSError:
        return False
    return True

host, port = address.rsplit(":", 1)
deadline = time.time() + timeout
while True:  # first the GCS port, cheaply
    try:
        socket.create_connection((host, int(port)), timeout=1).close()
        break
    except OSError:
        if not alive(pid):
            sys.exit(f"`ray start` (pid {pid}) exited before {address} came up")
        if time.time() > deadline:
            sys.exit(f"no Ray GCS listening on {address} after {timeout:g}s")
        time.sleep(0.5)
import ray
ray.init(address=address, log_to_driver=False, logging_level="ERROR")
while True:
    nodes = [n for n in ray.nodes() if n["Alive"]]
    if len(nodes) >= want:
        cpus = ray.cluster_resources().get("CPU", 0)
        print(f"cluster {address}: {len(nodes)} node(s), {cpus:g} CPUs")
        break
    if not alive(pid):
        sys.exit(f"`ray start` (pid {pid}) exited before joining {address}")
    if time.time() > deadline:
        sys.exit(f"cluster {address}: {len(nodes)} of {want} nodes after {timeout:g}s")
    time.sleep(0.5)
PY
}
