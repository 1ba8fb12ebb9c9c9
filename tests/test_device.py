"""The device paths: every test that takes the ``device`` fixture runs where
``$ERGN_TEST_DEVICE`` says (``cpu`` unless set; ``scripts/gpu_check.sh`` sets ``cuda``).

Each checks behaviour on ``device`` against the CPU: the environment step for step (a seed gives
the same episodes on every device), the modules' forward and backward, the fused loss against
``DQNLoss``, the scripted policies and the evaluation, a tiny training whose checkpoint then runs
on the CPU. Integers and booleans must match exactly; floats exactly on CPU and to TF32 rounding
on CUDA (cuDNN's LSTM uses TF32 by default). The last tests run on the CPU only: ``device=cuda``
without CUDA is one config line, and the GPU check script's logic in ``--dry-run`` mode.
"""

from __future__ import annotations

import csv
import math
import os
import subprocess
import sys

import pytest
import torch
from tensordict import TensorDict
from torchrl.envs.utils import ExplorationType, set_exploration_type, step_mdp
from torchrl.modules import set_recurrent_mode
from torchrl.objectives import SoftUpdate

from ergn_rl.config import ConfigError, resolve_device
from ergn_rl.envs import UAVExplorationEnv, make_env, scenario_fields
from ergn_rl.envs.keys import ACTION_VALUE, RECURRENT_STATE_C, RECURRENT_STATE_H
from ergn_rl.evaluation import evaluate_policy
from ergn_rl.evaluation.faults import fault_stats
from ergn_rl.modules import AgentLSTM, rescue_mask
from ergn_rl.policies import (
    load_policy,
    make_qvalue_actor,
    make_value_net_from_cfg,
    make_value_network,
    value_net_primers,
)
from ergn_rl.policies.checkpoint import load_checkpoint
from ergn_rl.policies.frontier import FrontierExplorer, ReferenceFrontierExplorer
from ergn_rl.policies.grid import GUIDE_MASK
from ergn_rl.policies.scripted import SCRIPTED, make_scripted_policy
from ergn_rl.training import builders as B
from ergn_rl.training.exploration import GUIDE_ACTION, GuidedEGreedy
from ergn_rl.training.fused_loss import ForeachSoftUpdate, FusedDQNLoss, dqn_loss_like
from ergn_rl.training.loop import train
from ergn_rl.training.n_step import n_step_returns
from ergn_rl.training.replay import transition_keys
from tests.conftest import ROOT, TINY, compose, run_cli
from tests.test_fused_loss import _run

pytestmark = pytest.mark.filterwarnings("ignore:No target network updater")

ACTION = ("agents", "action")
#: a small world with every observation feature: frontier sensors, beacons, near offsets
SMALL = dict(size=9, uavs=5, max_steps=30, sense_radius=3, beacon_radius=4, energy_init=(3, 12))
#: the int32 work-map path (N * K > 125 explore entries) and the direction-only neighbours
WIDE = dict(size=12, uavs=6, max_steps=30, explore_radius=2, near_offsets=False,
            frontier_sensors=False, energy_init=(3, 12))


def same(a, b, device) -> None:
    """``a`` (on ``device``) equals ``b`` (CPU): exactly, floats to TF32 rounding on CUDA."""
    assert a.device.type == device.type, (a.device, device)
    a = a.cpu()
    if a.is_floating_point() and device.type != "cpu":
        torch.testing.assert_close(a, b, rtol=1e-2, atol=1e-3)
    else:
        assert a.dtype == b.dtype and torch.equal(a, b), (a, b)


def same_td(a, b, device) -> None:
    assert set(a.keys(True, True)) == set(b.keys(True, True))
    for key in b.keys(True, True):
        same(a.get(key), b.get(key), device)


def random_actions(steps: int, shape, seed: int = 0) -> list[torch.Tensor]:
    gen = torch.Generator().manual_seed(seed)
    return [torch.randint(5, shape, generator=gen) for _ in range(steps)]


