"""The three fault processes of docs/environment.md (random breakdowns ``fault_rate``, lost UAVs
``loss_prob``, broken links ``link_drop``): hand-worked worlds for each and for their
interactions, the ranges drawn per world, the keys emitted, exact resume, and "off is today, bit
for bit".

Hand-worked cases fix the draws: a probability of 1 (or 0) where every UAV draws alike, else
:func:`force`, which replaces the env's draw methods by given values. Actions: 0 forward (y+1),
1 backward (y-1), 2 left (x-1), 3 right (x+1), 4 hover.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from omegaconf import ListConfig
from tensordict import TensorDict
from torchrl.envs import StepCounter, TransformedEnv
from torchrl.envs.utils import check_env_specs

from ergn_rl.envs import UAVExplorationEnv
from tests.test_env_rules import glob, rewards, step  # the hand-worked cases' helpers

FWD, BACK, LEFT, RIGHT, HOVER = range(5)
SETTINGS = settings(max_examples=25, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
FAULT_KEYS = {
    "fault_rate": {("agents", "breakdown_draw"), "breakdowns", "fault_rate"},
    "loss_prob": {("agents", "lost"), ("agents", "loss_draw"), "lost", "loss_prob"},
    "link_drop": {("agents", "link_up"), "link_drop"},
}


def make(positions, energies, **kw):
    """A 5 x 5 world (unless told) reset to the given positions and energies."""
    kw.setdefault("size", 5)
    env = UAVExplorationEnv(uavs=len(positions), seed=0, **kw)
    td = env.reset(TensorDict({"agents": {"position": torch.tensor(positions),
                                          "energy": torch.tensor(energies)}}, batch_size=[]),
                   set_state=True)
    return env, td


def force(env, breakdown=None, loss=None, links=None):
    """Replace the env's draws from now on: ``breakdown`` / ``loss`` [N] bools of every step,
    ``links`` the [N][N] link matrix of every observation (None: keep that draw random)."""
    draw_faults, draw_links = env._draw_faults, env._draw_links

    def faults():
        brk, los = draw_faults()
        if breakdown is not None:
            brk = torch.tensor(breakdown).view(-1)
        if loss is not None:
            los = torch.tensor(loss).view(-1)
        return brk, los

    env._draw_faults = faults
    if links is not None:
        up = torch.tensor(links)
        env._draw_links = lambda drop: up.expand(drop.shape[0], *up.shape).clone()
    else:
        env._draw_links = draw_links


def columns(env, name: str) -> list[int]:
    start, stop = {k: (a, b) for k, a, b in env.observation_layout}[name]
    return list(range(start, stop))


def counts(env, nxt, i):
    """UAV i's (healthy, faulty) neighbour counts (17 each), times N."""
    n = nxt["agents", "position"].shape[-2]
    o = nxt["agents", "observation"][i]
    return tuple((o[columns(env, name)] * n).round().int().tolist()
                 for name in ("healthy_neighbours", "faulty_neighbours"))


# ---------------------------------------------------------------------------- breakdowns
def test_a_breakdown_keeps_the_energy_and_waits_without_spending_it():
    env, td = make([[2, 2]], [10], fault_rate=1.0)
    nxt, td = step(env, td, [FWD])  # it moves and explores first (healthy at the start)
    assert nxt["agents", "position"].tolist() == [[2, 3]]
    assert nxt["agents", "energy"].tolist() == [9]  # spent this step, then broke down
    assert nxt["agents", "status"].tolist() == [False]
    assert nxt["agents", "breakdown_draw"].tolist() == [True]
    assert nxt["faults"].item() == 1 and nxt["breakdowns"].item() == 1
    assert rewards(nxt) == pytest.approx([10 + glob(2)])  # its share of the new cell
    assert nxt["agents", "observation"][0, :2].tolist() == pytest.approx([9 / 40, 0.0])
    for _ in range(3):  # faulty: no move, no spending, no new fault event
        nxt, td = step(env, td, [RIGHT])
        assert nxt["agents", "position"].tolist() == [[2, 3]]
        assert nxt["agents", "energy"].tolist() == [9]
        assert nxt["faults"].item() == 1 and nxt["breakdowns"].item() == 1
        assert rewards(nxt) == pytest.approx([glob(2)])


