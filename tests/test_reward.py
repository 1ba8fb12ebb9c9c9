"""The TD target's reward shaping (:mod:`ergn_rl.training.reward`), term by term, by hand."""

from __future__ import annotations

import torch
from tensordict import TensorDict

from ergn_rl.training import builders as B
from ergn_rl.training.reward import TrainingReward
from tests.conftest import compose


def _world(reward, **agents_next):
    return TensorDict({"next": {"agents": TensorDict({"reward": reward, **agents_next},
                                                     reward.shape[:-1])}}, reward.shape[:1])


def test_team_share_mixes_each_reward_with_the_swarm_mean_by_hand():
    td = _world(torch.tensor([[[4.0], [0.0]], [[2.0], [2.0]]]))
    out = TrainingReward(scale=0.1, team=0.5)(td)["next", "agents", "train_reward"]
    # world 0: mean 2 -> (0.5 * 4 + 0.5 * 2, 0.5 * 0 + 0.5 * 2) = (3, 1), times 0.1
    torch.testing.assert_close(out, torch.tensor([[[0.3], [0.1]], [[0.2], [0.2]]]))
    assert torch.equal(td["next", "agents", "reward"][0, 0], torch.tensor([4.0]))  # unchanged


def test_paper_recipe_is_the_environment_reward_times_the_scale():
    cfg = compose(["recipe=paper"])
    shaping = B.make_postproc(cfg.reward, cfg.env).steps[1]
    reward = torch.tensor([[[7.0], [-3.0]]])
    out = shaping(_world(reward))["next", "agents", "train_reward"]
    torch.testing.assert_close(out, reward * cfg.reward.scale)


def test_rescue_credit_goes_to_the_rescuer_and_the_stranded_bonus_to_a_revive():
    # before the step: 0 healthy (energy 5), 1 faulty, 2 about to run dry (energy 1) far away,
    # 3 about to run dry next to 0. After: 0 repaired 1 and 3 (both within range), 2 stranded
    before = TensorDict({"energy": torch.tensor([[5, 0, 1, 1]]),
                         "status": torch.tensor([[True, False, True, True]])}, [1, 4])
    after = TensorDict({"reward": torch.zeros(1, 4, 1),
                        "position": torch.tensor([[[3, 3], [3, 4], [9, 9], [2, 3]]]),
                        "status": torch.tensor([[True, True, False, True]]),
                        "energy": torch.tensor([[4, 20, 0, 20]])}, [1, 4])
    td = TensorDict({"agents": before, "next": {"agents": after}}, [1])
    shaping = TrainingReward(1.0, rescuer_bonus=10.0, stranded_bonus=5.0, rescue_d2=1,
                             energy_cost=1)
    rescues, revives = shaping.rescue_credit(td)
    assert rescues.tolist() == [[2, 0, 0, 0]]
    assert revives.tolist() == [[1, 0, 0, 0]]  # 1 was faulty before the step; 3 ran dry in it
    out = shaping(td)["next", "agents", "train_reward"]
    torch.testing.assert_close(out, torch.tensor([[[25.0], [0.0], [0.0], [0.0]]]))


def test_the_reward_terms_reach_the_postproc_from_the_recipe():
    cfg = compose(["reward.stranded_bonus=7", "reward.team=0.25"])
    shaping = B.make_postproc(cfg.reward, cfg.env).steps[1]
    assert (shaping.stranded_bonus, shaping.team, shaping.rescuer_bonus) == (7.0, 0.25, 30.0)
    assert shaping.rescue_d2 == 1  # the environment's own threshold for rescue_range 1.0
