"""Learning from the guide's actions (``recipe=guide_margin``): DQfD's large-margin term by hand
and against a loop, added to the unchanged TD loss, training the greedy choice toward the
guide; the guided epsilon-greedy records the guide without changing what the swarm does; the
config refuses what the term cannot run with; a CLI run logs it."""

from __future__ import annotations

import csv

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from torchrl.envs.utils import step_mdp

from ergn_rl.config import ConfigError, validate_config
from ergn_rl.envs import UAVExplorationEnv
from ergn_rl.envs.keys import ACTION, ACTION_VALUE
from ergn_rl.policies.frontier import FrontierExplorer
from ergn_rl.training.exploration import GUIDE_ACTION, GuidedEGreedy
from ergn_rl.training.fused_loss import FusedDQNLoss, large_margin
from tests.conftest import compose, run_cli
from tests.test_fused_loss import _losses

pytestmark = pytest.mark.filterwarnings("ignore:No target network updater")


def test_large_margin_by_hand():
    q = torch.tensor([[1.0, 2.0, 0.0], [3.0, 2.5, 0.0]])
    # row 0: max(1, 2.8, 0.8) - 1 = 1.8; row 1: the guide's 3 leads 2.5 by less than 0.8
    expected = torch.tensor([1.8, 0.3])
    assert torch.allclose(large_margin(q, torch.tensor([0, 0]), 0.8), expected)
    assert large_margin(q, torch.tensor([0, 0]), 0.4)[1] == 0  # leads by the margin: no loss


@settings(derandomize=True, deadline=None, max_examples=60)
@given(st.integers(1, 4), st.integers(2, 6), st.floats(0, 2), st.integers(0, 2**16))
def test_large_margin_matches_its_definition(rows, actions, margin, seed):
    g = torch.Generator().manual_seed(seed)
    q = torch.randn(rows, 3, actions, generator=g)
    guide = torch.randint(actions, (rows, 3), generator=g)
    out = large_margin(q, guide, margin)
    for i in range(rows):
        for j in range(3):
            a_g = int(guide[i, j])
            best = max(float(q[i, j, a]) + (0.0 if a == a_g else margin) for a in range(actions))
            assert out[i, j].item() == pytest.approx(best - float(q[i, j, a_g]), abs=1e-5)
    assert (out >= 0).all()


def _with_guide(sample, seed=5):
    """``sample`` with a guide action per agent: a fixed function of its observation."""
    sample = sample.clone()
    obs = sample.get(("agents", "observation"))
    g = torch.Generator().manual_seed(seed)
    sample.set(GUIDE_ACTION, (obs @ torch.randn(obs.shape[-1], 5, generator=g)).argmax(-1))
    return sample


def test_margin_term_is_added_to_the_unchanged_td_loss():
    _, actor, sample, reference, plain = _losses(("algo=ergn_lstm",), 3, True)
    sample = _with_guide(sample)
    loss = FusedDQNLoss.from_dqn(reference, margin_coef=0.5, margin=0.8)
    out = loss(sample.clone())
    assert torch.equal(out["loss_td"], plain(sample.clone())["loss"])
    with torch.no_grad():
        q = actor(sample.clone()).get(ACTION_VALUE)  # the online Q-values of the observation
    expected = large_margin(q, sample.get(GUIDE_ACTION), 0.8).mean()
    assert out["loss_margin"].item() == pytest.approx(expected.item(), rel=1e-5)
    assert out["loss"] == out["loss_td"] + 0.5 * out["loss_margin"]
    assert set(plain(sample.clone()).keys()) == {"loss"}  # margin_coef = 0: the TD loss only


def test_margin_term_teaches_the_greedy_choice_the_guides_actions():
    """A few Adam steps on one sample: with the term the greedy action becomes the guide's on
    (nearly) every agent; with the TD loss alone it does not."""
    agreement = {}
    for coef in (0.0, 5.0):
        _, actor, sample, reference, _ = _losses(("algo=dgn",), 3, True)
        sample = _with_guide(sample)
        state = {k: v.clone() for k, v in actor.state_dict().items()}
        loss = FusedDQNLoss.from_dqn(reference, margin_coef=coef, margin=0.8)
        opt = torch.optim.Adam(actor.parameters(), lr=3e-3)
        for _ in range(150):
            opt.zero_grad()
            loss(sample.clone())["loss"].backward()
            opt.step()
        with torch.no_grad():
            greedy = actor(sample.clone()).get(ACTION_VALUE).argmax(-1)
        agreement[coef] = greedy.eq(sample.get(GUIDE_ACTION)).float().mean().item()
        actor.load_state_dict(state)  # the cached rollout's network, as it was
    assert agreement[5.0] > 0.95 and agreement[0.0] < 0.5, agreement


def test_margin_needs_the_fused_path():
    _, _, sample, reference, _ = _losses(("algo=ergn",), 1, True)
    loss = FusedDQNLoss.from_dqn(reference, margin_coef=1.0)
    with pytest.raises(ValueError, match="margin_coef > 0 needs the fused path"):
        loss(_with_guide(sample).reshape(-1, 4))  # [runs, T]: a sequence batch
    with pytest.raises(ValueError, match="margin_coef and margin must be >= 0"):
        FusedDQNLoss.from_dqn(reference, margin_coef=-1.0)


def test_recording_the_guide_keeps_the_actions_and_records_every_uav():
    env = UAVExplorationEnv(size=10, uavs=8, energy_init=(2, 9), batch_size=[6], seed=1)
    td = env.reset()
    plain = GuidedEGreedy(FrontierExplorer(), eps_init=0.3, uniform=0.3)
    recording = GuidedEGreedy(FrontierExplorer(), eps_init=0.3, uniform=0.3,
                              record_key=GUIDE_ACTION)
    assert recording.out_keys == [ACTION, GUIDE_ACTION]
    for t in range(25):
        td.set(ACTION, torch.randint(5, td["agents", "status"].shape))
        torch.manual_seed(t)
        expected = plain(td.clone()).get(ACTION)
        torch.manual_seed(t)
        out = recording(td.clone())
        assert torch.equal(out.get(ACTION), expected)
        guide = FrontierExplorer()(td.clone()).get(ACTION)
        assert torch.equal(out.get(GUIDE_ACTION), guide)
        td = step_mdp(env.step(out))


@pytest.mark.parametrize("overrides, field", [
    (["explore.guide=random"], "explore.guide"),
    (["replay.seq_len=2", "td.n_step=1"], "replay.seq_len")])
def test_config_refuses_what_the_margin_cannot_run_with(overrides, field):
    cfg = compose(["algo=ergn_lstm", "recipe=guide_margin", *overrides])
    with pytest.raises(ConfigError, match=rf"invalid config: {field}=.*td.margin_coef"):
        validate_config(cfg)


def test_cli_run_logs_the_margin_term(tiny, tmp_path):
    run_cli("ergn_rl.train", [*tiny, "algo=dgn", "recipe=guide_margin", "eval.episodes=0",
                              f"hydra.run.dir={tmp_path}"])
    with open(tmp_path / "metrics.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    margins = [float(r["loss_margin"]) for r in rows if r["loss_margin"] not in ("", "nan")]
    assert margins and all(m >= 0 for m in margins) and max(m > 0 for m in margins)
    assert "margin_coef: 1.0" in (tmp_path / "config.yaml").read_text()