def test_a_breakdown_and_a_battery_fault_in_the_same_step():
    # UAV 0 runs dry (its breakdown draw does not count: one fault event), UAV 1 breaks down
    # next to it, UAV 2 (draw False) is next to UAV 1 only and rescues it
    env, td = make([[0, 0], [0, 1], [1, 1]], [1, 10, 10], fault_rate=0.5, rescue_energy=5)
    force(env, breakdown=[True, True, False])
    nxt, td = step(env, td, [HOVER, HOVER, HOVER])
    force(env, breakdown=[False, False, False])
    assert nxt["faults"].item() == 2 and nxt["breakdowns"].item() == 1
    assert nxt["repaired"].item() == 1
    # UAV 1 keeps its 9 (> rescue_energy 5); UAV 0 at sqrt(2) from UAV 2 is not reached
    assert nxt["agents", "energy"].tolist() == [0, 9, 9]
    assert nxt["agents", "status"].tolist() == [False, True, True]
    nxt, td = step(env, td, [HOVER, HOVER, HOVER])  # now UAV 1 rescues UAV 0
    assert nxt["agents", "energy"].tolist() == [5, 8, 8]
    assert nxt["agents", "status"].tolist() == [True, True, True]
    assert nxt["faults"].item() == 2 and nxt["repaired"].item() == 2


def test_a_rescued_breakdown_gets_at_least_rescue_energy():
    env, td = make([[2, 2], [2, 3]], [3, 10], fault_rate=0.5, rescue_energy=20)
    force(env, breakdown=[True, False])
    nxt, _ = step(env, td, [HOVER, HOVER])
    assert nxt["agents", "energy"].tolist() == [20, 9]  # 2 left after spending: topped up
    assert nxt["breakdowns"].item() == 1 and nxt["repaired"].item() == 1


def test_a_rescuer_breaking_down_in_the_step_it_would_rescue_rescues_nobody():
    env, td = make([[2, 2], [2, 4]], [0, 10], fault_rate=0.5)
    force(env, breakdown=[True, True])  # UAV 0 is faulty at the start: its draw is ignored
    nxt, td = step(env, td, [HOVER, BACK])  # UAV 1 arrives next to UAV 0, then breaks down
    assert nxt["agents", "position"].tolist() == [[2, 2], [2, 3]]
    assert nxt["agents", "status"].tolist() == [False, False]
    assert nxt["agents", "energy"].tolist() == [0, 9]
    assert nxt["faults"].item() == 1 and nxt["breakdowns"].item() == 1
    assert nxt["repaired"].item() == 0
    assert rewards(nxt) == pytest.approx([glob(3), 10 + glob(3)])  # it explored (2, 3)
    # the same step without the breakdown: the rescue of the rules contract
    env, td = make([[2, 2], [2, 4]], [0, 10], fault_rate=0.5)
    force(env, breakdown=[True, False])
    nxt, _ = step(env, td, [HOVER, BACK])
    assert nxt["agents", "status"].tolist() == [True, True] and nxt["repaired"].item() == 1


def test_rescue_energy_zero_never_repairs_a_breakdown():
    env, td = make([[2, 2], [2, 3]], [10, 10], fault_rate=0.5, rescue_energy=0)
    force(env, breakdown=[True, False])
    for _ in range(3):
        nxt, td = step(env, td, [HOVER, HOVER])
        assert nxt["agents", "status"].tolist() == [False, True]
    assert nxt["agents", "energy"].tolist() == [9, 7]