# --- the environment -------------------------------------------------------------------------
def test_hand_worked_fault_and_rescue_on_device(device):
    """tests/test_env_rules.py's case: a UAV runs dry and is rescued in the same step."""
    env = UAVExplorationEnv(size=5, uavs=2, rescue_energy=20, device=device, seed=0)
    given = TensorDict({"agents": {"position": torch.tensor([[2, 2], [2, 4]]),
                                   "energy": torch.tensor([1, 10])}}, [])
    td = env.reset(given, set_state=True)
    td["agents", "action"] = torch.tensor([4, 1], device=device)  # hover, backward
    nxt = env.step(td)["next"]
    assert nxt["agents", "position"].tolist() == [[2, 2], [2, 3]]
    assert nxt["agents", "energy"].tolist() == [20, 9]
    assert nxt["faults"].item() == 1 and nxt["repaired"].item() == 1
    glob = (3 - 25) / 100
    assert nxt["agents", "reward"].squeeze(-1).tolist() == pytest.approx([glob, 10 + glob])
    assert all(v.device.type == device.type for v in nxt.values(True, True))


@pytest.mark.parametrize("scenario", [SMALL, WIDE], ids=["small", "wide"])
def test_env_steps_as_on_the_cpu(device, scenario):
    """Same seed, same actions: every emitted tensor equals the CPU env's, through random
    resets, a partial reset and the episode ends; the specs live on the device."""
    envs = [UAVExplorationEnv(**scenario, batch_size=[6], device=d, seed=3)
            for d in (device, "cpu")]
    assert all(s.device.type == device.type for s in envs[0].full_observation_spec.values(
        True, True))
    tds = [env.reset() for env in envs]
    for t, action in enumerate(random_actions(40, (6, scenario["uavs"]))):
        for i, env in enumerate(envs):
            tds[i]["agents", "action"] = action.to(env.device)
            tds[i] = env.step(tds[i])
        same_td(tds[0], tds[1], device)
        tds = [step_mdp(td) for td in tds]
        if t in (9, 29):  # worlds 1 and 4 start over (TorchRL's "_reset" mask)
            mask = torch.zeros(6, 1, dtype=torch.bool)
            mask[[1, 4]] = True
            tds = [env.reset(td.set("_reset", mask.to(env.device)), set_state=False)
                   for env, td in zip(envs, tds)]


def test_env_moves_to_another_device_mid_episode(device):
    """``env.to(device)`` moves the tables and every world's state: the episode continues as
    on the CPU (a TransformedEnv moves its base env the same way)."""
    moved, ref = (make_env(SMALL, 4, "cpu", 5) for _ in range(2))
    actions = random_actions(20, (4, SMALL["uavs"]), seed=1)
    tds = [moved.reset(), ref.reset()]
    for t, action in enumerate(actions):
        if t == 7:
            moved.to(device)
            tds[0] = tds[0].to(device)
        for i, env in enumerate((moved, ref)):
            tds[i] = step_mdp(env.step(tds[i].set(ACTION, action.to(env.device))))
        if t >= 7:
            same_td(tds[0], tds[1], device)


def test_world_state_of_a_device_env_continues_on_the_cpu(device):
    """``world_state`` (exact resume) of an env on ``device`` loads into a CPU env, whose
    next episodes (random resets included) are the device env's."""
    envs = [UAVExplorationEnv(**SMALL, batch_size=[3], device=d, seed=2) for d in (device, "cpu")]
    td = envs[0].reset()
    for action in random_actions(12, (3, SMALL["uavs"]), seed=2):
        td = step_mdp(envs[0].step(td.set(ACTION, action.to(device))))
    envs[1].load_world_state(envs[0].world_state())
    for env in envs:
        env.reset(TensorDict({"_reset": torch.ones(3, 1, dtype=torch.bool, device=env.device)},
                             [3], device=env.device), set_state=False)
    same(envs[0].positions, envs[1].positions, device)
    same(envs[0].explored, envs[1].explored, device)


# --- the modules -------------------------------------------------------------------------------
NETS = [dict(variant="dqn"), dict(variant="dgn"), dict(variant="ergn"),
        dict(variant="ergn_lstm"), dict(variant="ergn_lstm", lstm_layers=2,
                                        lstm_position="before_gat", heads=2, dueling=True)]
SMALL_OBS = UAVExplorationEnv.observation_dim(**SMALL)


