"""Warehouse HSNAC/SNAC on RLlib: the time-scale env, sector masks and fallback, exact masking, module shapes."""

import numpy as np
import pytest
import torch
from ray.rllib.core.columns import Columns

from envs.common.config import to_mapping
from envs.warehouse.core import SMALL, WarehouseConfig
from envs.warehouse.features import ACTION_FEATURES, SECTOR_FEATURES
from rllib_ext.layers import mask_logits
from rllib_ext.warehouse.builder import module_specs
from rllib_ext.warehouse.config import WarehouseModelSection
from rllib_ext.warehouse.env import WarehouseMultiAgentEnv, module_of
from rllib_ext.warehouse.evaluation import ModulesPolicy


def make_env(hierarchy="hsnac", **model):
    return WarehouseMultiAgentEnv(
        warehouse=WarehouseConfig(**SMALL, enforce_masks=True),
        model=WarehouseModelSection(hierarchy=hierarchy, **model),
    )


def build_modules(env, inference_only=False, seed=0, **model):
    """The modules for ``env`` (its hierarchy settings) and the network settings ``model``."""
    torch.manual_seed(seed)
    section = WarehouseModelSection(**{**to_mapping(env.config), **model})
    out = {}
    for mid, spec in module_specs(env, section).items():
        out[mid] = spec.module_class(
            observation_space=spec.observation_space,
            action_space=spec.action_space,
            inference_only=inference_only,
            model_config=spec.model_config,
        )
    return out


def to_batch(obs_list):
    return {k: torch.from_numpy(np.stack([o[k] for o in obs_list])) for k in obs_list[0]}


# ------------------------------------------------------------------ masking
def test_mask_logits_gives_exactly_zero_probability_and_finite_entropy():
    logits = torch.randn(64, 50) * 30
    mask = (torch.rand(64, 50) < 0.1).to(torch.int8)
    mask[:, 7] = 1
    masked = mask_logits(logits, mask)
    probs = torch.softmax(masked, -1)
    assert torch.all(probs[mask == 0] == 0.0)
    assert torch.allclose(probs.sum(-1), torch.ones(64))
    dist = torch.distributions.Categorical(logits=masked)
    assert torch.isfinite(dist.entropy()).all()
    draws = dist.sample((200,))  # [200, 64]
    assert mask.gather(1, draws.T).all()
    # legal logits are unchanged up to the softmax normalisation
    legal = mask.bool()
    ref = torch.softmax(logits.masked_fill(~legal, float("-inf")), -1)
    assert torch.allclose(probs, ref, atol=1e-6)


@pytest.mark.parametrize("hierarchy", ["hsnac", "snac"])
def test_masked_actions_never_reach_the_env_with_random_weights(hierarchy):
    env = make_env(hierarchy)  # enforce_masks: the core raises on any masked target
    modules = build_modules(env, inference_only=True)
    policy = ModulesPolicy(modules, explore=True, seed=1)
    for episode in range(3):
        obs, _ = env.reset(seed=episode)
        steps = 0
        while True:
            actions = policy(obs)
            for agent, a in actions.items():
                assert obs[agent]["action_mask"][a] == 1, (agent, a)
            obs, _, term, trunc, _ = env.step(actions)
            steps += 1
            if term["__all__"] or trunc["__all__"]:
                break
        assert env.core.done and steps > 10


# --------------------------------------------------------------- time scales
def test_manager_acts_first_and_only_for_workers_that_need_a_target():
    env = make_env("hsnac")
    rng = np.random.default_rng(0)
    obs, _ = env.reset(seed=3)
    rounds = 0
    while True:
        deciding = set(np.flatnonzero(env.core.needs_decision()))
        assert deciding, "an env step with nobody to decide"
        assert set(obs) == {env.managers[i] for i in deciding}  # manager heads only, of deciding workers
        for m in obs:
            assert obs[m]["worker"].argmax() == env.managers.index(m)
        t_before = env.core.t
        sectors = {m: int(rng.choice(np.flatnonzero(o["action_mask"]))) for m, o in obs.items()}
        obs, rewards, term, trunc, infos = env.step(sectors)
        assert env.core.t == t_before  # the manager's step does not advance the warehouse
        assert set(obs) == {env.workers[i] for i in deciding}
        for w in obs:
            assert infos[w]["sector"] == sectors["mgr_" + w]
        actions = {w: int(rng.choice(np.flatnonzero(o["action_mask"]))) for w, o in obs.items()}
        obs, rewards, term, trunc, infos = env.step(actions)
        assert env.core.t > t_before
        rounds += 1
        if term["__all__"] or trunc["__all__"]:
            break
    assert rounds > 10
    assert set(obs) == set(env.possible_agents)  # every agent sees the end