# ---------------------------------------------------------------------------- lost UAVs
def test_a_lost_uav_next_to_a_faulty_one():
    # UAV 0 runs dry and is lost (loss draw True); UAV 1, faulty since the reset, has no fault
    # event in this step, so its True draw does nothing; UAV 2 next to the lost UAV 0 cannot
    # rescue it, nor UAV 1 at sqrt(2)
    env, td = make([[1, 1], [1, 2], [0, 1]], [1, 0, 10], loss_prob=1.0, beacon_radius=3)
    nxt, td = step(env, td, [HOVER, HOVER, HOVER])
    ag = nxt["agents"]
    assert ag["lost"].tolist() == [True, False, False]
    assert ag["loss_draw"].tolist() == [True, True, True]
    assert ag["status"].tolist() == [False, False, True]
    assert nxt["faults"].item() == 1 and nxt["lost"].item() == 1 and nxt["repaired"].item() == 0
    # out of the communication graph and of every other UAV's observation
    assert ag["adjacency"].tolist() == [[False, False, False], [False, False, True],
                                        [False, True, False]]
    healthy, faulty = counts(env, nxt, 2)
    assert sum(healthy) == 0 and faulty == [0] * 8 + [1] + [0] * 8  # UAV 1 at (+1, +1) only
    assert counts(env, nxt, 1) == ([1] + [0] * 16, [0] * 17)  # UAV 2 at (-1, -1), not UAV 0
    assert counts(env, nxt, 0) == ([0] * 17, [0] * 17)  # the lost UAV sees nobody
    # the faulty beacon of UAV 2 points to UAV 1 (sqrt(2)), not to the nearer lost UAV 0
    b = ag["observation"][:, columns(env, "beacons")].tolist()
    assert b[2] == pytest.approx([0, 0, 0, 1 / 3, 1 / 3, 1])
    assert b[0] == [0.0] * 6  # a lost UAV receives no beacon
    assert b[1] == pytest.approx([-1 / 3, -1 / 3, 1, 0, 0, 0])  # UAV 1 sees UAV 2, not UAV 0
    # UAV 2 moves next to UAV 1 and rescues it; the lost UAV stays put whatever its action
    nxt, td = step(env, td, [RIGHT, HOVER, FWD])
    ag = nxt["agents"]
    assert ag["status"].tolist() == [False, True, True] and nxt["repaired"].item() == 1
    assert ag["position"].tolist() == [[1, 1], [1, 2], [0, 2]]
    assert nxt["faults"].item() == 1 and nxt["lost"].item() == 1  # no new fault event
    # UAV 1, healthy now, stands next to the lost UAV: still no rescue, ever
    for _ in range(2):
        nxt, td = step(env, td, [FWD, HOVER, HOVER])
        assert nxt["agents", "status"].tolist() == [False, True, True]
        assert nxt["agents", "position"][0].tolist() == [1, 1]
        assert nxt["agents", "energy"][0].item() == 0 and nxt["repaired"].item() == 1


def test_a_breakdown_can_be_permanent_and_keeps_its_energy():
    env, td = make([[2, 2], [2, 3]], [10, 10], fault_rate=0.5, loss_prob=0.5)
    force(env, breakdown=[True, False], loss=[True, True])  # UAV 1's draw: no fault event
    nxt, td = step(env, td, [HOVER, HOVER])
    ag = nxt["agents"]
    assert ag["lost"].tolist() == [True, False] and ag["status"].tolist() == [False, True]
    assert ag["energy"].tolist() == [9, 9]
    assert nxt["faults"].item() == 1 and nxt["breakdowns"].item() == 1
    assert nxt["lost"].item() == 1 and nxt["repaired"].item() == 0
    assert not ag["adjacency"].any()


