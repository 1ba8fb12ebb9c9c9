"""Test-time action noise (``ergn_rl.policies.noise``): each UAV of each world tosses its own
coin; eps=0 is the greedy policy bit for bit; the evaluate and select CLIs take it."""

from __future__ import annotations

import json

import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModuleBase

from ergn_rl.envs import make_env, observation_dim
from ergn_rl.envs.keys import ACTION, STATUS
from ergn_rl.evaluation import evaluate_policy, rollout
from ergn_rl.policies import make_qvalue_actor, make_value_network, value_net_primers
from ergn_rl.policies.noise import ActionNoise, noise_seed, with_action_noise
from ergn_rl.policies.scripted import FrontierExplorer
from ergn_rl.report import _variant_label
from tests.conftest import run_cli

SMALL = dict(size=8, uavs=3, max_steps=50)


class Constant(TensorDictModuleBase):
    """Writes action ``value`` for every UAV: index ``[W, N]`` or one-hot ``[W, N, 5]``."""

    in_keys, out_keys = [STATUS], [ACTION]

    def __init__(self, value: int = 0, one_hot: bool = False) -> None:
        super().__init__()
        self.value, self.one_hot = value, one_hot

    def forward(self, td):
        status = td.get(STATUS)
        action = torch.full(status.shape, self.value, dtype=torch.long, device=status.device)
        if self.one_hot:
            action = torch.nn.functional.one_hot(action, 5)
        td.set(ACTION, action)
        return td


def _worlds(w: int, n: int, device="cpu") -> TensorDict:
    agents = TensorDict({"status": torch.ones(w, n, dtype=torch.bool, device=device)}, [w, n])
    return TensorDict({"agents": agents}, [w], device=device)


def _act(policy, w=2000, n=10, steps=1, device="cpu") -> torch.Tensor:
    return torch.stack([policy(_worlds(w, n, device)).get(ACTION) for _ in range(steps)])


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    """A DGN checkpoint trained for 800 frames on env=small (two checkpoints to select from)."""
    from tests.conftest import TINY

    run = tmp_path_factory.mktemp("noise") / "dgn"
    overrides = [o for o in TINY if not o.startswith(("loop.total_frames", "eval.episodes",
                                                       "loop.checkpoint_every"))]
    run_cli("ergn_rl.train", ["algo=dgn", *overrides, "loop.total_frames=800",
                              "loop.checkpoint_every=400", "eval.episodes=0",
                              f"hydra.run.dir={run}"])
    return run


def _greedy(seed: int) -> tuple:
    """An (untrained, seeded) ERGN-LSTM greedy actor and a fresh env of 6 small worlds of 20
    steps."""
    torch.manual_seed(0)
    net = make_value_network("ergn_lstm", observation_dim(**SMALL), hidden=16, q_hidden=(16,),
                             lstm_hidden=8)
    scenario = dict(SMALL, max_steps=20)
    env = make_env(scenario, 6, "cpu", seed, tuple(value_net_primers(net, SMALL["uavs"])))
    return make_qvalue_actor(net, env.full_action_spec_unbatched).eval(), env


def test_eps_zero_is_the_greedy_rollout_bit_for_bit():
    greedy, _ = rollout(*_greedy(3))
    policy, env = _greedy(3)
    assert with_action_noise(policy, 0.0, 3) is policy  # nothing wrapped, nothing drawn
    state = torch.random.get_rng_state()
    wrapped, _ = rollout(ActionNoise(policy, 0.0, seed=noise_seed(3)), env)
    assert torch.equal(torch.random.get_rng_state(), state)
    assert (greedy == wrapped).all()
    policy, env = _greedy(3)
    noisy, _ = rollout(ActionNoise(policy, 0.3, seed=noise_seed(3)), env)
    assert not torch.equal(noisy.get("position"), greedy.get("position"))


