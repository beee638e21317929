"""Raw speed of the maintenance simulator: steps/s and cost per asset-step.

For N = 9, 100 and 1000 assets (``tree`` topology beyond the presets, so the
dependency pass is exercised) it times ``MaintenanceCore.step`` with uniformly
random valid actions on one core, and, as the reference measured in the same
run, a plain per-asset Python loop implementing the same model. It prints
steps/s, microseconds per asset-step, the vectorised speed-up over the loop
and the N=1000 / N=100 per-asset-cost ratio (target <= 1.5), plus the
PettingZoo wrapper's steps/s at N = 9.

    python benchmarks/maintenance_speed.py
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from envs.maintenance import MaintenanceConfig, MaintenanceCore, parallel_env
from envs.maintenance.core import ACTION_OPS


class LoopReference:
    """The same dynamics written asset by asset with Python loops (reference only)."""

    def __init__(self, config: MaintenanceConfig, seed: int = 0):
        self.c = config
        self.core = MaintenanceCore(config)  # for graphs and costs only
        self.rng = np.random.default_rng(seed)
        n = config.num_assets
        self.rul = [[self.rng.uniform(config.rul_init_low, config.rul_init_high) for _ in range(2)] for _ in range(n)]
        self.rep = [[0, 0] for _ in range(n)]
        self.failed = [[False, False] for _ in range(n)]
        self.parent = {int(a): int(b) for a, b in config_dependencies(self.core)}
        self.order = np.argsort([self._depth(i) for i in range(n)]).tolist()

    def _depth(self, i: int) -> int:
        d = 0
        while i in self.parent:
            i = self.parent[i]
            d += 1
        return d

    def step(self, actions) -> float:
        c, rng, n = self.c, self.rng, self.c.num_assets
        req = [i for i in range(n) if actions[i] != 0]
        served = set(req if len(req) <= c.crew_limit else rng.choice(req, c.crew_limit, replace=False).tolist())
        cost = 0.0
        for i in range(n):
            if actions[i]:
                cost += c.action_costs[actions[i]]
            if i in served:
                for k in range(2):
                    op = ACTION_OPS[actions[i]][k]
                    if op == 1:
                        self.rul[i][k] = rng.uniform(c.rul_init_low, c.rul_init_high)
                        self.rep[i][k] = 0
                        self.failed[i][k] = False
                    elif op == 2:
                        self.rep[i][k] += 1
                        self.rul[i][k] += c.repair_base ** self.rep[i][k] * (c.rul_nominal - self.rul[i][k])
                        self.failed[i][k] = False
        w0 = self.core._wear0
        up = [True] * n
        for i in range(n):
            for k in range(2):
                if self.failed[i][k]:
                    up[i] = False
                    continue
                age = 1.0 - min(max(self.rul[i][k] / c.rul_nominal, 0.0), 1.0)
                r = self.rul[i][k] - rng.gamma(c.wear_shape, w0 / c.wear_shape) * (1 + c.wear_acceleration * age)
                cond = min(max(r / c.rul_nominal, 0.0), 1.0)
                if r <= 0 or rng.random() < c.hazard_max * (1 - cond) ** c.hazard_power:
                    self.failed[i][k], self.rul[i][k], up[i] = True, 0.0, False
                else:
                    self.rul[i][k] = r
        usable = up[:]
        for i in self.order:
            if i in self.parent and not usable[self.parent[i]]:
                usable[i] = False
        noise = [[self.rul[i][k] / c.rul_nominal + rng.normal(0, c.sensor_noise) for k in range(2)] for i in range(n)]
        del noise
        return -cost - (n - sum(usable))


def config_dependencies(core: MaintenanceCore):
    return core.dependency_edges.T.tolist()


def time_steps(step, n_assets: int, seconds: float, rng) -> tuple[float, int]:
    """Steps per second of ``step`` over about ``seconds`` (100 episodes' worth of actions cycled)."""
    actions = rng.integers(0, 7, size=(256, n_assets))
    steps = 0
    start = time.perf_counter()
    while True:
        for _ in range(50):
            step(actions[steps % 256])
            steps += 1
        elapsed = time.perf_counter() - start
        if elapsed >= seconds:
            return steps / elapsed, steps


def bench_core(n: int, seconds: float) -> float:
    topology = "complete" if n == 9 else "tree"
    core = MaintenanceCore(MaintenanceConfig(topology=topology, num_assets=n, episode_length=10**9))
    core.reset(0)
    return time_steps(core.step, n, seconds, np.random.default_rng(1))[0]


def bench_loop(n: int, seconds: float) -> float:
    topology = "complete" if n == 9 else "tree"
    ref = LoopReference(MaintenanceConfig(topology=topology, num_assets=n), seed=0)
    return time_steps(ref.step, n, seconds, np.random.default_rng(1))[0]


def bench_wrapper(seconds: float) -> float:
    env = parallel_env(episode_length=100)
    rng = np.random.default_rng(2)
    env.reset(seed=0)
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        if not env.agents:
            env.reset()
        env.step({a: int(x) for a, x in zip(env.agents, rng.integers(0, 7, size=len(env.agents)))})
        steps += 1
    return steps / (time.perf_counter() - start)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=2.0, help="timing window per measurement")
    args = parser.parse_args()
    print("| assets N | core steps/s | us per asset-step | loop reference steps/s | speed-up vs loop |")
    print("|---|---|---|---|---|")
    per_asset = {}
    for n in (9, 100, 1000):
        sps = bench_core(n, args.seconds)
        ref = bench_loop(n, args.seconds / 2)
        per_asset[n] = 1e6 / (sps * n)
        print(f"| {n} | {sps:,.0f} | {per_asset[n]:.3f} | {ref:,.0f} | {sps / ref:.1f}x |")
    print(f"\nper-asset-step cost ratio N=1000 / N=100: {per_asset[1000] / per_asset[100]:.2f} (target <= 1.5)")
    print(f"PettingZoo ParallelEnv wrapper, N=9: {bench_wrapper(args.seconds):,.0f} steps/s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
