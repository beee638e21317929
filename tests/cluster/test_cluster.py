"""cluster/: launcher YAML and KubeRay manifests name real fields; a real loopback cluster runs a sweep."""

import json
import os
import random
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

REPO = Path(__file__).resolve().parents[2]
CLUSTER = REPO / "cluster"


# ----------------------------------------------------------------- manifests
def test_ray_up_yaml_validates_against_rays_own_schema():
    import jsonschema
    import ray

    schema = json.loads((Path(ray.__file__).parent / "autoscaler" / "ray-schema.json").read_text())
    config = yaml.safe_load((CLUSTER / "ray-up.yaml").read_text())
    jsonschema.validate(config, schema)  # unknown top-level keys are rejected by the schema
    assert config["head_node_type"] in config["available_node_types"]
    assert all("RAY_AUTH_MODE=token" in cmd for cmd in config["head_start_ray_commands"][1:])
    assert all("RAY_AUTH_MODE=token" in cmd for cmd in config["worker_start_ray_commands"][1:])
    assert "/home/ray/.ray/auth_token" in config["file_mounts"]


# Field names of KubeRay's ray.io/v1 API (ray-operator/apis/ray/v1: RayClusterSpec,
# HeadGroupSpec, WorkerGroupSpec, RayJobSpec).
RAYCLUSTER_SPEC = {"rayVersion", "enableInTreeAutoscaling", "autoscalerOptions", "headServiceAnnotations",
                   "headGroupSpec", "workerGroupSpecs", "suspend", "managedBy", "gcsFaultToleranceOptions"}
HEAD_GROUP = {"serviceType", "headService", "enableIngress", "rayStartParams", "template", "headGroupServiceAnnotations"}
WORKER_GROUP = {"groupName", "replicas", "minReplicas", "maxReplicas", "idleTimeoutSeconds", "rayStartParams",
                "template", "scaleStrategy", "numOfHosts", "suspend"}
RAYJOB_SPEC = {"activeDeadlineSeconds", "backoffLimit", "rayClusterSpec", "submitterPodTemplate", "metadata",
               "clusterSelector", "submitterConfig", "managedBy", "deletionStrategy", "entrypoint", "runtimeEnvYAML",
               "jobId", "submissionMode", "entrypointResources", "entrypointNumCpus", "entrypointNumGpus",
               "ttlSecondsAfterFinished", "shutdownAfterJobFinishes", "suspend", "schedule"}
POD_SPEC = {"containers", "volumes", "restartPolicy", "nodeSelector", "tolerations", "serviceAccountName", "securityContext"}
CONTAINER = {"name", "image", "env", "resources", "volumeMounts", "ports", "command", "args", "securityContext"}


def check_cluster_spec(spec):
    assert set(spec) <= RAYCLUSTER_SPEC, set(spec) - RAYCLUSTER_SPEC
    assert spec["rayVersion"] == "2.60.1"
    groups = [spec["headGroupSpec"], *spec["workerGroupSpecs"]]
    assert set(spec["headGroupSpec"]) <= HEAD_GROUP
    for group in spec["workerGroupSpecs"]:
        assert set(group) <= WORKER_GROUP, set(group) - WORKER_GROUP
        assert group["minReplicas"] <= group["replicas"] <= group["maxReplicas"]
    for group in groups:
        assert all(isinstance(v, str) for v in group["rayStartParams"].values())  # KubeRay wants strings
        pod = group["template"]["spec"]
        assert set(pod) <= POD_SPEC
        for c in pod["containers"]:
            assert set(c) <= CONTAINER, set(c) - CONTAINER
            env = {e["name"]: e for e in c["env"]}
            assert env["RAY_AUTH_MODE"]["value"] == "token"
            assert env["RAY_AUTH_TOKEN"]["valueFrom"]["secretKeyRef"]["name"] == "coopmarl-ray-token"


def test_kuberay_manifests_parse_and_name_real_fields():
    docs = {p.name: yaml.safe_load(p.read_text()) for p in (CLUSTER / "kuberay").glob("*.yaml")}
    assert {"raycluster.yaml", "rayjob.yaml", "results-pvc.yaml"} <= set(docs)
    cluster, job = docs["raycluster.yaml"], docs["rayjob.yaml"]
    assert (cluster["apiVersion"], cluster["kind"]) == ("ray.io/v1", "RayCluster")
    assert (job["apiVersion"], job["kind"]) == ("ray.io/v1", "RayJob")
    check_cluster_spec(cluster["spec"])
    check_cluster_spec(job["spec"]["rayClusterSpec"])
    assert set(job["spec"]) <= RAYJOB_SPEC, set(job["spec"]) - RAYJOB_SPEC
    entry = job["spec"]["entrypoint"].split()
    assert entry[:2] == ["coopmarl", "tune"] and (REPO / entry[2]).is_file()