def test_eps_one_is_uniform_for_every_uav(device):
    actions = _act(ActionNoise(Constant(2), 1.0, seed=0, device=device), device=device)
    assert actions.device.type == device.type
    counts = torch.bincount(actions.flatten().cpu(), minlength=5).double()
    expected = actions.numel() / 5
    assert ((counts - expected) ** 2 / expected).sum() < 30  # chi2(4): p < 1e-5
    per_uav = torch.stack([torch.bincount(actions[..., j].flatten().cpu(), minlength=5)
                           for j in range(actions.shape[-1])]).double()
    assert ((per_uav - 400) ** 2 / 400).sum(1).max() < 30  # each UAV uniform, 2000 draws


def test_coins_are_per_uav_not_per_world():
    actions = _act(ActionNoise(Constant(4), 0.3, seed=1), w=500, n=10)[0]
    changed = (actions != 4).sum(-1)  # 0.3 * 4/5 of the UAVs change their action
    assert ((changed > 0) & (changed < 10)).float().mean() > 0.9
    assert abs((actions != 4).float().mean().item() - 0.24) < 0.02


def test_same_seed_same_actions_other_seed_other_actions():
    a, b, c = (_act(ActionNoise(Constant(0), 0.2, seed=s), w=100, steps=5) for s in (7, 7, 8))
    assert torch.equal(a, b) and not torch.equal(a, c)


def test_one_hot_layout_gets_the_same_noise_as_the_index_one():
    index = _act(ActionNoise(Constant(1), 0.5, seed=5), w=300, steps=3)
    one_hot = _act(ActionNoise(Constant(1, one_hot=True), 0.5, seed=5), w=300, steps=3)
    assert one_hot.shape == (*index.shape, 5) and one_hot.dtype == torch.long
    assert (one_hot.sum(-1) == 1).all() and torch.equal(one_hot.argmax(-1), index)


@pytest.mark.parametrize("bad", [1.5, -0.1, "x", True])
def test_a_bad_epsilon_is_refused(bad):
    with pytest.raises(ValueError, match="act_epsilon"):
        ActionNoise(Constant(), bad)


def test_scripted_policies_take_noise_deterministically():
    a = evaluate_policy(FrontierExplorer(), SMALL, episodes=4, seed=2, act_epsilon=0.1)
    b = evaluate_policy(FrontierExplorer(), SMALL, episodes=4, seed=2, act_epsilon=0.1)
    assert torch.equal(a.coverage_curve, b.coverage_curve)


def test_report_names_the_noise():
    cfg = {"algo": {"name": "dgn"}, "recipe_name": "guide_margin"}
    assert _variant_label(cfg) == "dgn [guide_margin]"
    assert _variant_label(cfg, 0.01) == "dgn [guide_margin, eps 0.01]"
    assert _variant_label({**cfg, "recipe_name": "default"}, 0.02) == "dgn [base, eps 0.02]"


@pytest.mark.slow
def test_evaluate_cli_records_act_epsilon_and_refuses_bad_values(tiny_run, tmp_path):
    out = tmp_path / "eps"
    run_cli("ergn_rl.evaluate", [f"checkpoint={tiny_run}", "episodes=3", "gif=false",
                                 "act_epsilon=0.02", f"out_dir={out}", f"hydra.run.dir={out}"])
    summary = json.loads((out / "summary.json").read_text())
    assert summary["act_epsilon"] == 0.02 and summary["label"] == "dgn [eps 0.02]"
    for bad in ("1.5", "-0.1", "x"):
        where = tmp_path / f"bad{bad}"
        proc = run_cli("ergn_rl.evaluate", [f"checkpoint={tiny_run}", f"act_epsilon={bad}",
                                            f"out_dir={where}", f"hydra.run.dir={where}"],
                       check=False)
        assert proc.returncode != 0 and len(proc.stderr.strip().splitlines()) == 1
        assert "act_epsilon" in proc.stderr and not where.exists()


@pytest.mark.slow
def test_select_cli_validates_under_noise(tiny_run):
    proc = run_cli("ergn_rl.select", [str(tiny_run), "--episodes", "2", "--act-epsilon", "2"],
                   check=False)
    assert proc.returncode != 0 and "act_epsilon" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1
    run_cli("ergn_rl.select", [str(tiny_run), "--episodes", "2", "--act-epsilon", "0.05"])
    ckpt = torch.load(tiny_run / "checkpoints" / "best.pt", weights_only=True)
    assert ckpt["selected_from"]["act_epsilon"] == 0.05
