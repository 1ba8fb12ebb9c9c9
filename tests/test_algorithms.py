"""The training algorithms beside DQN (``ergn_rl/training/algorithms``): QMIX and VDN
hand-worked, MAPPO and IPPO against TorchRL's ``ClipPPOLoss``, no policy gradient from a
faulty UAV, greedy = argmax of the logits, exact resume, one-line config errors, and per
algorithm the entry points end to end (train, checkpoint, resume, evaluate, select), the
PPO actor's ONNX export."""

from __future__ import annotations

import copy
import csv
import json
import sys
import time

import pytest
import torch
from torchrl.envs.utils import ExplorationType, set_exploration_type
from torchrl.objectives import ClipPPOLoss

from ergn_rl.config import ConfigError, validate_training_config
from ergn_rl.envs.keys import (
    ACTION,
    ACTION_VALUE,
    AGENT_DONE,
    AGENT_TERMINATED,
    CHOSEN_ACTION_VALUE,
    STATUS,
    TRAIN_REWARD,
)
from ergn_rl.policies import load_policy
from ergn_rl.policies.factory import LOGITS
from ergn_rl.training.algorithms.ppo import ADVANTAGE, LOG_PROB, STATE_VALUE, VALUE_TARGET
from ergn_rl.training.experiment import Experiment
from ergn_rl.training.exploration import GUIDE_ACTION
from ergn_rl.training.loop import train
from ergn_rl.training.progress import TIMING_COLUMNS
from tests.conftest import TINY, compose

ALGOS = ("qmix", "vdn", "mappo", "ippo")
FAST = [*TINY, "eval.episodes=0", "logger=none", "loop.progress=off"]


def _experiment(tmp_path, algo: str, *extra: str) -> Experiment:
    """An experiment of ``algo`` that has collected one batch (400 world-steps)."""
    exp = Experiment(compose([*FAST, f"algo={algo}", *extra]), tmp_path)
    exp.build_data()
    exp._mark = time.perf_counter()
    exp.collect(next(iter(exp.collector)))
    exp.collector.shutdown()
    return exp


# --- QMIX / VDN -----------------------------------------------------------------------------

@pytest.mark.parametrize("algo", ["qmix", "vdn"])
def test_value_decomposition_loss_is_the_hand_worked_team_td_error(algo, tmp_path):
    exp = _experiment(tmp_path, algo)  # recipe=guide_margin: three-step returns
    torch.manual_seed(0)
    sample = exp.buffer.sample()
    loss = exp.loss_module(sample.clone())["loss"]

    def q_tot(td, chosen):  # the mixer on per-UAV values [M, N, 1]
        td = td.clone()
        td.set(CHOSEN_ACTION_VALUE, chosen)
        return exp.mixer(td).get("chosen_action_value").squeeze(-1)

    with torch.no_grad():  # before any update the target networks are the online ones
        q = exp.value_net(sample.clone()).get(ACTION_VALUE)
        chosen = q.gather(-1, sample.get(ACTION).unsqueeze(-1))
        nxt = sample.get("next")
        best_next = exp.value_net(nxt.clone()).get(ACTION_VALUE).max(-1, keepdim=True).values
        team = sample.get(("next", *TRAIN_REWARD)).sum((-2, -1))  # the sum over the UAVs
        steps = sample.get(("agents", "steps_to_next_obs"))[:, 0, 0]
        alive = 1.0 - nxt.get("terminated").squeeze(-1).float()
        target = team + exp.cfg.td.gamma ** steps * alive * q_tot(nxt, best_next)
        expected = (q_tot(sample, chosen) - target).pow(2).mean()
    assert loss.item() == pytest.approx(expected.item(), rel=1e-5)
    assert (steps > 1).any()  # the n-step discount was exercised
    if algo == "vdn":
        assert torch.allclose(q_tot(sample, chosen), chosen.sum((-2, -1)))