def test_a_non_permanent_fault_is_never_made_permanent_later():
    env, td = make([[2, 2], [4, 4]], [1, 10], loss_prob=0.5)
    force(env, loss=[False, False])
    nxt, td = step(env, td, [HOVER, HOVER])  # UAV 0 runs dry, not permanently
    force(env, loss=[True, False])
    nxt, td = step(env, td, [HOVER, HOVER])
    assert nxt["agents", "lost"].tolist() == [False, False] and nxt["lost"].item() == 0
    nxt, td = step(env, td, [HOVER, LEFT])
    nxt, td = step(env, td, [HOVER, BACK])  # UAV 1 at (3, 3): too far to rescue yet
    nxt, td = step(env, td, [HOVER, LEFT])  # at (2, 3): rescues UAV 0
    assert nxt["agents", "status"].tolist() == [True, True] and nxt["repaired"].item() == 1


def test_the_lost_counter_counts_every_cause():
    env, td = make([[0, 0], [4, 4], [2, 2]], [1, 10, 10], fault_rate=0.5, loss_prob=1.0)
    force(env, breakdown=[False, True, False])
    nxt, _ = step(env, td, [HOVER] * 3)
    assert nxt["agents", "lost"].tolist() == [True, True, False]
    assert nxt["lost"].item() == 2 and nxt["faults"].item() == 2 and nxt["breakdowns"].item() == 1


# ---------------------------------------------------------------------------- broken links
def test_every_link_down():
    """link_drop = 1: no adjacency, no far neighbour; the near neighbour (sensed) and the
    beacons stay; a rescue (physical contact) still happens."""
    positions, energies = [[2, 2], [2, 3], [4, 4]], [10, 0, 10]
    env, td = make(positions, energies, link_drop=1.0, beacon_radius=4)
    base, td0 = make(positions, energies, beacon_radius=4)
    assert not td["agents", "link_up"].any()
    assert not td["agents", "adjacency"].any()
    assert td0["agents", "adjacency"].tolist() == [[False, True, True], [True, False, True],
                                                   [True, True, False]]
    # UAV 0: the faulty UAV 1 at (0, +1) is near (offset bucket 5); the healthy UAV 2 at
    # (+2, +2) is far (direction NE, bucket 16): dropped with its link
    healthy, faulty = counts(env, td, 0)
    assert healthy == [0] * 17 and faulty == [0] * 5 + [1] + [0] * 11
    assert counts(env, td0, 0)[0] == [0] * 16 + [1]
    o, o0 = td["agents", "observation"], td0["agents", "observation"]
    far = columns(env, "healthy_neighbours")[9:] + columns(env, "faulty_neighbours")[9:]
    keep = [k for k in range(o.shape[1]) if k not in far]
    assert torch.equal(o[:, keep], o0[:, keep])  # beacons, frontier, near offsets: unchanged
    nxt, _ = step(env, td, [HOVER, HOVER, HOVER])
    assert nxt["agents", "status"].tolist() == [True, True, True] and nxt["repaired"].item() == 1
    assert not nxt["agents", "adjacency"].any()


def test_the_unexplored_beacon_is_sensing_links_and_losses_do_not_change_it():
    """The unexplored beacon reads the shared explored map, like the frontier and the patch:
    with every link down and UAV 0 lost it equals the beacon of the same world without fault
    processes, the lost UAV's own included."""
    positions, energies = [[0, 0], [2, 2], [4, 1]], [1, 10, 10]
    kw = dict(unexplored_beacon_radius=3, beacon_radius=3)
    env, td = make(positions, energies, link_drop=1.0, loss_prob=1.0, **kw)
    base, td0 = make(positions, energies, **kw)
    cols = columns(env, "unexplored")
    assert cols == columns(base, "unexplored")
    for _ in range(3):
        nxt, td = step(env, td, [FWD, RIGHT, FWD])
        nxt0, td0 = step(base, td0, [FWD, RIGHT, FWD])
        o = nxt["agents", "observation"][:, cols]
        assert torch.equal(o, nxt0["agents", "observation"][:, cols])
    assert nxt["agents", "lost"].tolist() == [True, False, False]
    assert o[0].tolist() == pytest.approx([0, 1 / 3, 1])  # the lost UAV on (0, 1): (0, 2)


