"""The configuration layer: recipes resolve, every field has one rule, user errors are one line,
and the built wheel ships its configs."""

from __future__ import annotations

import os
import subprocess
import sys
import zipfile

import pytest
from omegaconf import OmegaConf

from ergn_rl.config import compose_config, conf_dir, validate_config
from ergn_rl.config.compose import group_options
from ergn_rl.config.schema import FIELDS
from ergn_rl.envs.config import validate_config as validate_scenario
from tests.conftest import ROOT, run_cli

RECIPES = group_options("recipe")
ABLATIONS = {  # recipe -> the fields it changes from recipe=base
    "no_guide": {"explore.guide": "random"},
    "no_rescuer_bonus": {"reward.rescuer_bonus": 0.0},
    "no_stranded_bonus": {"reward.stranded_bonus": 0.0},
    "no_rescue_credit": {"reward.rescuer_bonus": 0.0, "reward.stranded_bonus": 0.0},
    "no_team_reward": {"reward.team": 0.0},
    "one_step": {"td.n_step": 1},
    "no_beacons": {"env.beacon_radius": 0},
    "no_sensors": {"env.frontier_sensors": False},
    "no_near_offsets": {"env.near_offsets": False},
    "guide_margin": {"td.margin_coef": 1.0},
    "guide_margin_long": {"td.margin_coef": 1.0, "loop.total_frames": 2_400_000},
    "guide_margin_beacon": {"td.margin_coef": 1.0, "env.unexplored_beacon_radius": 15},
    "no_rescue_credit_long": {"reward.rescuer_bonus": 0.0, "reward.stranded_bonus": 0.0,
                              "loop.total_frames": 3_200_000},
    "guide_margin_faults": {"td.margin_coef": 1.0, "env.fault_rate": [0.0, 0.02],
                            "env.link_drop": [0.0, 0.5]},
    "paper_obs": {"env.frontier_sensors": False, "env.near_offsets": False,
                  "env.beacon_radius": 0},
}


def _flat(cfg) -> dict:
    def walk(node, prefix=""):
        for k, v in node.items():
            if isinstance(v, dict):
                yield from walk(v, f"{prefix}{k}.")
            else:
                yield f"{prefix}{k}", v
    return dict(walk(OmegaConf.to_container(cfg, resolve=True)))


@pytest.mark.parametrize("recipe", RECIPES)
@pytest.mark.parametrize("algo", ["dqn", "ergn_lstm"])
def test_every_recipe_resolves_and_validates(recipe, algo):
    cfg = compose_config([f"algo={algo}", f"recipe={recipe}"])
    validate_config(cfg)
    assert cfg.recipe_name == recipe


@pytest.mark.parametrize("recipe", sorted(ABLATIONS))
def test_each_ablation_changes_exactly_its_component(recipe):
    default, ablated = (_flat(compose_config([f"recipe={r}"])) for r in ("base", recipe))
    changed = {k: v for k, v in ablated.items() if default[k] != v and k != "recipe_name"}
    assert changed == ABLATIONS[recipe]


def test_every_ablation_recipe_is_listed():
    assert set(RECIPES) == set(ABLATIONS) | {"base", "paper"}


def test_the_paper_recipe_is_the_published_method():
    cfg = compose_config(["recipe=paper"])
    assert (cfg.explore.guide, cfg.td.n_step, cfg.td.double_dqn, cfg.td.target_update) == (
        "random", 1, False, "hard")
    assert (cfg.reward.team, cfg.reward.rescuer_bonus, cfg.reward.stranded_bonus) == (0, 0, 0)
    assert not cfg.env.frontier_sensors and not cfg.env.near_offsets and cfg.env.beacon_radius == 0


def test_the_plain_command_trains_the_best_recipe():
    """``python -m ergn_rl.train algo=ergn_lstm env.uavs=10`` trains recipe=guide_margin: the
    base recipe with the margin term toward the guide's actions."""
    cfg = compose_config(["algo=ergn_lstm", "env.uavs=10"])
    assert cfg.recipe_name == "guide_margin"
    assert _flat(cfg) == _flat(compose_config(["algo=ergn_lstm", "env.uavs=10",
                                               "recipe=guide_margin"]))
    assert cfg.td.margin_coef == 1.0 and cfg.reward.stranded_bonus == 30.0