def test_value_decomposition_under_guide_margin_is_the_recipe_without_its_margin(tmp_path):
    """QMixerLoss has no large-margin term: recipe=guide_margin trains QMIX exactly as
    recipe=base (the same observation, exploration and reward; no guide actions stored)."""
    runs = [_experiment(tmp_path / r, "qmix", f"recipe={r}") for r in ("base", "guide_margin")]
    assert [exp.cfg.td.margin_coef for exp in runs] == [0.0, 1.0]
    batches = []
    for exp in runs:
        assert not exp.algo.learn_guide and GUIDE_ACTION not in exp.algo.keys
        torch.manual_seed(0)
        batches.append(exp.buffer.sample())
    assert (batches[0] == batches[1]).all()


# --- MAPPO / IPPO ---------------------------------------------------------------------------

def _ppo_batch(exp, n: int = 64):
    return exp.algo.batch[:n].clone()


@pytest.mark.parametrize("algo", ["mappo", "ippo"])
def test_ppo_loss_equals_torchrl_clip_ppo_loss_when_every_uav_acts(algo, tmp_path):
    exp = _experiment(tmp_path, algo, "algo.ppo.value_norm=none")
    sub = _ppo_batch(exp)
    sub.set(STATUS, torch.ones_like(sub.get(STATUS)))
    total, parts = exp.algo.masked_loss(exp.loss_module(sub.clone()), sub)
    ppo = exp.cfg.algo.ppo
    ref = ClipPPOLoss(copy.deepcopy(exp.explore_policy), copy.deepcopy(exp.critic),
                      clip_epsilon=ppo.clip_epsilon, entropy_coeff=ppo.entropy_coef,
                      critic_coeff=ppo.critic_coef, loss_critic_type=ppo.loss_critic,
                      clip_value=ppo.clip_value, normalize_advantage=False)
    ref.set_keys(action=ACTION, sample_log_prob=LOG_PROB, value=STATE_VALUE,
                 advantage=ADVANTAGE, value_target=VALUE_TARGET, reward=TRAIN_REWARD,
                 done=AGENT_DONE, terminated=AGENT_TERMINATED)
    ref.loss_mask_key = None
    out = ref(sub.clone())
    for key in ("loss_objective", "loss_entropy", "loss_critic"):
        assert parts[key].item() == pytest.approx(out[key].item(), rel=1e-5, abs=1e-7), key
    assert total.item() == pytest.approx(
        sum(out[k] for k in ("loss_objective", "loss_entropy", "loss_critic")).item(), rel=1e-5)


def test_the_mappo_critic_reading_the_state_once_is_the_same_function(tmp_path):
    exact = _experiment(tmp_path / "exact", "mappo")
    fast = Experiment(compose([*FAST, "algo=mappo", "speed.fast_kernels=true"]), tmp_path / "f")
    assert [e.critic.module[1].module.state_once for e in (exact, fast)] == [False, True]
    assert fast.critic.state_dict().keys() == exact.critic.state_dict().keys()  # one checkpoint
    fast.critic.load_state_dict(exact.critic.state_dict())
    sub = _ppo_batch(exact)
    values = [critic(sub.clone()).get(STATE_VALUE) for critic in (exact.critic, fast.critic)]
    assert values[0].shape == (64, 3, 1) and not torch.equal(values[0], 2 * values[0])
    assert torch.allclose(values[0], values[1], rtol=1e-5, atol=1e-6)
    grads = [torch.autograd.grad(v.square().sum(), list(c.parameters()))
             for v, c in zip(values, (exact.critic, fast.critic))]
    assert all(torch.allclose(a, b, rtol=1e-4, atol=1e-6) for a, b in zip(*grads))


def test_a_mappo_checkpoint_saved_before_the_critic_moved_resumes_exactly(tmp_path):
    base = [*FAST, "algo=mappo", "loop.checkpoint_every=400", "loop.total_frames=1200"]
    whole, split = tmp_path / "whole", tmp_path / "split"
    train(compose(base), whole)
    train(compose([*base, "loop.total_frames=800"]), split)
    last = split / "checkpoints" / "last.pt"  # as saved before: the critic's MLP at stage 2
    ckpt = torch.load(last, weights_only=True)
    new = "critic_network_params.module.1."
    ckpt["loss"] = {k.replace(new, "critic_network_params.module.2.") if k.startswith(new)
                    else k: v for k, v in ckpt["loss"].items()}
    assert any(k.startswith("critic_network_params.module.2.") for k in ckpt["loss"])
    torch.save(ckpt, last)
    train(compose([*base, f"resume={split}"]), tmp_path / "h",
          overrides=[f"resume={split}", "loop.total_frames=1200"])
    assert _rows(split) == _rows(whole)