def test_a_link_down_between_uavs_on_one_cell_removes_only_the_adjacency():
    env, td = make([[2, 2], [2, 2], [0, 0]], [10, 10, 10], link_drop=0.5)
    links = [[False, False, True], [False, False, True], [True, True, False]]
    force(env, links=links)
    nxt, _ = step(env, td, [HOVER, HOVER, HOVER])
    assert nxt["agents", "link_up"].tolist() == links
    # UAV 2 at (-2, -2) is within comm_range 4 of both, its links are up
    assert nxt["agents", "adjacency"].tolist() == links
    assert counts(env, nxt, 0)[0][4] == 1  # the UAV on the same cell is still sensed


def test_the_link_draw_is_symmetric_and_drawn_for_every_pair():
    env = UAVExplorationEnv(size=12, uavs=7, batch_size=[16], seed=3, link_drop=0.5,
                            comm_range=5.0)
    td = env.reset()
    ups = []
    for _ in range(6):
        up = td["agents", "link_up"]
        assert torch.equal(up, up.transpose(-1, -2)) and not up.diagonal(0, -2, -1).any()
        pos = td["agents", "position"]
        d2 = (pos.unsqueeze(-2) - pos.unsqueeze(-3)).pow(2).sum(-1)
        assert torch.equal(td["agents", "adjacency"], up & (d2 <= 25) & ~torch.eye(7, dtype=bool))
        ups.append(up)
        td = env.step_mdp(env.rand_step(td))
    frac = torch.stack(ups).float().sum() / (6 * 16 * 42)
    assert 0.4 < frac < 0.6 and not torch.equal(ups[0], ups[1])  # drawn anew at each step


# ---------------------------------------------------------------------------- ranges and draws
def test_ranges_are_drawn_per_world_at_each_reset():
    env = UAVExplorationEnv(size=6, uavs=3, batch_size=[32], seed=1, max_steps=50,
                            fault_rate=ListConfig([0.1, 0.3]), loss_prob=0.25,
                            link_drop=(0.0, 1.0))
    td = env.reset()
    p = td["fault_rate"].squeeze(-1)
    assert ((p >= 0.1) & (p <= 0.3)).all() and len(set(p.tolist())) == 32
    assert td["loss_prob"].eq(0.25).all()  # a number: every world alike
    r = td["link_drop"].squeeze(-1)
    assert ((r >= 0) & (r <= 1)).all() and r.std() > 0.1
    for _ in range(3):  # constant through the episode
        td = env.step_mdp(env.rand_step(td))
        assert torch.equal(td["fault_rate"].squeeze(-1), p)
    td["_reset"] = torch.zeros(32, 1, dtype=torch.bool)
    td["_reset"][:4] = True
    out = env.reset(td, set_state=False)  # only the reset worlds draw again
    assert torch.equal(out["fault_rate"][4:].squeeze(-1), p[4:])
    assert not (out["fault_rate"][:4].squeeze(-1) == p[:4]).any()
    again = UAVExplorationEnv(size=6, uavs=3, batch_size=[32], seed=1, max_steps=50,
                              fault_rate=[0.1, 0.3], loss_prob=0.25, link_drop=[0.0, 1.0])
    assert torch.equal(again.reset()["fault_rate"].squeeze(-1), p)  # the seed decides
    # a world whose drawn rate is higher breaks down more often
    env = UAVExplorationEnv(size=8, uavs=8, batch_size=[64], seed=2, max_steps=400,
                            energy_init=(1000, 1000), fault_rate=[0.0, 0.5], rescue_energy=0)
    td = env.reset()
    rate = td["fault_rate"].squeeze(-1)
    td = env.rollout(4, tensordict=td, auto_reset=False)
    broke = td["next", "breakdowns"][:, -1].squeeze(-1).float()
    assert np.corrcoef(rate.numpy(), broke.numpy())[0, 1] > 0.6