def _inputs(layers: int, n_worlds: int = 6, steps: int = 8, seed: int = 0) -> TensorDict:
    """Observations of a CPU rollout under random actions, flattened to ``[worlds * steps]``,
    with random stored LSTM states (``layers`` of 8) and random episode starts."""
    env = make_env(SMALL, n_worlds, "cpu", seed)
    td = env.rollout(steps, break_when_any_done=False).reshape(-1)
    gen = torch.Generator().manual_seed(seed)
    rows = td.shape[0]
    for key in (RECURRENT_STATE_H, RECURRENT_STATE_C):
        td.set(key, torch.randn(rows, SMALL["uavs"], layers, 8, generator=gen))
    td.set("is_init", torch.rand(rows, 1, generator=gen) < 0.3)
    return td.select("is_init", ("agents", "observation"), ("agents", "adjacency"),
                     ("agents", "status"), RECURRENT_STATE_H, RECURRENT_STATE_C)


def _forward_backward(net, td):
    """``(Q-values, next LSTM states, gradients by name)`` of a weighted sum of the Q-values."""
    out = net(td)
    q = out.get(ACTION_VALUE)
    weight = torch.linspace(-1, 1, q.numel()).view(q.shape).to(q.device)
    (q * weight).sum().backward()
    nxt = [out.get(("next", *k)) for k in (RECURRENT_STATE_H, RECURRENT_STATE_C)
           if ("next", *k) in out.keys(True)]
    return q.detach(), [s.detach() for s in nxt], {n: p.grad for n, p in net.named_parameters()}


@pytest.mark.parametrize("spec", NETS, ids=lambda s: "-".join(map(str, s.values())))
def test_value_networks_forward_and_backward_as_on_the_cpu(device, spec):
    spec = {"hidden": 16, "q_hidden": (16,), "lstm_hidden": 8, "lstm_layers": 1, **spec}
    torch.manual_seed(0)
    ref = make_value_network(obs_dim=SMALL_OBS, **spec)
    net = make_value_network(obs_dim=SMALL_OBS, device=device, **spec)
    net.load_state_dict(ref.state_dict())
    assert all(p.device.type == device.type for p in net.parameters())
    td = _inputs(spec["lstm_layers"])
    q, nxt, grads = _forward_backward(net, td.to(device))
    q_ref, nxt_ref, grads_ref = _forward_backward(ref, td.clone())
    same(q, q_ref, device)
    for s, s_ref in zip(nxt, nxt_ref, strict=True):
        same(s, s_ref, device)
    assert all(g is not None for g in grads_ref.values())
    for name, grad in grads_ref.items():
        same(grads[name], grad, device)


def test_rescue_mask_on_device_is_the_cpu_mask(device):
    gen = torch.Generator().manual_seed(0)
    adjacency = torch.rand(64, 12, 12, generator=gen) < 0.25
    adjacency = adjacency | adjacency.transpose(-1, -2)
    status = torch.rand(64, 12, generator=gen) < 0.6
    same(rescue_mask(adjacency.to(device), status.to(device)), rescue_mask(adjacency, status),
         device)


def test_lstm_sequence_mode_from_stored_two_layer_states_as_on_the_cpu(device):
    """Sequence training's unroll (``[B, T, N]`` under recurrent mode) from stored states of a
    two-layer LSTM (a transposed, non-contiguous state that cuDNN refuses), with resets."""
    torch.manual_seed(0)
    ref = AgentLSTM(6, 8, 2, step_mode=False)
    lstm = AgentLSTM(6, 8, 2, step_mode=False, device=device)
    lstm.load_state_dict(ref.state_dict())
    gen = torch.Generator().manual_seed(1)
    b, t, n = 3, 5, 4
    agents = TensorDict({"embedding": torch.randn(b, t, n, 6, generator=gen),
                         "recurrent_state_h": torch.randn(b, t, n, 2, 8, generator=gen),
                         "recurrent_state_c": torch.randn(b, t, n, 2, 8, generator=gen)},
                        [b, t, n])
    td = TensorDict({"agents": agents, "is_init": torch.rand(b, t, 1, generator=gen) < 0.3},
                    [b, t])
    outs = []
    for module, data in ((lstm, td.to(device)), (ref, td.clone())):
        with set_recurrent_mode(True):
            out = module(data)
        memory = out.get(("agents", "memory"))
        memory.sum().backward()
        outs.append((memory.detach(), out.get(("next", "agents", "recurrent_state_c")).detach(),
                     module.lstm.weight_hh_l1.grad))
    for a, b_ in zip(*outs, strict=True):
        same(a, b_, device)


