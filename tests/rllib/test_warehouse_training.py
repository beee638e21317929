"""Real RLlib training of HSNAC and SNAC on a tiny warehouse through the CLI; evaluate; bad input."""

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from envs.common.config import from_mapping
from envs.common.stats import episode_seeds, summarise
from envs.warehouse import WarehouseConfig, run_baseline
from rllib_ext.experiment import load_experiment
from rllib_ext.smdp import SMDPAdvantageEstimation
from rllib_ext.training import build_algorithm_config
from rllib_ext.warehouse.config import model_section
from rllib_ext.warehouse.env import WarehouseMultiAgentEnv
from tests.rllib.inprocess import train_in_process

pytestmark = pytest.mark.slow

TINY = Path(__file__).resolve().parents[2] / "tune_configs" / "warehouse" / "hsnac_tiny.yaml"


def coopmarl(*args, timeout=600):
    return subprocess.run([sys.executable, "-m", "rllib_ext", *args], capture_output=True, text=True, timeout=timeout)


def write_config(tmp_path, hierarchy):
    raw = yaml.safe_load(TINY.read_text())
    raw["model"]["hierarchy"] = hierarchy
    raw["training"] |= {"output_dir": str(tmp_path / "results"), "name": hierarchy}
    path = tmp_path / f"{hierarchy}.yaml"
    path.write_text(yaml.safe_dump(raw))
    return path


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("warehouse")
    out = coopmarl("train", str(write_config(tmp, "hsnac")), "--json")
    assert out.returncode == 0, out.stderr[-3000:]
    return json.loads(out.stdout.strip().splitlines()[-1]), tmp


def result_rows(summary):
    return [json.loads(line) for line in Path(summary["best_trial_dir"], "result.json").read_text().splitlines()]


def test_hsnac_trains_every_module_with_finite_losses_and_reports_pick_rates(trained):
    summary, _ = trained
    assert summary["failed_trials"] == 0 and summary["metrics"]["training_iteration"] == 2
    rows = result_rows(summary)
    for row in rows:
        for mid in ("manager", "agv", "picker"):
            learner = row["learners"][mid]
            assert math.isfinite(learner["total_loss"]) and math.isfinite(learner["policy_loss"])
            assert learner["num_module_steps_trained"] > 0
        runners = row["env_runners"]
        assert 0 < runners["picker_pick_rate"] < 1000 and runners["agv_pick_rate"] > 0
        assert runners["sector_fallbacks"] == 0  # mask_manager: never an empty sector
        assert runners["warehouse_steps_sampled"] > 0
    last = rows[-1]["learners"]
    assert last["agv"]["actor_learning_rate"] == pytest.approx(1e-4)
    assert last["manager"]["critic_learning_rate"] == pytest.approx(5e-4)
    ckpt = Path(summary["best_checkpoint"], "learner_group", "learner", "rl_module")
    assert {p.name for p in ckpt.iterdir() if p.is_dir()} == {"manager", "agv", "picker"}


def test_snac_trains_without_a_manager(tmp_path):
    rows = train_in_process(write_config(tmp_path, "snac"), iterations=2)
    assert set(rows[-1]["learners"]) - {"__all_modules__"} == {"agv", "picker"}
    assert all(math.isfinite(r["learners"][m]["total_loss"]) for r in rows for m in ("agv", "picker"))


def test_evaluate_reports_table_beside_fm_and_pdm_and_writes_the_heatmap(trained, tmp_path):
    summary, _ = trained
    png = tmp_path / "sim.png"
    out = coopmarl(
        "evaluate", summary["best_checkpoint"], "--episodes", "2", "--explore", "--json", "--quiet", "--plot", str(png)
    )
    assert out.returncode == 0, out.stderr[-3000:]
    result = json.loads(out.stdout)
    assert set(result["baselines"]) == {"fm", "pdm", "random"}
    for block in [result["metrics"], *result["baselines"].values()]:
        for name in (
            "agv_distance_m",
            "agv_idle_s",
            "agv_pick_rate",
            "picker_distance_m",
            "picker_idle_s",
            "picker_pick_rate",
        ):
            assert block[name]["n"] == 2
    assert png.is_file() and png.stat().st_size > 1000
    assert set(result["picker_similarity"]) == {"HSNAC (learned)", "FM", "PDM"}
    # same seeds: the heuristics match a direct library run
    config = from_mapping(WarehouseConfig, yaml.safe_load(TINY.read_text())["env"]["config"])
    direct = summarise(run_baseline(config, "pdm", episode_seeds(0, 2)))
    assert result["baselines"]["pdm"]["picker_pick_rate"]["mean"] == pytest.approx(direct["picker_pick_rate"]["mean"])


@pytest.mark.parametrize(
    "extra, match",
    [
        (["--set", "model.hierarchy=feudal"], "model.hierarchy"),
        (["--set", "model.worker_hiden=[8]"], "model.worker_hiden"),
        (["--set", "model.critic_hidden=[]"], "model.critic_hidden"),
        (["--set", "env.config.num_sectors=0"], "env.config.num_sectors"),
    ],
)
def test_bad_warehouse_configs_exit_2_naming_the_key(tmp_path, extra, match):
    out = coopmarl("train", str(write_config(tmp_path, "hsnac")), *extra, timeout=120)
    assert out.returncode == 2, out.stderr[-2000:]
    assert match in out.stderr


def test_smdp_discount_and_action_features_train_with_finite_losses(tmp_path):
    raw = yaml.safe_load(TINY.read_text())
    raw["model"] |= {"hierarchy": "hsnac", "smdp_discount": True, "action_features": True}
    raw["algorithm"] |= {"name": "ppo", "num_epochs": 2, "minibatch_size": 100}
    raw["training"] |= {"output_dir": str(tmp_path / "results"), "name": "smdp", "iterations": 1}
    path = tmp_path / "smdp.yaml"
    path.write_text(yaml.safe_dump(raw))
    (row,) = train_in_process(path, iterations=1)
    for mid in ("manager", "agv", "picker"):
        assert math.isfinite(row["learners"][mid]["total_loss"])


def test_learner_pipeline_swaps_in_the_smdp_advantages():
    def pieces(smdp):
        exp = load_experiment(TINY, [f"model.smdp_discount={str(smdp).lower()}"])
        env = WarehouseMultiAgentEnv(warehouse=exp.env.config, model=model_section(exp))
        learner = build_algorithm_config(exp).build_learner(env=env)
        learner.build()
        return [type(p) for p in learner._learner_connector.connectors]

    on, off = pieces(True), pieces(False)
    assert SMDPAdvantageEstimation in on and on[-1] is SMDPAdvantageEstimation
    assert SMDPAdvantageEstimation not in off
    assert sum(p.__name__ == "GeneralAdvantageEstimation" for p in on) == 0