def test_a_partial_reset_keeps_the_other_worlds_fault_state():
    env = UAVExplorationEnv(size=6, uavs=4, batch_size=[3], seed=7, max_steps=50,
                            energy_init=(2, 5), fault_rate=0.2, loss_prob=0.5, link_drop=0.5)
    td = env.reset()
    for _ in range(6):
        td = env.step_mdp(env.rand_step(td))
    before = td.clone()
    td["_reset"] = torch.tensor([[True], [False], [True]])
    out = env.reset(td, set_state=False)
    for key in [("agents", "observation"), ("agents", "adjacency"), ("agents", "status"),
                ("agents", "lost"), ("agents", "link_up"), "lost", "breakdowns", "faults"]:
        assert torch.equal(out[key][1], before[key][1]), key
    for w in (0, 2):
        assert out["lost"][w].item() == 0 and out["breakdowns"][w].item() == 0
        assert not out["agents", "lost"][w].any() and out["agents", "status"][w].all()
    assert not out["agents", "breakdown_draw"][[0, 2]].any()  # a reset draws no fault
    # the env's own state of world 1, not only TorchRL's merge of the outputs, is kept
    for name, key in (("link_up", "link_up"), ("lost", "lost"), ("status", "status")):
        assert torch.equal(getattr(env._s, name)[1], before["agents", key][1]), name


def test_the_draws_follow_the_rates():
    env = UAVExplorationEnv(size=8, uavs=10, batch_size=[200], seed=0, fault_rate=0.3,
                            loss_prob=0.7)
    td = env.rand_step(env.reset())
    assert abs(td["next", "agents", "breakdown_draw"].float().mean().item() - 0.3) < 0.03
    assert abs(td["next", "agents", "loss_draw"].float().mean().item() - 0.7) < 0.03
    assert not td["agents", "breakdown_draw"].any() and not td["agents", "loss_draw"].any()


@pytest.mark.parametrize("on", ["fault_rate", "loss_prob", "link_drop"])
def test_only_the_keys_of_the_processes_that_are_on_are_emitted(on):
    plain = UAVExplorationEnv(size=6, uavs=3, batch_size=[2], seed=0)
    env = UAVExplorationEnv(size=6, uavs=3, batch_size=[2], seed=0, **{on: 0.2})
    base = set(plain.rollout(2)["next"].keys(True, True))
    keys = set(env.rollout(2)["next"].keys(True, True))
    assert keys - base == FAULT_KEYS[on] and base <= keys
    assert set(env.observation_spec.keys(True, True)) - set(
        plain.observation_spec.keys(True, True)) == FAULT_KEYS[on]


def test_specs_and_wrappers_with_every_fault_on():
    kw = dict(size=7, uavs=4, fault_rate=[0.0, 0.2], loss_prob=0.5, link_drop=0.3,
              beacon_radius=3)
    for batch in ([], [3], [2, 2]):
        env = UAVExplorationEnv(**kw, batch_size=batch, seed=0)
        check_env_specs(env, seed=0)
    env = TransformedEnv(UAVExplorationEnv(**kw, batch_size=[3], seed=0, max_steps=5),
                         StepCounter(5))
    td = env.rollout(12, break_when_any_done=False)
    assert td["next", "agents", "link_up"].shape == (3, 12, 4, 4)
    assert td["next", "lost"].shape == (3, 12, 1)