def test_snac_shows_only_deciding_workers_and_skips_idle_warehouse_steps():
    env = make_env("snac")
    rng = np.random.default_rng(1)
    obs, _ = env.reset(seed=0)
    total = np.zeros(env.core.W)
    env_steps = 0
    while True:
        assert set(obs) == {env.workers[i] for i in np.flatnonzero(env.core.needs_decision())}
        assert not any(a.startswith("mgr_") for a in obs)
        obs, rewards, term, trunc, _ = env.step(
            {w: int(rng.choice(np.flatnonzero(o["action_mask"]))) for w, o in obs.items()}
        )
        total += [rewards[w] for w in env.workers]
        env_steps += 1
        if term["__all__"] or trunc["__all__"]:
            break
    assert env.warehouse_steps >= env_steps
    # Per-step rewards summed over skipped steps: every worker gets one reward per warehouse step.
    c = env.warehouse
    lo, hi = c.step_penalty * env.warehouse_steps, c.pick_reward * env.warehouse_steps + c.order_reward * c.num_orders
    assert np.all(total >= lo - 1e-9) and np.all(total <= hi + 1e-9)


def test_manager_rewards_are_the_sum_of_worker_rewards_or_the_workers_own():
    for mode in ("sum", "worker"):
        env = make_env("hsnac", manager_reward=mode)
        rng = np.random.default_rng(2)
        obs, _ = env.reset(seed=5)
        for _ in range(30):
            obs, rewards, term, trunc, _ = env.step(
                {a: int(rng.choice(np.flatnonzero(o["action_mask"]))) for a, o in obs.items()}
            )
            if rewards:
                worker = np.array([rewards[w] for w in env.workers])
                mgr = np.array([rewards[m] for m in env.managers])
                expected = np.full_like(worker, worker.sum()) if mode == "sum" else worker
                assert np.allclose(mgr, expected)
            if term["__all__"] or trunc["__all__"]:
                break


# ---------------------------------------------------------- sectors / fallback
def test_sector_assignment_constrains_the_worker_mask_exactly():
    env = make_env("hsnac")
    rng = np.random.default_rng(4)
    obs, _ = env.reset(seed=1)
    checked = 0
    for _ in range(40):
        if not obs or not next(iter(obs)).startswith("mgr_"):
            break
        legal = env.legal_masks()
        sector_mask = {m: o["action_mask"] for m, o in obs.items()}
        for m, sm in sector_mask.items():
            i = env.managers.index(m)
            holds = {int(env.features.sector[j]) for j in np.flatnonzero(legal[i])}
            assert set(np.flatnonzero(sm)) == holds  # mask_manager: sectors holding a legal target
        sectors = {m: int(rng.choice(np.flatnonzero(sm))) for m, sm in sector_mask.items()}
        obs, _, term, trunc, infos = env.step(sectors)
        for w, o in obs.items():
            i = env.workers.index(w)
            expected = legal[i] & (env.features.sector[: legal[i].size] == sectors["mgr_" + w])
            assert np.array_equal(o["action_mask"].astype(bool), expected)
            assert not infos[w]["sector_fallback"]
            checked += 1
        obs, _, term, trunc, _ = env.step(
            {w: int(rng.choice(np.flatnonzero(o["action_mask"]))) for w, o in obs.items()}
        )
        if term["__all__"] or trunc["__all__"]:
            break
    assert checked > 20