# --------------------------------------------------------------- real cluster
def free_base_port() -> int:
    """A base port P with P..P+4 and P+10..P+11 free (start_head.sh / join_node.sh offsets)."""
    for _ in range(50):
        base = random.randint(20000, 40000)
        ok = True
        for port in [*range(base, base + 5), base + 10, base + 11]:
            with socket.socket() as s:
                try:
                    s.bind(("127.0.0.1", port))
                except OSError:
                    ok = False
                    break
        if ok:
            return base
    raise RuntimeError("no free port range")


def small_sweep(tmp_path, trials=2, iterations=2):
    raw = {
        "env": {"name": "maintenance", "config": {"topology": "star"}},
        "algorithm": {"name": "a2c", "train_batch_size": 300},
        "model": {"critic": "iac", "actor_hidden": [16, 16], "critic_hidden": [16, 16]},
        "training": {"iterations": iterations, "checkpoint_every": 1, "output_dir": str(tmp_path / "results"),
                     "name": "cluster"},
        "tune": {"grid": {"training.seed": list(range(trials))}},
    }
    cfg = tmp_path / "sweep.yaml"
    cfg.write_text(yaml.safe_dump(raw))
    return cfg


WATCH_BOTH_BUSY = """
import sys, time
import ray
from ray._private.state import available_resources_per_node
ray.init(address=sys.argv[1], log_to_driver=False, logging_level="ERROR")
print("watching", flush=True)
while True:
    free = available_resources_per_node()
    if len(free) == 2 and all(r.get("CPU", 0.0) == 0.0 for r in free.values()):
        print("both nodes busy", flush=True)
        break
    time.sleep(0.2)
"""