@pytest.mark.parametrize("value", [0, 0.0, [0, 0], (0.0, 0.0)])
def test_off_is_today_bit_for_bit(value):
    """Fault parameters at 0 (or [0, 0]): the same episodes, keys, specs, world state and
    random stream as an env built without them."""
    kw = dict(size=8, uavs=5, batch_size=[3], seed=4, max_steps=7, beacon_radius=3,
              energy_init=(2, 6))
    env = UAVExplorationEnv(**kw)
    off = UAVExplorationEnv(**kw, fault_rate=value, loss_prob=value, link_drop=value)
    torch.manual_seed(0)
    a = env.rollout(20, break_when_any_done=False)
    torch.manual_seed(0)
    b = off.rollout(20, break_when_any_done=False)
    assert set(a.keys(True, True)) == set(b.keys(True, True))
    for key in a.keys(True, True):
        assert a[key].dtype == b[key].dtype and torch.equal(a[key], b[key]), key
    assert env.observation_spec == off.observation_spec and env.state_spec == off.state_spec
    sa, sb = env.world_state(), off.world_state()
    assert sa.keys() == sb.keys() and torch.equal(sa["generator"], sb["generator"])


@pytest.mark.parametrize("kwargs, match", [
    (dict(fault_rate=-0.1), r"fault_rate must be a probability in \[0, 1\] or a range"),
    (dict(fault_rate=1.5), "fault_rate"),
    (dict(fault_rate=float("nan")), "fault_rate"),
    (dict(fault_rate=[0.3, 0.1]), "fault_rate .*reversed"),
    (dict(loss_prob=[0.1, 0.2, 0.3]), "loss_prob"),
    (dict(loss_prob="0.5"), "loss_prob"),
    (dict(loss_prob=True), "loss_prob"),
    (dict(link_drop=None), "link_drop"),
    (dict(link_drop=[0.1, 2.0]), "link_drop"),
])
def test_invalid_fault_parameters(kwargs, match):
    with pytest.raises(ValueError, match=match):
        UAVExplorationEnv(**kwargs)


def test_exact_resume_continues_the_same_draws():
    kw = dict(size=8, uavs=5, batch_size=[4], max_steps=30, fault_rate=[0.0, 0.2],
              loss_prob=0.5, link_drop=[0.1, 0.6], energy_init=(3, 9), beacon_radius=3)
    env = UAVExplorationEnv(**kw, seed=9)
    td = env.reset()
    for _ in range(7):
        td = env.step_mdp(env.rand_step(td))
    state = env.world_state()
    assert {"status", "lost", "n_lost", "breakdowns", "rates", "link_up"} <= set(state)
    twin = UAVExplorationEnv(**kw, seed=123)
    twin.load_world_state(state)
    acts = torch.randint(0, 5, (12, 4, 5), generator=torch.Generator().manual_seed(0))
    td_twin = td.clone()
    for act in acts:
        td["agents", "action"], td_twin["agents", "action"] = act, act.clone()
        s1, td = env.step_and_maybe_reset(td)
        s2, td_twin = twin.step_and_maybe_reset(td_twin)
        assert (s1["next"] == s2["next"]).all()
    env.to("cpu")  # a move to the same device keeps everything
    assert torch.equal(env._s.link_up, twin._s.link_up)


def test_a_world_state_of_other_fault_processes_is_refused():
    plain = UAVExplorationEnv(size=6, uavs=3, batch_size=[2], seed=0)
    faulty = UAVExplorationEnv(size=6, uavs=3, batch_size=[2], seed=0, loss_prob=0.5)
    with pytest.raises(ValueError, match="lacks 'status'"):
        faulty.load_world_state(plain.world_state())
    with pytest.raises(ValueError, match="does not keep"):
        plain.load_world_state(faulty.world_state())


# ---------------------------------------------------------------------------- invariants
@SETTINGS
@given(size=st.integers(2, 7), uavs=st.integers(1, 6), p=st.sampled_from([0.1, 0.5, 1.0]),
       q=st.sampled_from([0.0, 0.5, 1.0]), r=st.sampled_from([0.0, 0.5, (0.0, 1.0)]),
       seed=st.integers(0, 2**16), steps=st.integers(1, 15))