def test_empty_sector_falls_back_to_the_whole_warehouse_mask():
    env = make_env("hsnac", mask_manager=False)
    obs, _ = env.reset(seed=0)
    assert all(o["action_mask"].all() for o in obs.values())  # unmasked manager
    legal = env.legal_masks()
    sectors = {}
    for m in obs:
        i = env.managers.index(m)
        empty = [s for s in range(env.S) if not (legal[i] & (env.features.sector[: legal[i].size] == s)).any()]
        assert empty, "test needs a worker with an empty sector"
        sectors[m] = empty[0]
    obs, _, _, _, infos = env.step(sectors)
    for w, o in obs.items():
        i = env.workers.index(w)
        assert infos[w]["sector_fallback"]
        assert np.array_equal(o["action_mask"].astype(bool), legal[i])
    assert env.fallbacks == len(obs)
    env.step({w: int(np.flatnonzero(o["action_mask"])[0]) for w, o in obs.items()})  # legal under enforce_masks


# ------------------------------------------------------------------ modules
@pytest.mark.parametrize("batch", [1, 5])
def test_module_shapes_and_inference_only_builds(batch):
    env = make_env("hsnac")
    full = build_modules(env)
    actor_only = build_modules(env, inference_only=True)
    obs, _ = env.reset(seed=0)
    mgr_obs = [obs[m] for m in list(obs)[:batch]]
    sectors = {m: int(np.flatnonzero(o["action_mask"])[0]) for m, o in obs.items()}
    wobs, _, _, _, _ = env.step(sectors)
    for mid, rows in (
        ("manager", mgr_obs),
        ("agv", [wobs[a] for a in wobs if module_of(a) == "agv"][:batch]),
        ("picker", [wobs[a] for a in wobs if module_of(a) == "picker"][:batch]),
    ):
        b = to_batch(rows)
        n = len(rows)
        logits = full[mid].forward_inference({Columns.OBS: b})[Columns.ACTION_DIST_INPUTS]
        assert logits.shape == (n, env.action_spaces[next(a for a in env.possible_agents if module_of(a) == mid)].n)
        assert full[mid].compute_values({Columns.OBS: b}).shape == (n,)
        assert not hasattr(actor_only[mid], "critic") and hasattr(full[mid], "critic")
        actor_only[mid].set_state(full[mid].get_state(inference_only=True))
        same = actor_only[mid].forward_inference({Columns.OBS: b})[Columns.ACTION_DIST_INPUTS]
        assert torch.equal(logits, same)


def test_manager_selects_the_head_of_the_named_worker():
    env = make_env("hsnac")
    manager = build_modules(env)["manager"]
    obs, _ = env.reset(seed=0)
    o = next(iter(obs.values()))
    W, S = env.core.W, env.S
    g = torch.from_numpy(np.repeat(o["observations"][None], W, 0))
    onehot = torch.eye(W)
    mask = torch.ones(W, S, dtype=torch.int8)
    logits = manager.forward_inference({Columns.OBS: {"observations": g, "worker": onehot, "action_mask": mask}})
    heads = manager.pi(manager.trunk(g)).reshape(W, W, S)
    assert torch.allclose(logits[Columns.ACTION_DIST_INPUTS], heads[torch.arange(W), torch.arange(W)])
    values = manager.compute_values({Columns.OBS: {"observations": g, "worker": onehot, "action_mask": mask}})
    assert torch.allclose(values, manager.critic(manager.trunk(g))[torch.arange(W), torch.arange(W)])
    # the worker MLPs are the thesis's 2 x 64 and the manager's trunk 3 x 128
    assert [m.out_features for m in manager.trunk if isinstance(m, torch.nn.Linear)] == [128, 128, 128]
    agv = build_modules(env)["agv"]
    assert [m.out_features for m in agv.actor_encoder if isinstance(m, torch.nn.Linear)] == [64, 64]


def test_distance_bias_prefers_near_targets_when_its_weight_is_negative():
    env = make_env("snac")
    agv = build_modules(env, distance_bias_init=-50.0)["agv"]
    with torch.no_grad():
        agv.pi.weight.zero_()
        agv.pi.bias.zero_()
    obs, _ = env.reset(seed=0)
    o = obs["agv_0"]
    logits = agv.forward_inference({Columns.OBS: to_batch([o])})[Columns.ACTION_DIST_INPUTS][0]
    legal = np.flatnonzero(o["action_mask"])
    d = o["distance"][legal]
    assert int(logits.argmax()) == int(legal[np.argmin(d)])