def _policy_grad(exp, td) -> list[torch.Tensor]:
    total, _ = exp.algo.masked_loss(exp.loss_module(td.clone()), td)
    params = list(exp.logits_net.parameters())
    grads = torch.autograd.grad(total, params, allow_unused=True)
    return [torch.zeros_like(p) if g is None else g for p, g in zip(params, grads)]


@pytest.mark.parametrize("body", ["mlp", "ergn"])
def test_a_faulty_uav_contributes_no_policy_gradient(body, tmp_path):
    exp = _experiment(tmp_path, "mappo", f"algo.body={body}")
    sub = _ppo_batch(exp)
    status = torch.ones_like(sub.get(STATUS))
    status[:, 0] = False  # UAV 0 is faulty at every step: its action has no effect
    sub.set(STATUS, status)
    base = _policy_grad(exp, sub)

    def changed(uav: int):  # another action, old log-probability and advantage for one UAV
        td = sub.clone()
        td.get(ACTION)[:, uav] = (td.get(ACTION)[:, uav] + 1) % 5
        td.get(LOG_PROB)[:, uav] -= 1.0
        td.get(ADVANTAGE)[:, uav] = -3.0 * td.get(ADVANTAGE)[:, uav] + 1.0
        return td

    assert all(torch.allclose(a, b, atol=1e-7) for a, b in zip(base, _policy_grad(exp,
                                                                              changed(0))))
    assert not all(torch.allclose(a, b, atol=1e-7) for a, b in zip(base, _policy_grad(
        exp, changed(1))))  # a healthy UAV's does


def test_the_greedy_ppo_policy_is_the_argmax_of_the_logits(tmp_path):
    exp = _experiment(tmp_path, "ippo", "algo.body=ergn_lstm")
    td = exp.algo.batch[:16].clone()
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        mode = exp.explore_policy(td.clone()).get(ACTION)
    with torch.no_grad():
        greedy = exp.actor(td.clone()).get(ACTION)
        logits = exp.logits_net(td.clone()).get(LOGITS)
    assert torch.equal(greedy, mode) and torch.equal(greedy, logits.argmax(-1))


# --- resume and config errors ---------------------------------------------------------------

def _rows(run_dir) -> list[dict]:
    with open(run_dir / "metrics.csv") as fh:
        return [{k: v for k, v in r.items() if k not in TIMING_COLUMNS}
                for r in csv.DictReader(fh)]


@pytest.mark.parametrize("algo", ["qmix", "mappo"])
def test_an_exact_resume_is_the_run_that_never_stopped(algo, tmp_path):
    base = [*FAST, f"algo={algo}", "loop.checkpoint_every=400", "loop.total_frames=1200"]
    whole, split = tmp_path / "whole", tmp_path / "split"
    train(compose(base), whole)
    train(compose([*base, "loop.total_frames=800"]), split)
    train(compose([*base, f"resume={split}"]), tmp_path / "h",
          overrides=[f"resume={split}", "loop.total_frames=1200"])
    assert _rows(split) == _rows(whole) and len(_rows(whole)) == 3
    wa, wb = (torch.load(r / "checkpoints" / "final.pt", weights_only=True) for r in (whole,
                                                                                    split))
    for key in ("value_net", "loss"):
        assert all(torch.equal(wa[key][k], wb[key][k]) for k in wa[key]), key


@pytest.mark.parametrize("overrides, message", [
    (["algo=mappo", "algo.body=gat"],
     "algo.body='gat'; allowed: mlp | dgn | ergn | ergn_lstm"),
    (["algo=ippo", "algo.ppo.clip_epsilon=0"], "algo.ppo.clip_epsilon=0; allowed: a number in (0"),
    (["algo=mappo", "algo.ppo.value_norm=running"],
     "algo.ppo.value_norm='running'; allowed: popart | none"),
    (["algo=vdn", "algo.body=ergn_lstm", "replay.seq_len=4", "td.n_step=1"],
     "replay.seq_len=4; allowed: 1 with algo=vdn"),
])
def test_bad_algorithm_fields_are_one_line_naming_the_field(overrides, message):
    with pytest.raises(ConfigError, match=None) as err:
        validate_training_config(compose([*FAST, *overrides]))
    assert message in str(err.value) and "\n" not in str(err.value)