# --- the loss ----------------------------------------------------------------------------------
def _sample(variant: str, device):
    """``(cfg, actor, sample)``: 48 transitions (three-step returns) of a rollout on
    ``device``, post-processed and stored as the loop does."""
    cfg = compose([*TINY, f"algo={variant}", "env.max_steps=10"])
    scenario = scenario_fields(cfg.env)
    torch.manual_seed(0)
    net = make_value_net_from_cfg(cfg.algo, UAVExplorationEnv.observation_dim(**scenario), device)
    primers = tuple(value_net_primers(net, scenario["uavs"]))
    env = make_env(scenario, 4, device, 0, primers)
    actor = make_qvalue_actor(net, env.full_action_spec_unbatched)
    with torch.no_grad():
        batch = B.make_postproc(cfg.reward, cfg.env)(env.rollout(24, actor,
                                                                 break_when_any_done=False))
    keys = transition_keys(net, keep_next_state=True)
    transitions = n_step_returns(batch.select(*keys), 3, float(cfg.td.gamma)).reshape(-1)
    rows = torch.randperm(transitions.shape[0], generator=torch.Generator().manual_seed(1))
    return cfg, actor, transitions[rows[:48].to(device)].clone()


@pytest.mark.parametrize("variant", ["ergn", "ergn_lstm"])
def test_fused_loss_is_dqn_loss_on_device(device, variant):
    """The loop's loss (``FusedDQNLoss``, double DQN, three-step returns) against torchrl's
    ``DQNLoss`` on the same device: loss, priorities and gradients."""
    cfg, actor, sample = _sample(variant, device)
    fused, _ = B.make_loss(actor, cfg.td)
    reference = dqn_loss_like(fused)
    gen = torch.Generator().manual_seed(2)
    with torch.no_grad():  # move the target off the online network: double DQN matters
        for p in reference.target_value_network_params.values(True, True):
            p.add_(0.1 * torch.randn(p.shape, generator=gen).to(p.device))
    fused = FusedDQNLoss.from_dqn(reference)
    assert fused.fused
    params = list(actor.parameters())
    value, grads, td_error = _run(fused, sample, params)
    got = [value, td_error, *grads]
    value, grads, td_error = _run(reference, sample, params)
    want = [t.cpu() for t in (value, td_error, *grads)]
    assert math.isfinite(float(got[0]))
    for a, b in zip(got, want, strict=True):
        same(a, b, device)


def test_foreach_soft_update_on_device_is_soft_update(device):
    cfg, actor, _ = _sample("dgn", device)
    fused = B.make_loss(actor, cfg.td)[0]
    reference = dqn_loss_like(fused)
    slow, fast = SoftUpdate(reference, tau=0.3), ForeachSoftUpdate(fused, tau=0.3)
    with torch.no_grad():
        for p in actor.parameters():
            p.add_(torch.randn(p.shape, generator=torch.Generator().manual_seed(0)).to(p.device))
    for _ in range(2):
        slow.step()
        fast.step()
    pairs = zip(fused.target_value_network_params.values(True, True),
                reference.target_value_network_params.values(True, True))
    for a, b in pairs:
        same(a, b.cpu(), device)


# --- the scripted policies and the evaluation ---------------------------------------------------
def _states(seed: int = 0, worlds: int = 8, n: int = 6, size: int = 9) -> TensorDict:
    gen = torch.Generator().manual_seed(seed)
    agents = TensorDict({"position": torch.randint(0, size, (worlds, n, 2), generator=gen),
                         "status": torch.rand(worlds, n, generator=gen) < 0.7}, [worlds, n])
    explored = torch.rand(worlds, size, size, generator=gen) < 0.5
    return TensorDict({"agents": agents, "explored": explored}, [worlds])


@pytest.mark.parametrize("seed", range(3))
def test_frontier_explorers_decide_on_device_as_on_the_cpu(device, seed):
    td = _states(seed)
    want = FrontierExplorer()(td.clone()).get(ACTION)
    on_device = td.to(device)
    same(FrontierExplorer()(on_device.clone()).get(ACTION), want, device)
    same(ReferenceFrontierExplorer()(on_device.clone()).get(ACTION), want, device)
    need = torch.rand(td.shape[0], 6, generator=torch.Generator().manual_seed(seed)) < 0.5
    masked = FrontierExplorer()(td.clone().set(GUIDE_MASK, need)).get(ACTION)
    same(FrontierExplorer()(on_device.clone().set(GUIDE_MASK, need.to(device))).get(ACTION),
         masked, device)