# ------------------------------------------------------------ per-target features
def _run_until(env, cond, limit=400):
    """Random masked play until ``cond(env, obs)``; returns that observation dict."""
    rng = np.random.default_rng(0)
    obs, _ = env.reset(seed=3)
    for _ in range(limit):
        if cond(env, obs):
            return obs
        acts = {a: int(rng.choice(np.flatnonzero(o["action_mask"]))) for a, o in obs.items()}
        obs, _, term, trunc, _ = env.step(acts)
        assert not term["__all__"] and not trunc["__all__"]
    raise AssertionError("condition never met")


def test_action_features_follow_the_core_state():
    assert "action_features" not in make_env("snac").observation_spaces["agv_0"].spaces
    env = make_env("snac", action_features=True)
    core = env.core
    V = core.V

    def agv_on_open_line(env, obs):
        for a in obs:
            if a.startswith("agv"):
                i = int(a.split("_")[1])
                here = core.current_locations()[i]
                if (core.need[i] & (core.order_items[i] == here)).any():
                    return True
        return False

    obs = _run_until(env, agv_on_open_line)
    for a, o in obs.items():
        f = o["action_features"]
        assert f.shape == (o["action_mask"].size, ACTION_FEATURES)
        assert env.observation_spaces[a]["action_features"].contains(f)
        i = env.workers.index(a)
        np.testing.assert_allclose(f[:, 0], core.dist[core.node[i], : f.shape[0]] / env.features.dist_scale, rtol=1e-6)
        here = core.current_locations()[i]
        if i < V:
            on_line = bool((core.need[i] & (core.order_items[i] == here)).any())
            assert f[here, 1] == float(on_line) and f[here, 2] == float(not on_line)
            open_ids = core.open_lines()[i]
            assert set(np.flatnonzero(f[:, 3])) == set(open_ids[open_ids >= 0].tolist())
            assert f[:, 1].sum() + f[:, 2].sum() == 1.0  # only its own location is "wait"
    # a picker sees the AGV that waits on its open line, and the meeting time is its own walk
    v = next(int(a.split("_")[1]) for a in obs if a.startswith("agv") and agv_on_open_line(env, {a: None}))
    loc = core.current_locations()[v]
    p = V
    f = env.features.action_features(env.features.common(), p)
    if core.target[v] < 0:
        assert f[loc, 3] >= 1 and f[loc, 7] == 1.0
        assert f[loc, 5] == pytest.approx(min(core.dist[core.node[p], loc] / env.features.dist_scale, 1.0))
    unrequested = f[:, 7] == 0
    assert np.all(f[unrequested, 5] == 1.0) and np.all(f[unrequested, 3] == 0) and np.all(f[unrequested, 4] == 0)


def test_action_scorer_changes_logits_and_masks_still_hold():
    env = make_env("hsnac", action_features=True)
    modules = build_modules(env)
    obs, _ = env.reset(seed=1)
    obs, *_ = env.step({m: int(np.flatnonzero(o["action_mask"])[0]) for m, o in obs.items()})
    agvs = [o for a, o in obs.items() if a.startswith("agv")]
    agv = modules["agv"]
    batch = to_batch(agvs)
    logits = agv.forward_inference({Columns.OBS: batch})[Columns.ACTION_DIST_INPUTS]
    probs = torch.softmax(logits, -1)
    assert torch.all(probs[batch["action_mask"] == 0] == 0.0)
    with torch.no_grad():
        agv.action_scorer[-1].bias.add_(0.0)
        agv.action_scorer[-1].weight.mul_(0.0)
        agv.action_scorer[0].weight.zero_()
    flat = agv.forward_inference({Columns.OBS: batch})[Columns.ACTION_DIST_INPUTS]
    # with the scorer zeroed only its constant bias remains, which softmax ignores
    assert not torch.allclose(torch.softmax(flat, -1), probs)