def test_fault_invariants(size, uavs, p, q, r, seed, steps):
    """Healthy implies energy > 0; lost implies faulty, stays lost, never moves; the adjacency is
    symmetric, within the links that are up and has no lost row; the counters add up."""
    uavs = min(uavs, size * size)
    env = UAVExplorationEnv(size=size, uavs=uavs, batch_size=[3], seed=seed, fault_rate=p,
                            loss_prob=q, link_drop=r, energy_init=(1, 6), rescue_energy=3)
    td = env.reset()
    for _ in range(steps):
        td = env.rand_step(td)
        nxt, ag, ag0 = td["next"], td["next", "agents"], td["agents"]
        assert (ag["energy"][ag["status"]] > 0).all()
        faulty0 = ~ag0["status"]
        assert (ag["position"][faulty0] == ag0["position"][faulty0]).all()
        assert (ag["energy"][faulty0 & ~ag["status"]] == ag0["energy"][faulty0 & ~ag["status"]]
                ).all()  # a faulty UAV spends nothing while it waits
        adj = ag["adjacency"]
        assert (adj == adj.transpose(-1, -2)).all() and not adj.diagonal(0, -2, -1).any()
        if ("agents", "link_up") in nxt.keys(True):
            assert not (adj & ~ag["link_up"]).any()
        assert (nxt["faults"] >= nxt["breakdowns"]).all()
        if ("agents", "lost") in nxt.keys(True):
            lost = ag["lost"]
            assert not (ag["status"] & lost).any() and (lost >= ag0["lost"]).all()
            assert not adj[lost].any() and not adj.transpose(-1, -2)[lost].any()
            assert torch.equal(nxt["lost"].squeeze(-1), lost.sum(-1))
        td = env.step_mdp(td)


# ---------------------------------------------------------------------------- devices
def test_faults_step_as_on_the_cpu(device):
    """``$ERGN_TEST_DEVICE`` (see tests/test_device.py): the same seed and actions give every
    emitted value of the CPU env (the draws are made on the CPU generator), through a partial
    reset; ``to()`` and ``world_state()`` carry the fault state across devices."""
    kw = dict(size=9, uavs=5, max_steps=30, sense_radius=3, beacon_radius=4, energy_init=(3, 12),
              fault_rate=[0.0, 0.2], loss_prob=0.5, link_drop=[0.1, 0.6], batch_size=[6], seed=3)
    envs = [UAVExplorationEnv(**kw, device=d) for d in (device, "cpu")]
    tds = [env.reset() for env in envs]
    gen = torch.Generator().manual_seed(0)
    for t in range(25):
        action = torch.randint(0, 5, (6, 5), generator=gen)
        tds = [env.step(td.set(("agents", "action"), action.to(env.device)))
               for env, td in zip(envs, tds)]
        for key in tds[1].keys(True, True):
            a, b = tds[0][key], tds[1][key]
            assert a.device.type == device.type, key
            if a.is_floating_point():
                torch.testing.assert_close(a.cpu(), b, rtol=1e-2, atol=1e-3)
            else:
                assert torch.equal(a.cpu(), b), key
        tds = [env.step_mdp(td) for env, td in zip(envs, tds)]
        if t == 9:
            mask = torch.zeros(6, 1, dtype=torch.bool)
            mask[[1, 4]] = True
            tds = [env.reset(td.set("_reset", mask.to(env.device)), set_state=False)
                   for env, td in zip(envs, tds)]
    back = UAVExplorationEnv(**kw)
    back.load_world_state(envs[0].world_state())
    assert torch.equal(back._s.link_up, envs[1]._s.link_up)
    assert torch.equal(back._s.lost, envs[1]._s.lost)
    envs[0].to("cpu")
    assert torch.equal(envs[0]._s.status, envs[1]._s.status)