def test_unreachable_address_fails_fast_with_exit_2(tmp_path):
    with socket.socket() as s:  # a port nothing listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    # Ray's own client retries an unreachable GCS for about two minutes here; ours gives up in seconds
    out = subprocess.run([sys.executable, "-m", "rllib_ext", "tune", str(small_sweep(tmp_path)),
                          "--address", f"127.0.0.1:{port}"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 2, out.stderr[-2000:]
    assert f"127.0.0.1:{port}" in out.stderr and "no Ray cluster reachable" in out.stderr
    out = subprocess.run([sys.executable, "-m", "rllib_ext", "tune", str(small_sweep(tmp_path)),
                          "--address", "nohostport"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and "HOST:PORT" in out.stderr


@pytest.mark.slow
def test_real_two_node_cluster_runs_a_sweep_and_stops(tmp_path):
    env = dict(os.environ, COOPMARL_CLUSTER_DIR=str(tmp_path / "cluster"), RAY=str(Path(sys.executable).parent / "ray"))
    base = free_base_port()

    def script(name, *args, timeout=180):
        return subprocess.run(["bash", str(CLUSTER / name), *args], capture_output=True, text=True, env=env,
                              timeout=timeout)

    started = script("start_head.sh", "--port", str(base), "--num-cpus", "1")
    try:
        assert started.returncode == 0, started.stdout + started.stderr
        assert "1 node(s), 1 CPUs" in started.stdout
        joined = script("join_node.sh", "--num-cpus", "1")
        assert joined.returncode == 0, joined.stdout + joined.stderr
        assert "2 node(s), 2 CPUs" in joined.stdout
        # A client that watches both raylets' free CPUs while the sweep runs.
        watcher = subprocess.Popen([sys.executable, "-c", WATCH_BOTH_BUSY, f"127.0.0.1:{base}"],
                                   env=dict(env, RAY_AUTH_MODE="token"),
                                   stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
        out = subprocess.run([sys.executable, "-m", "rllib_ext", "tune", str(small_sweep(tmp_path)), "--address",
                              f"127.0.0.1:{base}", "--json"], capture_output=True, text=True, timeout=400, env=env)
        watcher.terminate()
        watched = watcher.communicate(timeout=60)[0]
        assert out.returncode == 0, out.stderr[-3000:]
        summary = json.loads(out.stdout.strip().splitlines()[-1])
        assert summary["trials"] == 2 and summary["failed_trials"] == 0
        for result in Path(summary["experiment_dir"]).glob("*/result.json"):
            rows = [json.loads(line) for line in result.read_text().splitlines()]
            assert rows[-1]["training_iteration"] == 2
        # each node has 1 CPU and each trial needs 1: at some moment both raylets were busy
        assert "both nodes busy" in watched, watched
    finally:
        pids = [int(p.read_text()) for p in (tmp_path / "cluster").glob("*.pid")]
        stopped = script("stop.sh")
    assert stopped.returncode == 0, stopped.stderr
    assert "stopped head" in stopped.stdout and "stopped node-node2" in stopped.stdout
    for pgid in pids:  # nothing of either node's process group is left
        assert subprocess.run(["pgrep", "-g", str(pgid)], capture_output=True).returncode == 1
    assert not list((tmp_path / "cluster").glob("*.pid"))


def trial_rows(trial_dir: Path) -> list[dict]:
    rows = []
    for line in (trial_dir / "result.json").read_text().splitlines() if (trial_dir / "result.json").is_file() else []:
        try:
            rows.append(json.loads(line))
        except json.JSONDecodeError:
            break
    return rows


def node_processes(session: int) -> set[str]:
    return set(subprocess.run(["pgrep", "-s", str(session)], capture_output=True, text=True).stdout.split())


@pytest.mark.slow
def test_a_worker_node_sigkilled_mid_sweep_is_survived_by_retrying_its_trial(tmp_path):
    """Issue 17: a lost node ends no trial. The trial running on the second node when that node's whole
    process group is SIGKILLed is retried (training.max_trial_failures defaults to 1) from its checkpoint
    on the head, once the head's CPU is free, and the sweep finishes with every trial complete."""
    env = dict(os.environ, COOPMARL_CLUSTER_DIR=str(tmp_path / "cluster"), RAY=str(Path(sys.executable).parent / "ray"))
    base = free_base_port()
    iterations = 8

    def script(name, *args, timeout=180):
        return subprocess.run(["bash", str(CLUSTER / name), *args], capture_output=True, text=True, env=env,
                              timeout=timeout)

    started = script("start_head.sh", "--port", str(base), "--num-cpus", "1")
    driver = None
    try:
        assert started.returncode == 0, started.stdout + started.stderr
        joined = script("join_node.sh", "--num-cpus", "1")
        assert joined.returncode == 0, joined.stdout + joined.stderr
        # join_node.sh starts the node with setsid: its raylet and every worker it spawns share its session
        # (workers lead their own process groups, so the group alone is not the node)
        node_session = int((tmp_path / "cluster" / "node-node2.pid").read_text())
        exp_dir = tmp_path / "results" / "cluster"
        log = tmp_path / "driver.log"
        with open(log, "w") as out:
            driver = subprocess.Popen([sys.executable, "-m", "rllib_ext", "tune",
                                       str(small_sweep(tmp_path, iterations=iterations)),
                                       "--address", f"127.0.0.1:{base}", "--json"], stdout=out, stderr=subprocess.STDOUT,
                                      env=env)
        # wait for a trial whose process belongs to the second node and that has written a checkpoint
        victim, deadline = None, time.time() + 300
        while victim is None and time.time() < deadline:
            assert driver.poll() is None, log.read_text()[-3000:]
            on_node = node_processes(node_session)
            for trial in exp_dir.glob("*/params.json"):
                rows = trial_rows(trial.parent)
                if rows and str(rows[-1]["pid"]) in on_node and len(rows) < iterations - 2 \
                        and list(trial.parent.glob("checkpoint_*")):
                    victim = trial.parent
            time.sleep(0.3)
        assert victim is not None, "no trial ran on the second node with a checkpoint in time"
        killed_pids = {r["pid"] for r in trial_rows(victim)}
        for pid in node_processes(node_session):  # the node's raylet and every worker on it, without warning
            try:
                os.kill(int(pid), signal.SIGKILL)
            except ProcessLookupError:
                pass
        driver.wait(timeout=500)
        assert driver.returncode == 0, log.read_text()[-3000:]
    finally:
        if driver is not None and driver.poll() is None:
            driver.kill()
        stopped = script("stop.sh")
    assert stopped.returncode == 0, stopped.stderr
    summary = json.loads([line for line in log.read_text().splitlines() if line.startswith("{")][-1])
    assert summary["trials"] == 2 and summary["failed_trials"] == 0
    for trial in exp_dir.glob("*/params.json"):
        rows = trial_rows(trial.parent)
        assert {r["training_iteration"] for r in rows} == set(range(1, iterations + 1)), trial.parent.name
    rows = trial_rows(victim)
    after = [r for r in rows if r["pid"] not in killed_pids]
    assert after, "the killed trial reported nothing after the node died"
    # it continued from a checkpoint (not from iteration 1) in a new process on the surviving node
    assert after[0]["iterations_since_restore"] < after[0]["training_iteration"], after[0]["training_iteration"]