# --- the entry points, end to end -----------------------------------------------------------

def _main(module: str, argv: list[str], monkeypatch):
    """``python -m <module> <argv>`` in this process (Hydra's main with these arguments)."""
    import importlib

    from ergn_rl.config.cli import run_entry_point

    mod = importlib.import_module(module)
    monkeypatch.setattr(sys, "argv", [module, *argv])
    if module == "ergn_rl.select":
        return mod.main(argv)
    prepare = getattr(mod, "claim_run_dir", None) or getattr(mod, "check_before_hydra", None)
    return run_entry_point(mod.main, argv, prepare=prepare)


@pytest.mark.parametrize("algo", ALGOS)
def test_train_checkpoint_resume_evaluate_select(algo, tmp_path, monkeypatch, capsys):
    run = tmp_path / "run"
    args = [*TINY, f"algo={algo}", "loop.total_frames=800", "loop.checkpoint_every=400",
            "eval.episodes=2", "logger=none", "loop.progress=off"]
    _main("ergn_rl.train", [*args, f"hydra.run.dir={run}"], monkeypatch)
    assert json.loads((run / "summary.json").read_text())["eval"]["label"] == algo
    _main("ergn_rl.train", [*args, f"resume={run}", "loop.total_frames=1200",
                            f"hydra.run.dir={tmp_path / 'resume'}"], monkeypatch)
    rows = _rows(run)
    assert [int(r["frames"]) for r in rows] == [400, 800, 1200]
    assert all(r["loss"] not in ("", "nan") for r in rows[1:])
    ckpt = torch.load(run / "checkpoints" / "final.pt", weights_only=True)
    assert ckpt["counters"]["frames"] == 1200 and ckpt["format_version"] == 2
    out = tmp_path / "eval"
    _main("ergn_rl.evaluate", [f"checkpoint={run}", "episodes=2", "gif=false", "env.uavs=3",
                               f"out_dir={out}", f"hydra.run.dir={out}"], monkeypatch)
    assert json.loads((out / "summary.json").read_text())["label"] == algo
    _main("ergn_rl.select", [str(run), "--episodes", "2"], monkeypatch)
    assert (run / "checkpoints" / "best.pt").is_file() and "best:" in capsys.readouterr().out
    policy, env = load_policy(run / "checkpoints" / "best.pt", batch_size=[2])
    assert env.rollout(3, policy).get(ACTION).shape == (2, 3, 3)


def test_a_mixer_or_central_critic_run_refuses_another_swarm_size_on_resume(tmp_path):
    run = tmp_path / "run"
    train(compose([*FAST, "algo=qmix", "loop.total_frames=400"]), run)
    with pytest.raises(ConfigError, match=r"env\.uavs=4 cannot change on resume"):
        train(compose([*FAST, "algo=qmix", f"resume={run}", "env.uavs=4"]), tmp_path / "h",
              overrides=[f"resume={run}", "env.uavs=4"])


def test_ergn_ppo_is_one_command_and_its_actor_exports_to_onnx(tmp_path, monkeypatch):
    pytest.importorskip("onnxruntime")
    from omegaconf import OmegaConf

    from ergn_rl.export import export_checkpoint

    run = tmp_path / "run"
    _main("ergn_rl.train", [*FAST, "algo=mappo", "algo.body=ergn", "loop.total_frames=400",
                            f"hydra.run.dir={run}"], monkeypatch)
    info = export_checkpoint(OmegaConf.create({
        "checkpoint": str(run), "out": str(tmp_path / "actor.onnx"), "seed": 0,
        "n_agents_example": None, "max_agents": 16, "opset": None, "verify": True,
        "verify_uavs": 5}))
    assert info["verify"]["agreement"] == 1.0 and info["verify"]["uavs"] == 5
    assert info["verify"]["max_abs_q_diff"] < 1e-4  # the logits
