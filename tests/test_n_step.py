"""n-step returns: a hand-worked batch, a brute-force property, the TD target's gamma ** m, the
config checks and an end-to-end run."""

from __future__ import annotations

import csv

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from omegaconf import OmegaConf
from tensordict import TensorDict

from ergn_rl.config import validate_config
from ergn_rl.envs import make_env, scenario_fields
from ergn_rl.policies import make_qvalue_actor, make_value_net_from_cfg
from ergn_rl.training import builders as B
from ergn_rl.training.loop import train
from ergn_rl.training.n_step import STEPS_KEY, n_step_returns
from ergn_rl.training.replay import transition_keys
from tests.conftest import compose


def _batch(reward: torch.Tensor, done: torch.Tensor) -> TensorDict:
    """Transitions ``[W, T]`` with per-agent rewards ``[W, T, N]`` and world dones ``[W, T]``;
    ``("next", "t")`` and ``("next", "agents", "obs")`` record the step each "next" came from."""
    W, T, N = reward.shape
    t = torch.arange(T).expand(W, T)
    agents = TensorDict({"train_reward": reward.unsqueeze(-1),
                         "done": done.unsqueeze(-1).expand(W, T, N).unsqueeze(-1),
                         "obs": t.unsqueeze(-1).expand(W, T, N).float()}, [W, T, N])
    return TensorDict({"next": {"t": t, "agents": agents},
                       "agents": TensorDict({"action": torch.zeros(W, T, N)}, [W, T, N])},
                      [W, T])


def test_hand_worked_windows_stop_at_done_and_at_the_batch_end():
    # world 0: done after step 1; world 1: never done. Two agents with different rewards.
    reward = torch.tensor([[[1., 10.], [2., 20.], [3., 30.], [4., 40.]],
                           [[1., 0.], [1., 0.], [1., 0.], [1., 0.]]])
    done = torch.tensor([[False, True, False, False], [False, False, False, False]])
    out = n_step_returns(_batch(reward, done), 3, 0.5)
    ret = out["next", "agents", "train_reward"].squeeze(-1)
    assert ret[0, :, 0].tolist() == [1 + 0.5 * 2, 2, 3 + 0.5 * 4, 4]
    assert ret[0, :, 1].tolist() == [10 + 0.5 * 20, 20, 30 + 0.5 * 40, 40]
    assert ret[1, :, 0].tolist() == [1.75, 1.75, 1.5, 1.0]
    assert out[STEPS_KEY][..., 0, 0].tolist() == [[2, 1, 2, 1], [3, 3, 2, 1]]
    # every "next" entry, nested agents included, comes from step t + m - 1
    assert out["next", "t"].tolist() == [[1, 1, 3, 3], [2, 3, 3, 3]]
    assert out["next", "agents", "obs"][..., 1].tolist() == [[1, 1, 3, 3], [2, 3, 3, 3]]
    assert out["next", "agents", "done"][0, :, 0, 0].tolist() == [True, True, False, False]
    # the current step's entries are untouched
    assert out["agents", "action"].shape == (2, 4, 2)


def test_one_step_is_the_identity():
    td = _batch(torch.ones(1, 3, 2), torch.zeros(1, 3, dtype=torch.bool))
    assert n_step_returns(td, 1, 0.9) is td
    with pytest.raises(ValueError, match="n_steps"):
        n_step_returns(td, 0, 0.9)


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 3), st.integers(1, 9), st.integers(2, 6), st.floats(0.0, 1.0),
       st.integers(0, 2**31 - 1))
def test_matches_a_brute_force_loop(worlds, horizon, n, gamma, seed):
    g = torch.Generator().manual_seed(seed)
    reward = torch.randn(worlds, horizon, 2, generator=g)
    done = torch.rand(worlds, horizon, generator=g) < 0.3
    out = n_step_returns(_batch(reward, done), n, gamma)
    for w in range(worlds):
        for t in range(horizon):
            ret, m = torch.zeros(2), 0
            while m < n and t + m < horizon:
                ret += gamma ** m * reward[w, t + m]
                m += 1
                if done[w, t + m - 1]:
                    break
            got = out["next", "agents", "train_reward"][w, t, :, 0]
            assert torch.allclose(got, ret, atol=1e-5)
            assert out[STEPS_KEY][w, t, 0, 0] == m and out["next", "t"][w, t] == t + m - 1


def test_the_td_target_discounts_the_bootstrap_by_gamma_to_the_m(tiny):
    cfg = compose([*tiny, "algo=ergn", "td.n_step=3"])
    env = make_env(scenario_fields(cfg.env), 2, "cpu", 0)
    net = make_value_net_from_cfg(cfg.algo, env.base_env.obs_dim, "cpu")
    actor = make_qvalue_actor(net, env.full_action_spec_unbatched)
    td = B.make_postproc(cfg.reward, cfg.env)(env.rollout(12, actor, break_when_any_done=False))
    sample = n_step_returns(td.select(*transition_keys(net)), 3, cfg.td.gamma).reshape(-1)
    loss_n, _ = B.make_loss(actor, cfg.td)
    loss_1, _ = B.make_loss(actor, OmegaConf.merge(cfg.td, {"n_step": 1}))
    loss_1.load_state_dict(loss_n.state_dict())
    target_n = loss_n.value_estimator.value_estimate(sample.clone())
    target_1 = loss_1.value_estimator.value_estimate(sample.clone())  # ignores the key: gamma ** 1
    reward, m = sample["next", "agents", "train_reward"], sample[STEPS_KEY]
    assert (m == 3).any() and (m < 3).any()
    bootstrap = (target_1 - reward) / cfg.td.gamma
    assert torch.allclose(target_n, reward + cfg.td.gamma ** m * bootstrap, atol=1e-5)


@pytest.mark.parametrize("override, message", [
    (["td.n_step=0"], "td.n_step"),
    (["algo=ergn_lstm", "replay.seq_len=2", "td.n_step=3"], r"td\.n_step.*seq_len"),
])
def test_bad_n_step_is_refused(tiny, override, message):
    with pytest.raises(ValueError, match=message):
        validate_config(compose([*tiny, *override]))


def test_n_step_runs_end_to_end_and_keeps_the_episode_metrics(tiny, tmp_path):
    rows = {}
    for n in (1, 3):
        run = tmp_path / f"n{n}"
        summary = train(compose([*tiny, "algo=ergn_lstm", f"td.n_step={n}", "eval.episodes=0",
                                 "logger=none"]), run)
        assert summary["updates"] > 0
        with open(run / "metrics.csv") as fh:
            rows[n] = list(csv.DictReader(fh))
    # the collected episodes are the same (the same seed, the first batches act at random);
    # only what is stored for learning changes
    assert [r["episodes"] for r in rows[1]] == [r["episodes"] for r in rows[3]]
    assert rows[1][0]["coverage"] == rows[3][0]["coverage"]
    assert all(r["loss"] not in ("", "nan") for r in rows[3][-2:])