def test_guided_egreedy_on_device_takes_and_records_the_guides_actions(device):
    td = _states(4).to(device)
    td.set(ACTION, torch.full((8, 6), 4, device=device))
    guide = FrontierExplorer()(td.clone()).get(ACTION)
    module = GuidedEGreedy(FrontierExplorer(), eps_init=1.0, uniform=0.0, device=device,
                           record_key=GUIDE_ACTION)
    assert module.eps.device.type == device.type
    with set_exploration_type(ExplorationType.RANDOM):
        out = module(td.clone())
    assert out.get(ACTION).device.type == device.type
    assert torch.equal(out.get(ACTION), guide) and torch.equal(out.get(GUIDE_ACTION), guide)


@pytest.mark.parametrize("name", sorted(SCRIPTED))
def test_evaluation_of_the_scripted_policies_on_device_is_the_cpu_one(device, name):
    """``evaluate_policy(device=...)``: the same episodes, decisions and metrics as on the
    CPU (the random policy draws on the CPU, the local explorer's tables follow its env)."""
    results = []
    for d in (device, torch.device("cpu")):
        env = UAVExplorationEnv(**SMALL, device=d)
        policy = make_scripted_policy(name, env, seed=1)
        results.append(evaluate_policy(policy, SMALL, episodes=4, seed=7, device=d))
    for field in ("coverage_curve", "healthy_curve", "repaired", "faults", "full_step"):
        assert torch.equal(getattr(results[0], field), getattr(results[1], field)), field
    torch.testing.assert_close(results[0].episode_return, results[1].episode_return)


def test_fault_stats_of_a_trajectory_on_device(device):
    gen = torch.Generator().manual_seed(0)
    status = torch.rand(3, 31, SMALL["uavs"], generator=gen) < 0.7
    pos = torch.randint(0, SMALL["size"], (*status.shape, 2), generator=gen)
    got, want = fault_stats(pos.to(device), status.to(device)), fault_stats(pos, status)
    assert got.keys() == want.keys()
    for key, value in want.items():
        if isinstance(value, torch.Tensor):
            same(got[key], value, device)
        else:
            assert got[key] == value


def test_a_learned_policy_evaluates_on_device(device):
    net = make_value_network("ergn_lstm", SMALL_OBS, hidden=16, q_hidden=(16,), lstm_hidden=8,
                             device=device)
    actor = make_qvalue_actor(net, UAVExplorationEnv(**SMALL).full_action_spec_unbatched
                              .to(device))
    result = evaluate_policy(actor, SMALL, episodes=3, seed=0, device=device,
                             primers=tuple(value_net_primers(net, SMALL["uavs"])))
    curve = result.coverage_curve
    assert curve.device.type == "cpu" and curve.shape == (3, SMALL["max_steps"] + 1)
    assert bool((curve[:, 1:] >= curve[:, :-1]).all()) and int(curve.max()) <= 81


# --- training ----------------------------------------------------------------------------------
def _losses(run_dir) -> list[float]:
    """The losses of ``metrics.csv``'s rows after learning started."""
    with open(run_dir / "metrics.csv") as fh:
        return [float(r["loss"]) for r in csv.DictReader(fh) if int(r["updates"]) > 0]


@pytest.mark.parametrize("extra", [
    ["algo=ergn_lstm"],  # the default recipe: guided exploration, fused loss, soft target
    ["algo=ergn_lstm", "algo.lstm_layers=2", "replay.seq_len=4", "replay.burn_in=2",
     "td.n_step=1", "td.target_update=hard"],  # sequence training, hard target copies
], ids=["default", "sequences"])
def test_tiny_training_on_device_and_its_checkpoint_on_the_cpu(device, extra, tmp_path):
    cfg = compose([*TINY, *extra, f"device={device}", "eval.episodes=2"])
    summary = train(cfg, tmp_path)
    assert summary["frames"] >= 1600 and summary["updates"] > 0
    losses = _losses(tmp_path)
    assert losses and all(math.isfinite(x) for x in losses), losses
    final = tmp_path / "checkpoints" / "final.pt"
    ckpt = load_checkpoint(final, map_location="cpu")
    assert all(t.device.type == "cpu" for t in ckpt["value_net"].values())
    policy, env = load_policy(final, batch_size=[2], seed=0, device="cpu")
    assert all(p.device.type == "cpu" for p in policy.parameters())
    rollout = env.rollout(5, policy)
    assert rollout.get(ACTION).shape == (2, 5, 3)