def test_manager_sector_features_summarise_the_workers_legal_targets():
    env = make_env("hsnac", action_features=True)
    obs, _ = env.reset(seed=2)
    f = env.features
    c = f.common()
    masks = env.legal_masks()
    for m, o in obs.items():
        i = env.managers.index(m)
        sf = o["sector_features"]
        assert sf.shape == (env.S, SECTOR_FEATURES) and env.observation_spaces[m].contains(o)
        legal = masks[i]
        sec = f.sector[: legal.size]
        af = f.action_features(c, i)
        for s in range(env.S):
            rows = legal & (sec == s)
            assert sf[s, 1] == pytest.approx(rows.sum() / 10.0)
            assert (sf[s, 1] > 0) == bool(o["action_mask"][s])  # mask_manager: sectors with a legal target
            if rows.any():
                np.testing.assert_allclose(sf[s, 2 : 2 + ACTION_FEATURES], af[rows].min(0))
                np.testing.assert_allclose(sf[s, 2 + ACTION_FEATURES :], af[rows].max(0))
    manager = build_modules(env)["manager"]
    batch = to_batch(list(obs.values()))
    logits = manager.forward_inference({Columns.OBS: batch})[Columns.ACTION_DIST_INPUTS]
    assert torch.all(torch.softmax(logits, -1)[batch["action_mask"] == 0] == 0.0)


def test_reward_offset_adds_per_warehouse_step_to_workers_and_the_summed_manager():
    plain, shifted = make_env("hsnac"), make_env("hsnac", reward_offset=0.05)
    rng = np.random.default_rng(0)
    o1, _ = plain.reset(seed=5)
    o2, _ = shifted.reset(seed=5)
    checked = 0
    for _ in range(60):
        acts = {a: int(rng.choice(np.flatnonzero(o["action_mask"]))) for a, o in o1.items()}
        before = plain.warehouse_steps
        o1, r1, t1, _, _ = plain.step(acts)
        o2, r2, _, _, _ = shifted.step(acts)
        k = plain.warehouse_steps - before
        assert set(r1) == set(r2)
        for a in r1:
            extra = 0.05 * k * (plain.core.W if a.startswith("mgr_") else 1)
            assert r2[a] == pytest.approx(r1[a] + extra)
            checked += k > 0
        if t1["__all__"]:
            break
    assert checked > 0


def test_legal_only_scorer_of_the_training_pass_equals_the_dense_pass_and_its_gradients():
    """forward_train / forward_exploration score the legal targets only; logits, probabilities, entropy and the
    gradients of a policy loss are those of the dense pass used for inference and export."""
    env = make_env("snac", action_features=True, distance_bias=True)
    modules = build_modules(env)
    rng = np.random.default_rng(0)
    obs, _ = env.reset(seed=3)
    rows: dict[str, list] = {"agv": [], "picker": []}
    for _ in range(30):
        for agent, o in obs.items():
            rows[module_of(agent)].append(o)
        obs, _, term, trunc, _ = env.step(
            {a: int(rng.choice(np.flatnonzero(o["action_mask"]))) for a, o in obs.items()}
        )
        if term["__all__"] or trunc["__all__"]:
            obs, _ = env.reset()
    for mid in ("agv", "picker"):
        module = modules[mid]
        batch = to_batch(rows[mid])
        mask = batch["action_mask"] > 0
        assert mask.sum() < 0.5 * mask.numel()  # the sparse pass has work to skip
        actions = torch.from_numpy(np.array([rng.choice(np.flatnonzero(m)) for m in mask.numpy()]))
        grads, outs = [], []
        for forward in (module._forward, module._forward_train):  # forward_inference runs without autograd
            module.zero_grad()
            logits = forward({Columns.OBS: batch})[Columns.ACTION_DIST_INPUTS]
            dist = torch.distributions.Categorical(logits=logits)
            (-dist.log_prob(actions).mean() - 0.01 * dist.entropy().mean()).backward()
            outs.append(logits.detach())
            grads.append({n: p.grad.clone() for n, p in module.named_parameters() if p.grad is not None})
        dense, sparse = outs
        torch.testing.assert_close(sparse[mask], dense[mask], rtol=1e-5, atol=1e-5)
        assert torch.equal(sparse[~mask], dense[~mask])  # finfo.min either way
        torch.testing.assert_close(torch.softmax(sparse, -1), torch.softmax(dense, -1), rtol=1e-5, atol=1e-6)
        assert set(grads[0]) == set(grads[1]) and any(n.startswith("action_scorer") for n in grads[0])
        for name in grads[0]:
            torch.testing.assert_close(grads[1][name], grads[0][name], rtol=1e-4, atol=1e-6, msg=name)
        explored = module.forward_exploration({Columns.OBS: batch})[Columns.ACTION_DIST_INPUTS]
        torch.testing.assert_close(explored, sparse)


