"""Maintenance training throughput by sampler, side by side in one process (issue 16).

Rows (all convMAAC A2C on the 9-asset star unless said (``--critic`` picks the per_agent and vector
rows' critic: ``iac`` runs IAC on both paths), the same batch and
the same per-agent minibatch, one after the other in this process):

* ``per_agent``: our per-agent path through RLlib's stock MultiAgentEnvRunner
  (``training.sampler: rllib``, one RLlib agent per asset);
* ``stock_ppo``: RLlib's stock PPO with its default MLP on the local observation
  (the reference the issue names);
* ``joint_rllib``: the joint view through RLlib's stock SingleAgentEnvRunner;
* ``vector``: ``training.sampler: vector`` (VectorEnvRunner, per-agent semantics);
* ``simulator``: ``MaintenanceCore.step`` alone with uniformly random actions drawn in advance, no
  policy and no learning (the raw simulator; ``--seconds`` of it);
* ``vector_view``: ``MaintenanceVectorEnv`` with ``--num-envs`` copies, the same random actions,
  copies reset when they end, no policy and no learning (what the vector sampler steps);
* ``plain_torch``: a CleanRL-style loop with no RLlib at all: the same numpy
  vector view, the same module class, the same A2C update (GAE lambda 0,
  advantages standardised, separate Adam optimisers, global-norm clip, the
  same minibatches, the learner's fused Adam), written top to bottom in this file.

Every row runs in this one process with ``--torch-threads`` intra-op threads (default 1: what a
Tune trial gets, as Ray sets ``OMP_NUM_THREADS`` to the CPUs of a one-CPU trial actor, so what
``coopmarl train`` and ``coopmarl tune`` run). Runs before 2026-12-25 had no such switch and ran at
torch's default, one thread per core (2 here).

Printed: env steps sampled and trained per wall-clock second per row, and the
ratios vector / per_agent, vector / stock_ppo and vector / plain_torch.

    .venv/bin/python benchmarks/vector_sampling.py --iterations 5 --num-envs 16 --batch 1600
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
import torch
from ray.rllib.core.columns import Columns

import rllib_ext.training as tr
from envs.maintenance import MaintenanceConfig
from envs.maintenance.vector import MaintenanceVectorEnv
from rllib_ext.experiment import validate
from rllib_ext.learners import adam
from rllib_ext.maintenance.builder import model_config
from rllib_ext.maintenance.modules import JointMaintenanceActorCritic

N_ASSETS = 9
ROWS = ("per_agent", "stock_ppo", "joint_rllib", "vector", "plain_torch", "simulator", "vector_view")


def experiment(batch: int, num_envs: int, sampler: str, view: str, minibatch_agent_steps: int, critic="convmaac"):
    raw = {
        "env": {"name": "maintenance", "config": {"topology": "star"}},
        "algorithm": {
            "name": "a2c",
            "train_batch_size": batch,
            "actor_lr": 1e-3,
            "critic_lr": 3e-3,
            "minibatch_size": minibatch_agent_steps if view == "per_agent" else -(-minibatch_agent_steps // N_ASSETS),
        },
        "model": {"critic": critic},
        "training": {"num_envs_per_env_runner": num_envs, "agent_view": view, "sampler": sampler},
    }
    return validate(raw)


def stock_ppo_config(batch: int, num_envs: int):
    from ray.rllib.algorithms.ppo import PPOConfig

    from rllib_ext.maintenance.env import register

    return (
        PPOConfig()
        .environment(register(), env_config={"topology": "star", "local_only": True, "reward_scale": 1 / 9})
        .env_runners(num_env_runners=0, num_envs_per_env_runner=num_envs)
        .multi_agent(policies={"shared"}, policy_mapping_fn=lambda aid, *a, **k: "shared")
        .training(train_batch_size_per_learner=batch, minibatch_size=batch, num_epochs=1)
        .debugging(seed=0)
    )


def measure_rllib(config, iterations: int, warmup: int = 1) -> float:
    algo = config.build_algo()
    try:
        for _ in range(warmup):
            algo.train()
        start = time.perf_counter()
        steps0 = algo.metrics.peek(("env_runners", "num_env_steps_sampled_lifetime"), default=0)
        for _ in range(iterations):
            result = algo.train()
        elapsed = time.perf_counter() - start
        steps = result["env_runners"]["num_env_steps_sampled_lifetime"] - steps0
    finally:
        algo.stop()
    return steps / elapsed


# ------------------------------------------------------------------ the environment alone
def simulator(seconds: float) -> float:
    """Env steps / s of the raw ``MaintenanceCore`` on the star, random actions (drawn beforehand)."""
    from maintenance_speed import time_steps  # benchmarks/ is on sys.path when run as a script

    from envs.maintenance import MaintenanceCore

    core = MaintenanceCore(MaintenanceConfig(topology="star"))
    core.reset(seed=0)

    def step(a: np.ndarray) -> None:
        if core.t >= core.config.episode_length:
            core.reset()
        core.step(a)

    return time_steps(step, N_ASSETS, seconds, np.random.default_rng(0))[0]


def vector_view(seconds: float, num_envs: int) -> float:
    """Env steps / s (all copies counted) of ``num_envs`` vector-view copies, random actions, no policy."""
    from maintenance_speed import time_steps

    venv = MaintenanceVectorEnv(
        MaintenanceConfig(topology="star"), num_envs, reward_scale=1 / N_ASSETS, time_limit_terminates=True
    )
    venv.reset(list(range(num_envs)))

    def step(a: np.ndarray) -> None:
        _, _, terminated, truncated, _ = venv.step(a.reshape(num_envs, N_ASSETS))
        for k in np.flatnonzero(terminated | truncated):
            venv.reset_one(int(k))

    return num_envs * time_steps(step, num_envs * N_ASSETS, seconds, np.random.default_rng(0))[0]


# ------------------------------------------------------------------ the plain-torch reference
def plain_torch(
    batch: int, num_envs: int, iterations: int, minibatch_agent_steps: int, seed: int = 0, warmup: int = 1
) -> float:
    """A2C written out (CleanRL style) on the same vector view and module class; env steps / s."""
    torch.manual_seed(seed)
    exp = experiment(batch, num_envs, "vector", "per_agent", minibatch_agent_steps)
    algo, _, _ = tr.sections(exp)
    # episodes end terminated at the time limit, as the vector sampler's per-agent semantics end them
    venv = MaintenanceVectorEnv(
        MaintenanceConfig(topology="star"), num_envs, reward_scale=1 / N_ASSETS, time_limit_terminates=True
    )
    space = venv.single_observation_space
    module = JointMaintenanceActorCritic(
        observation_space=space,
        action_space=venv.single_action_space,
        inference_only=False,
        model_config=model_config(exp),
    )
    critic = [p for n, p in module.named_parameters() if n.startswith("critic")]
    actor = [p for n, p in module.named_parameters() if not n.startswith("critic")]
    opt_actor, opt_critic = adam(actor, algo.actor_lr), adam(critic, algo.critic_lr)  # the learner's (fused)
    venv.reset([seed + k for k in range(num_envs)])
    steps_per_env = -(-batch // num_envs)
    minibatch = -(-minibatch_agent_steps // N_ASSETS)
    done_steps, start = 0, None
    for it in range(warmup + iterations):
        if it == warmup:
            start, done_steps = time.perf_counter(), 0
        obs_buf = np.zeros((steps_per_env + 1, num_envs, *space.shape), np.float32)
        act_buf = np.zeros((steps_per_env, num_envs, N_ASSETS), np.int64)
        rew_buf = np.zeros((steps_per_env, num_envs), np.float32)
        end_buf = np.zeros((steps_per_env, num_envs), bool)
        term_buf = np.zeros((steps_per_env, num_envs), np.float32)
        last_buf = np.zeros((steps_per_env, num_envs, *space.shape), np.float32)
        obs_buf[0] = venv.obs
        for t in range(steps_per_env):
            with torch.no_grad():
                logits = module.forward_exploration({Columns.OBS: torch.from_numpy(obs_buf[t])})[
                    Columns.ACTION_DIST_INPUTS
                ]
                actions = torch.distributions.Categorical(logits=logits.reshape(num_envs, N_ASSETS, -1)).sample()
            act_buf[t] = actions.numpy()
            obs, rewards, terminated, truncated, _ = venv.step(act_buf[t])
            ended = terminated | truncated
            rew_buf[t], end_buf[t], term_buf[t], last_buf[t] = rewards, ended, terminated, obs
            for k in np.flatnonzero(ended):
                venv.reset_one(int(k))
            obs_buf[t + 1] = venv.obs
        done_steps += steps_per_env * num_envs
        # GAE with lambda 0: A = r + gamma V(s') - V(s); no bootstrap after a terminated end, a truncated one
        # (none here) would bootstrap from its final obs
        flat_obs = torch.from_numpy(obs_buf[:-1].reshape(-1, *space.shape))
        with torch.no_grad():
            values = module.compute_values({Columns.OBS: flat_obs}).reshape(steps_per_env, num_envs)
            next_obs = np.where(end_buf[..., None, None], last_buf, obs_buf[1:])
            next_values = module.compute_values(
                {Columns.OBS: torch.from_numpy(next_obs.reshape(-1, *space.shape))}
            ).reshape(steps_per_env, num_envs)
        targets = torch.from_numpy(rew_buf) + algo.gamma * next_values * (1.0 - torch.from_numpy(term_buf))
        advantages = targets - values
        advantages = (advantages - advantages.mean()) / (advantages.std() + 1e-4)
        flat_act = torch.from_numpy(act_buf.reshape(-1, N_ASSETS))
        flat_adv, flat_targets = advantages.reshape(-1), targets.reshape(-1)
        order = torch.randperm(flat_obs.shape[0])
        for lo in range(0, len(order), minibatch):
            idx = order[lo : lo + minibatch]
            batch_in = {Columns.OBS: flat_obs[idx]}
            out = module.forward_train(batch_in)
            dist = torch.distributions.Categorical(
                logits=out[Columns.ACTION_DIST_INPUTS].reshape(len(idx), N_ASSETS, -1)
            )
            logp, entropy = dist.log_prob(flat_act[idx]).sum(-1), dist.entropy().sum(-1)
            v = module.compute_values(batch_in)
            policy_loss = (-(logp * flat_adv[idx]).mean() - algo.entropy_coeff * entropy.mean()) / N_ASSETS
            vf_loss = ((v - flat_targets[idx]) ** 2).mean()
            opt_actor.zero_grad()
            opt_critic.zero_grad()
            (policy_loss + algo.vf_loss_coeff * vf_loss).backward()
            torch.nn.utils.clip_grad_norm_(actor, algo.grad_clip)
            torch.nn.utils.clip_grad_norm_(critic, algo.grad_clip)
            opt_actor.step()
            opt_critic.step()
    return done_steps / (time.perf_counter() - start)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--iterations", type=int, default=5)
    parser.add_argument("--batch", type=int, default=1600, help="env steps per iteration")
    parser.add_argument("--num-envs", type=int, default=16, help="copies per EnvRunner (vector, plain torch)")
    parser.add_argument("--minibatch", type=int, default=400, help="agent steps per gradient step")
    parser.add_argument("--rows", nargs="*", default=["per_agent", "stock_ppo", "joint_rllib", "vector", "plain_torch"])
    parser.add_argument(
        "--critic", default="convmaac", choices=["convmaac", "maac", "iac"], help="per_agent, vector rows"
    )
    parser.add_argument("--seconds", type=float, default=5.0, help="wall-clock of the simulator and vector_view rows")
    parser.add_argument(
        "--torch-threads", type=int, default=1, help="torch intra-op threads (1: as in a one-CPU Tune trial)"
    )
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    if args.torch_threads < 1:
        raise SystemExit(f"--torch-threads: {args.torch_threads} must be at least 1")
    torch.set_num_threads(args.torch_threads)
    unknown = [r for r in args.rows if r not in ROWS]
    if unknown:
        raise SystemExit(f"--rows: unknown rows {unknown}; known: {list(ROWS)}")
    centralised = [r for r in args.rows if r in ("joint_rllib", "plain_torch")]  # they train convMAAC only
    if args.critic == "iac" and centralised:
        raise SystemExit(
            f"--critic iac: rows {centralised} train a centralised critic; use --rows per_agent stock_ppo vector"
        )
    import ray

    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    rates: dict[str, float] = {}
    for row in args.rows:
        if row == "per_agent":
            config = tr.build_algorithm_config(
                experiment(args.batch, 4, "rllib", "per_agent", args.minibatch, args.critic)
            )
            rates[row] = measure_rllib(config, args.iterations)
        elif row == "stock_ppo":
            rates[row] = measure_rllib(stock_ppo_config(args.batch, 4), args.iterations)
        elif row == "joint_rllib":
            config = tr.build_algorithm_config(experiment(args.batch, 4, "rllib", "joint", args.minibatch))
            rates[row] = measure_rllib(config, args.iterations)
        elif row == "vector":
            config = tr.build_algorithm_config(
                experiment(args.batch, args.num_envs, "vector", "per_agent", args.minibatch, args.critic)
            )
            rates[row] = measure_rllib(config, args.iterations)
        elif row == "plain_torch":
            rates[row] = plain_torch(args.batch, args.num_envs, args.iterations, args.minibatch)
        elif row == "simulator":
            rates[row] = simulator(args.seconds)
        elif row == "vector_view":
            rates[row] = vector_view(args.seconds, args.num_envs)
        what = "stepped, no policy" if row in ("simulator", "vector_view") else "sampled and trained"
        print(f"{row:<12} {rates[row]:9.1f} env steps/s ({what})", flush=True)
    ratios = {f"vector/{k}": rates["vector"] / rates[k] for k in rates if k != "vector" and "vector" in rates}
    for name, value in ratios.items():
        print(f"{name:<24} {value:6.2f}x")
    if args.json:
        print(json.dumps({"args": vars(args), "env_steps_per_s": rates, "ratios": ratios}))
    ray.shutdown()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