def test_the_collector_acts_with_the_learners_weights_on_device(device, tmp_path):
    """The collector's policy is the learner's (no stale copy made for the device), and its
    batches come on the device."""
    from ergn_rl.training.experiment import Experiment

    exp = Experiment(compose([*TINY, "algo=ergn_lstm", f"device={device}"]), tmp_path)
    exp.build_data()
    try:
        acting = {p.data_ptr() for p in exp.collector.policy.parameters()}
        assert {p.data_ptr() for p in exp.actor.parameters()} <= acting
        batch = next(iter(exp.collector))
        assert batch.get(ACTION).device.type == device.type
    finally:
        exp.collector.shutdown()


# --- CPU only: the one-line error, and the GPU check script ------------------------------------
NO_CUDA = "error: invalid config: device='cuda'; CUDA is not available on this machine " \
          "(allowed here: cpu | auto)"


def test_cuda_without_cuda_is_one_config_line(tmp_path):
    """``python -m ergn_rl.train device=cuda``; hidden GPUs (``CUDA_VISIBLE_DEVICES=``) stand
    for a machine without CUDA. (``ergn_rl.evaluate`` checks ``device`` the same way.)"""
    proc = run_cli("ergn_rl.train", [*TINY, "device=cuda", f"hydra.run.dir={tmp_path / 'run'}"],
                   check=False, extra_env={"CUDA_VISIBLE_DEVICES": ""})
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [NO_CUDA]
    assert not (tmp_path / "run" / "metrics.csv").exists()


def test_resolve_device_without_cuda(monkeypatch):
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    assert resolve_device("auto") == torch.device("cpu") == resolve_device("cpu")
    for name in ("cuda", "cuda:1"):
        with pytest.raises(ConfigError, match="CUDA is not available"):
            resolve_device(name)


def gpu_check(tmp_path, *args, **env) -> subprocess.CompletedProcess:
    """``bash scripts/gpu_check.sh ARGS`` with this interpreter, outputs in ``tmp_path/out``."""
    env = {**os.environ, "OUT": str(tmp_path / "out"), "PYTHON_BIN": sys.executable,
           "OMP_NUM_THREADS": "1", **env}
    return subprocess.run(["bash", "scripts/gpu_check.sh", *args], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=600)


@pytest.mark.slow
def test_gpu_check_dry_run_runs_every_step_and_summarises(tmp_path):
    proc = gpu_check(tmp_path, "--dry-run")
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    summary = (tmp_path / "out" / "summary.txt").read_text()
    assert summary == proc.stdout  # (the progress lines go to stderr)
    for step in ("a device tests", "b short training", "c timed segment"):
        assert step in summary
    assert summary.count("PASS") == 4 and "FAIL" not in summary
    assert "world-steps/s after the warm-up" in summary and "projected" not in summary
    assert (tmp_path / "out" / "c_metrics.csv").is_file()


def test_gpu_check_fails_when_a_step_fails(tmp_path):
    proc = gpu_check(tmp_path, "--dry-run", GPU_CHECK_STEPS="b",
                     GPU_CHECK_TRAIN_EXTRA="td.gamma=1.5")
    assert proc.returncode == 1
    lines = (tmp_path / "out" / "summary.txt").read_text().splitlines()
    assert lines[1].split() == ["b", "short", "training", "FAIL", "training", "exit", "2:",
                                "error:", "invalid", "config:", "td.gamma=1.5;", "allowed:", "a",
                                "number", "in", "[0,", "1]"]
    assert lines[-1].startswith("result") and "FAIL" in lines[-1] and len(lines) == 4


def test_gpu_check_without_a_gpu_stops_at_once(tmp_path):
    proc = gpu_check(tmp_path, CUDA_VISIBLE_DEVICES="")
    assert proc.returncode == 1
    assert "sees no CUDA device" in proc.stdout and not (tmp_path / "out" / "a_tests.log").exists()