def test_every_field_has_exactly_one_rule():
    """Each leaf of the composed config is a row of ``FIELDS`` or a scenario field the
    environment validates; no row of ``FIELDS`` is stale."""
    scenario = set(validate_scenario.__code__.co_varnames[:validate_scenario.__code__.co_argcount])
    leaves = set(_flat(compose_config(["logger=wandb"]))) | set(_flat(compose_config(
        ["collector=ray"])))
    unruled = {k for k in leaves if k not in FIELDS and not (
        k.startswith("env.") and k[4:] in scenario) and not k.startswith("hydra")}
    assert not unruled
    assert not set(FIELDS) - leaves


def test_configs_are_found_outside_the_checkout(tmp_path):
    """The built wheel holds ``ergn_rl/conf/``; the installed package composes from it."""
    dist = tmp_path / "dist"
    subprocess.run([sys.executable, "-m", "pip", "wheel", str(ROOT), "--no-deps",
                    "--no-build-isolation", "-q", "-w", str(dist)], check=True,
                   capture_output=True, cwd=tmp_path)
    wheel = next(dist.glob("ergn_rl-*.whl"))
    names = zipfile.ZipFile(wheel).namelist()
    for config in ("config.yaml", "evaluate.yaml", "recipe/paper.yaml", "algo/ergn_lstm.yaml",
                   "env/paper.yaml", "hydra/launcher/slurm.yaml"):
        assert f"ergn_rl/conf/{config}" in names, config
    site = tmp_path / "site"
    zipfile.ZipFile(wheel).extractall(site)
    code = ("from ergn_rl.config import compose_config, conf_dir; "
            "print(conf_dir()); print(compose_config(['recipe=paper']).td.n_step)")
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True,
                         text=True, check=True, env={**os.environ, "PYTHONPATH": str(site)})
    where, n_step = out.stdout.split()
    assert where == str(site / "ergn_rl" / "conf") and n_step == "1"


def test_conf_dir_is_the_checkouts_conf_here():
    assert conf_dir() == ROOT / "conf"


def _one_line_error(proc) -> str:
    assert proc.returncode != 0
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    return lines[0]


@pytest.mark.slow
def test_user_errors_print_one_line_and_no_traceback(tmp_path):
    line = _one_line_error(run_cli("ergn_rl.train", ["td.gamma=1.5", f"hydra.run.dir={tmp_path}"],
                                   check=False))
    assert "td.gamma=1.5" in line and "[0, 1]" in line
    line = _one_line_error(run_cli("ergn_rl.train", ["recipe=nope"], check=False))
    assert "recipe='nope'" in line and "paper" in line and "no_guide" in line
    line = _one_line_error(run_cli("ergn_rl.evaluate", [f"checkpoint={tmp_path}/missing.pt"],
                                   check=False))
    assert "checkpoint not found" in line and "missing.pt" in line
    broken = tmp_path / "broken.pt"
    good = ROOT / "docs/results/sixth_report/runs/0_dqn_s0/policy.pt"
    broken.write_bytes(good.read_bytes()[:5000])
    line = _one_line_error(run_cli("ergn_rl.evaluate", [f"checkpoint={broken}"], check=False))
    assert line.endswith(f"not an ergn_rl checkpoint (corrupt or truncated): {broken}")
    assert not (tmp_path / "metrics.csv").exists()


@pytest.mark.slow
def test_hydra_full_error_shows_the_traceback(tmp_path):
    proc = run_cli("ergn_rl.train", ["td.gamma=1.5", f"hydra.run.dir={tmp_path}"], check=False,
                   extra_env={"HYDRA_FULL_ERROR": "1"})
    assert proc.returncode != 0 and "Traceback" in proc.stderr and "td.gamma" in proc.stderr