@pytest.mark.parametrize("hierarchy", ["hsnac", "snac"])
def test_legal_slot_layout_gives_every_legal_target_the_dense_probability_and_gradient(hierarchy):
    """``target_layout: legal``: the worker modules hold the dense modules' parameters (the same names and shapes,
    so one state dict loads into both), and on the same decisions their slot logits, log-probabilities and the
    gradients of a policy loss are the dense ones at the slots' targets."""
    dense_env = make_env(hierarchy, action_features=True, distance_bias=True)
    legal_env = make_env(hierarchy, action_features=True, distance_bias=True, target_layout="legal")
    dense, legal = build_modules(dense_env), build_modules(legal_env, seed=1)
    rng = np.random.default_rng(0)
    with torch.no_grad():  # non-zero distance and wait weights, so that the bias terms count
        for m in dense.values():
            for name in ("distance_weight", "wait_weight"):
                if hasattr(m, name):
                    getattr(m, name).fill_(float(rng.normal()))
    rows = {"agv": ([], []), "picker": ([], [])}
    obs_d, _ = dense_env.reset(seed=4)
    obs_l, _ = legal_env.reset(seed=4)
    for _ in range(40):
        act_d, act_l = {}, {}
        for agent, o in obs_d.items():
            if module_of(agent) == "manager":
                act_d[agent] = act_l[agent] = int(rng.choice(np.flatnonzero(o["action_mask"])))
                continue
            rows[module_of(agent)][0].append(o)
            rows[module_of(agent)][1].append(obs_l[agent])
            slot = int(rng.integers(obs_l[agent]["action_mask"].sum()))
            act_l[agent], act_d[agent] = slot, int(obs_l[agent]["targets"][slot])
        obs_d, _, term, trunc, _ = dense_env.step(act_d)
        obs_l, *_ = legal_env.step(act_l)
        if term["__all__"] or trunc["__all__"]:
            obs_d, _ = dense_env.reset()
            obs_l, _ = legal_env.reset()
    for mid in ("agv", "picker"):
        d_mod, l_mod = dense[mid], legal[mid]
        assert {n: p.shape for n, p in d_mod.named_parameters()} == {n: p.shape for n, p in l_mod.named_parameters()}
        l_mod.load_state_dict(d_mod.state_dict())
        d_batch, l_batch = to_batch(rows[mid][0]), to_batch(rows[mid][1])
        valid = l_batch["action_mask"] > 0
        targets = l_batch["targets"]
        assert l_batch["action_mask"].shape[1] * 5 < d_batch["action_mask"].shape[1]  # the point of it
        chosen = torch.from_numpy(np.array([rng.integers(int(v.sum())) for v in valid.numpy()]))
        outs, grads = [], []
        for module, batch, actions in (
            (d_mod, d_batch, targets.gather(1, chosen[:, None])[:, 0]),
            (l_mod, l_batch, chosen),
        ):
            module.zero_grad()
            logits = module.forward_train({Columns.OBS: batch})[Columns.ACTION_DIST_INPUTS]
            logp = torch.log_softmax(logits, -1)
            dist = torch.distributions.Categorical(logits=logits)
            (-dist.log_prob(actions).mean() - 0.01 * dist.entropy().mean()).backward()
            outs.append((logits.detach(), logp.detach()))
            grads.append({n: p.grad.clone() for n, p in module.named_parameters() if p.grad is not None})
        (d_logits, d_logp), (l_logits, l_logp) = outs
        at = torch.gather(d_logits, 1, targets)
        torch.testing.assert_close(l_logits[valid], at[valid], rtol=1e-5, atol=1e-5)
        torch.testing.assert_close(l_logp[valid], torch.gather(d_logp, 1, targets)[valid], rtol=1e-5, atol=1e-5)
        assert (torch.softmax(l_logits, -1)[~valid] == 0).all()
        inference = l_mod.forward_inference({Columns.OBS: l_batch})[Columns.ACTION_DIST_INPUTS]
        assert torch.equal(inference.argmax(-1), l_logits.argmax(-1))
        assert set(grads[0]) == set(grads[1]) and any(n.startswith("action_scorer") for n in grads[0])
        for name in grads[0]:
            torch.testing.assert_close(grads[1][name], grads[0][name], rtol=1e-4, atol=1e-6, msg=name)
