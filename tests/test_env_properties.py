"""Property tests of the UAV environment against a plain-Python reference of the rules contract
in docs/environment.md.

The reference (:class:`RefWorld`) is written for clarity, one world and one UAV at a time, straight
from the rules; the vectorised environment must match it exactly (integers) or to float rounding
(rewards, observations) on random small configurations (observation switches included) and random
action sequences. With the fault processes on (breakdowns, lost UAVs, broken links) the reference
replays the draws the environment emits (``breakdown_draw``, ``loss_draw``, ``link_up``) and
derives everything else from the rules.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from tensordict import TensorDict

from ergn_rl.envs import UAVExplorationEnv

MOVES = [(0, 1), (0, -1), (-1, 0), (1, 0), (0, 0)]
SETTINGS = settings(max_examples=40, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


class RefWorld:
    """One world, the rules of docs/environment.md written out literally."""

    def __init__(self, cfg: dict, positions, energies, link_up=None):
        self.cfg = cfg
        self.L = cfg["size"]
        self.pos = [tuple(int(v) for v in p) for p in positions]
        self.energy = [int(e) for e in energies]
        self.status = [e > 0 for e in self.energy]  # its own state with the fault processes
        self.lost = [False] * len(self.pos)
        self.link_up = link_up  # [N][N] bools of the last link draw, None: every link up
        self.breakdowns = self.n_lost = 0
        self.explored = np.zeros((self.L, self.L), dtype=bool)
        for p in self.pos:  # every UAV explores around itself at reset
            for c in self.square(p, cfg["explore_radius"]):
                self.explored[c] = True
        self.coverage = int(self.explored.sum())
        self.repaired = 0
        self.faults = 0
        self.t = 0
        self.terminated = self.truncated = False

    def on_map(self, x, y):
        return 0 <= x < self.L and 0 <= y < self.L

    def square(self, p, r):
        return [(p[0] + dx, p[1] + dy) for dx in range(-r, r + 1) for dy in range(-r, r + 1)
                if self.on_map(p[0] + dx, p[1] + dy)]

    @staticmethod
    def within(p, q, rng):
        d2 = (p[0] - q[0]) ** 2 + (p[1] - q[1]) ** 2
        return d2 <= float(rng) * float(rng)

    def step(self, actions, breakdown=None, loss=None, link_up=None):
        """One step; ``breakdown`` / ``loss`` ([N] bools) and ``link_up`` ([N][N]) are the
        environment's recorded draws (None: that process is off)."""
        cfg, n = self.cfg, len(self.pos)
        healthy0 = list(self.status)
        hits = [0] * n
        for i in range(n):  # 1. move
            if not healthy0[i]:
                continue
            dx, dy = MOVES[int(actions[i])]
            x, y = self.pos[i][0] + dx, self.pos[i][1] + dy
            if self.on_map(x, y):
                self.pos[i] = (x, y)
            else:
                hits[i] = 1
        event = [False] * n
        for i in range(n):  # 2. spend; 4. battery faults
            if healthy0[i]:
                self.energy[i] = max(0, self.energy[i] - cfg["energy_cost"])
                if self.energy[i] == 0:
                    event[i] = True
        healthy1 = [healthy0[i] and not event[i] for i in range(n)]
        for i in range(n):  # 4b. breakdowns: a UAV healthy after the energy step, energy kept
            if breakdown is not None and healthy1[i] and breakdown[i]:
                healthy1[i] = False
                event[i] = True
                self.breakdowns += 1
        for i in range(n):  # 4c. a fault event of this step is permanent where the draw says so
            if loss is not None and event[i] and loss[i]:
                self.lost[i] = True
                self.n_lost += 1
        self.faults += sum(event)
        explorers: dict = {}  # 3. explore
        for i in range(n):
            if healthy0[i]:
                for c in self.square(self.pos[i], cfg["explore_radius"]):
                    if not self.explored[c]:
                        explorers.setdefault(c, []).append(i)
        share = [0.0] * n
        for c, who in explorers.items():
            self.explored[c] = True
            for i in who:
                share[i] += 1.0 / len(who)
        self.coverage += len(explorers)
        rescued = [False] * n  # 4. rescue
        if cfg["rescue_energy"] > 0:
            for i in range(n):
                if not healthy1[i] and not self.lost[i] and any(
                    healthy1[j] and j != i and self.within(self.pos[i], self.pos[j],
                                                           cfg["rescue_range"])
                    for j in range(n)
                ):
                    rescued[i] = True
            for i in range(n):
                if rescued[i]:  # a repair never takes energy away (a broken UAV keeps more)
                    self.energy[i] = max(self.energy[i], cfg["rescue_energy"])
                    self.repaired += 1
        self.status = [healthy1[i] or rescued[i] for i in range(n)]
        self.link_up = link_up  # 9. the links of this step's observation
        glob = (self.coverage - self.L * self.L) / cfg["global_scale"]  # 5. reward
        reward = [cfg["new_cell_reward"] * share[i] - cfg["barrier_penalty"] * hits[i] + glob
                  for i in range(n)]
        self.t += 1  # 6. end
        self.truncated = self.t >= cfg["max_steps"]
        self.terminated = self.coverage == self.L * self.L
        return reward

    # 7. observe
    def in_contact(self, i, j):
        """i and j are other UAVs, neither lost, within comm_range (the link may be down)."""
        return (i != j and not self.lost[i] and not self.lost[j]
                and self.within(self.pos[i], self.pos[j], self.cfg["comm_range"]))

    def link(self, i, j):
        return self.link_up is None or bool(self.link_up[i][j])

    def adjacency(self):
        n = len(self.pos)
        return np.array([[self.in_contact(i, j) and self.link(i, j) for j in range(n)]
                         for i in range(n)])

    def observation(self):
        cfg, L, n = self.cfg, self.L, len(self.pos)
        bits = max(1, math.ceil(math.log2(L))) if L > 1 else 1
        emax = max(cfg["energy_init"][1], cfg["rescue_energy"])
        v, r = cfg["view_radius"], cfg["sense_radius"]
        rows = []
        for i in range(n):
            x, y = self.pos[i]
            o = [self.energy[i] / emax, float(self.status[i])]
            o += [float((x >> k) & 1) for k in range(bits - 1, -1, -1)]
            o += [float((y >> k) & 1) for k in range(bits - 1, -1, -1)]
            for dx in range(-v, v + 1):
                for dy in range(-v, v + 1):
                    c = (x + dx, y + dy)
                    o.append(float(self.explored[c]) if self.on_map(*c) else -1.0)
            near_offsets = cfg.get("near_offsets", True)
            per_status = 17 if near_offsets else 9
            nb = [0.0] * (2 * per_status)
            far = [(sx, sy) for sx in (-1, 0, 1) for sy in (-1, 0, 1) if (sx, sy) != (0, 0)]
            for j in range(n):
                dx, dy = self.pos[j][0] - x, self.pos[j][1] - y
                sensed = abs(dx) <= 1 and abs(dy) <= 1  # counted even when the link is down
                if self.in_contact(i, j) and (sensed or self.link(i, j)):
                    sx, sy = int(np.sign(dx)), int(np.sign(dy))
                    if not near_offsets:  # the direction only, 4 = the same cell
                        k = (sx + 1) * 3 + (sy + 1)
                    elif abs(dx) <= 1 and abs(dy) <= 1:  # near: the exact offset
                        k = (dx + 1) * 3 + (dy + 1)
                    else:  # far: the direction
                        k = 9 + far.index((sx, sy))
                    nb[(0 if self.status[j] else per_status) + k] += 1.0 / n
            o += nb
            rects = [(x - r, x + r, y + 1, y + r), (x - r, x + r, y - r, y - 1),
                     (x - r, x - 1, y - r, y + r), (x + 1, x + r, y - r, y + r)]
            for x0, x1, y0, y1 in (rects if cfg.get("frontier_sensors", True) else ()):
                cells = [(a, b) for a in range(max(0, x0), min(L - 1, x1) + 1)
                         for b in range(max(0, y0), min(L - 1, y1) + 1)]
                o.append(sum(not self.explored[c] for c in cells) / len(cells) if cells else 0.0)
            rb = cfg.get("beacon_radius", 0)
            for want in ((True, False) if rb else ()):  # nearest healthy, then nearest faulty
                cand = [(dx * dx + dy * dy, j, dx, dy) for j in range(n) if j != i
                        and not self.lost[i] and not self.lost[j] and self.status[j] == want
                        for dx, dy in [(self.pos[j][0] - x, self.pos[j][1] - y)]
                        if dx * dx + dy * dy <= rb * rb]
                _, _, dx, dy = min(cand) if cand else (0, 0, 0, 0)
                o += [dx / rb, dy / rb, 1.0] if cand else [0.0, 0.0, 0.0]
            o += self.unexplored_beacon(x, y)
            rows.append(o)
        return np.array(rows)


    def unexplored_beacon(self, x, y):
        """The offset / Ru and found flag of the nearest unexplored cell within Ru of (x, y),
        ties to the lower cell index ``a * L + b`` ([] when Ru = 0)."""
        ru, L = self.cfg.get("unexplored_beacon_radius", 0), self.L
        if not ru:
            return []
        cand = [((a - x) ** 2 + (b - y) ** 2, a * L + b, a - x, b - y)
                for a in range(L) for b in range(L)
                if not self.explored[a, b] and (a - x) ** 2 + (b - y) ** 2 <= ru * ru]
        if not cand:
            return [0.0, 0.0, 0.0]
        _, _, dx, dy = min(cand)
        return [dx / ru, dy / ru, 1.0]


def check_world(env_td, ref: RefWorld, reward=None, world=None, tol=1e-5):
    """Compare one world of an environment output tensordict with the reference."""
    td = env_td if world is None else env_td[world]
    ag = td["agents"]
    assert ag["position"].tolist() == [list(p) for p in ref.pos]
    assert ag["energy"].tolist() == ref.energy
    assert ag["status"].tolist() == ref.status
    if ("agents", "lost") in td.keys(True):
        assert ag["lost"].tolist() == ref.lost and td["lost"].item() == ref.n_lost
    else:
        assert not any(ref.lost)
    if "breakdowns" in td.keys():
        assert td["breakdowns"].item() == ref.breakdowns
    assert (td["explored"].numpy() == ref.explored).all()
    assert td["coverage"].item() == ref.coverage == int(ref.explored.sum())
    assert td["repaired"].item() == ref.repaired
    assert td["faults"].item() == ref.faults
    assert (ag["adjacency"].numpy() == ref.adjacency()).all()
    np.testing.assert_allclose(ag["observation"].numpy(), ref.observation(), atol=1e-6)
    if reward is not None:
        np.testing.assert_allclose(ag["reward"].squeeze(-1).numpy(), reward, rtol=1e-5, atol=tol)
        assert td["terminated"].item() == ref.terminated
        assert td["truncated"].item() == ref.truncated
        assert td["done"].item() == (ref.terminated or ref.truncated)


RANGES = [0.0, 0.5, 1.0, 1.4142135, 1.4142136, 1.5, 2.0, 2.2360679, 2.24, 3.0, 4.0, 100.0]


@st.composite
def configs(draw):
    size = draw(st.integers(1, 7))
    uavs = draw(st.integers(1, min(6, size * size)))
    low = draw(st.integers(1, 4))
    high = draw(st.integers(low, low + 4))
    return dict(
        size=size, uavs=uavs, max_steps=draw(st.integers(1, 12)),
        comm_range=draw(st.sampled_from(RANGES)), explore_radius=draw(st.integers(0, 2)),
        energy_init=(low, high), energy_cost=draw(st.integers(0, 2)),
        rescue_range=draw(st.sampled_from(RANGES)), rescue_energy=draw(st.integers(0, 5)),
        new_cell_reward=draw(st.sampled_from([10.0, 1.0, 0.0, 3.5])),
        barrier_penalty=draw(st.sampled_from([10.0, 0.0, 2.5])),
        global_scale=draw(st.sampled_from([100.0, 7.0, 1.0])),
        view_radius=draw(st.integers(0, 2)), sense_radius=draw(st.integers(0, 3)),
        beacon_radius=draw(st.integers(0, 4)), frontier_sensors=draw(st.booleans()),
        near_offsets=draw(st.booleans()),
        unexplored_beacon_radius=draw(st.sampled_from([0, 0, 1, 2, 3, 9])),
    )


def given_state(cfg, batch, draw):
    size, n = cfg["size"], cfg["uavs"]
    pos = draw(st.lists(st.tuples(st.integers(0, size - 1), st.integers(0, size - 1)),
                        min_size=batch * n, max_size=batch * n))
    energy = draw(st.lists(st.integers(0, 6), min_size=batch * n, max_size=batch * n))
    return (torch.tensor(pos, dtype=torch.int64).view(batch, n, 2),
            torch.tensor(energy, dtype=torch.int64).view(batch, n))


def recorded(td, name: str, w: int):
    """The emitted draw ``("agents", name)`` of world ``w`` as lists, None when absent."""
    key = ("agents", name)
    return td[key][w].tolist() if key in td.keys(True) else None


def reference_worlds(cfg: dict, td) -> list:
    """One :class:`RefWorld` per world of ``td``, started from its positions and energies (and
    the link draw of the reset, when links can drop)."""
    return [RefWorld(cfg, td["agents", "position"][w].tolist(),
                     td["agents", "energy"][w].tolist(), recorded(td, "link_up", w))
            for w in range(td.batch_size[0])]


def step_against_reference(env, td, refs: list, actions) -> None:
    """Step ``env`` and every reference world with each ``[B, N]`` action tensor of
    ``actions`` (replaying the env's recorded fault draws), checking every emitted value of
    every world after each step."""
    for act in actions:
        td["agents", "action"] = act
        stepped = env.step(td)
        nxt = stepped["next"]
        for w, ref in enumerate(refs):
            reward = ref.step(act[w].tolist(), recorded(nxt, "breakdown_draw", w),
                              recorded(nxt, "loss_draw", w), recorded(nxt, "link_up", w))
            check_world(nxt, ref, reward=reward, world=w)
        td = env.step_mdp(stepped)


def against_reference(cfg: dict, data) -> None:
    """A batch of 2 worlds from a random (possibly given) start state, stepped with random
    actions: the env equals the reference in every emitted value, world by world."""
    batch = 2
    env = UAVExplorationEnv(**cfg, batch_size=[batch], seed=data.draw(st.integers(0, 2**16)))
    if data.draw(st.booleans()):
        pos, energy = given_state(cfg, batch, data.draw)
        td = env.reset(TensorDict({"agents": {"position": pos, "energy": energy}},
                                  batch_size=[batch]), set_state=True)
    else:
        td = env.reset()
    refs = reference_worlds(cfg, td)
    for w in range(batch):
        check_world(td, refs[w], world=w)
    steps = data.draw(st.integers(1, 14))
    n = batch * cfg["uavs"]
    actions = (torch.tensor(data.draw(st.lists(st.integers(0, 4), min_size=n, max_size=n)))
               .view(batch, cfg["uavs"]) for _ in range(steps))
    step_against_reference(env, td, refs, actions)


@SETTINGS
@given(cfg=configs(), data=st.data())
def test_matches_reference(cfg, data):
    """Random configs, random start states, random actions: the env equals the reference."""
    against_reference(cfg, data)


FAULT_VALUES = [0.0, 0.3, 1.0, (0.0, 0.6), (0.5, 1.0)]


@st.composite
def fault_configs(draw):
    """:func:`configs` with the fault processes, at least one of them on."""
    cfg = draw(configs())
    names = ("fault_rate", "loss_prob", "link_drop")
    on = draw(st.sampled_from(names))
    for name in names:
        values = FAULT_VALUES[1:] if name == on else FAULT_VALUES
        cfg[name] = draw(st.sampled_from(values))
    return cfg


@SETTINGS
@given(cfg=fault_configs(), data=st.data())
def test_matches_reference_replaying_the_fault_draws(cfg, data):
    """The fault processes on (breakdowns, losses, broken links, numbers or ranges): the
    reference replays the emitted draws and equals the env in every other emitted value."""
    against_reference(cfg, data)


@pytest.mark.parametrize("rescue_range", [1.0, 2.0])
def test_crowded_episodes_under_every_fault_match_reference(rescue_range):
    """Long crowded episodes with all three processes on: many breakdowns, losses, rescues and
    broken links, replayed by the reference."""
    cfg = dict(size=6, uavs=12, max_steps=40, comm_range=3.0, explore_radius=0,
               energy_init=(2, 8), energy_cost=1, rescue_range=rescue_range, rescue_energy=5,
               new_cell_reward=10.0, barrier_penalty=10.0, global_scale=100.0, view_radius=1,
               sense_radius=2, beacon_radius=3, fault_rate=(0.02, 0.2), loss_prob=0.3,
               link_drop=(0.2, 0.8))
    env = UAVExplorationEnv(**cfg, batch_size=[4], seed=6)
    td = env.reset()
    refs = reference_worlds(cfg, td)
    gen = torch.Generator().manual_seed(2)
    step_against_reference(env, td, refs,
                           (torch.randint(0, 5, (4, 12), generator=gen) for _ in range(40)))
    assert sum(r.breakdowns for r in refs) > 0 and sum(r.n_lost for r in refs) > 0
    assert sum(r.repaired for r in refs) > 0


@SETTINGS
@given(cfg=configs(), data=st.data())
def test_invariants(cfg, data):
    """Energy >= 0, status == energy > 0, coverage == explored count, monotone, <= L*L; faulty
    UAVs never move; positions on the map; adjacency symmetric without self loops."""
    batch = data.draw(st.integers(1, 3))
    env = UAVExplorationEnv(**cfg, batch_size=[batch], seed=data.draw(st.integers(0, 2**16)))
    td = env.reset()
    size = cfg["size"]
    prev_cov = td["coverage"].clone()
    for _ in range(data.draw(st.integers(1, 12))):
        td = env.rand_step(td)
        nxt = td["next"]
        ag, ag0 = nxt["agents"], td["agents"]
        assert (ag["energy"] >= 0).all()
        assert (ag["status"] == (ag["energy"] > 0)).all()
        cov = nxt["coverage"]
        assert (cov.squeeze(-1) == nxt["explored"].flatten(1).sum(1)).all()
        assert (cov >= prev_cov).all() and (cov <= size * size).all()
        faulty0 = ~ag0["status"]
        assert (ag["position"][faulty0] == ag0["position"][faulty0]).all()
        assert ((ag["position"] >= 0) & (ag["position"] < size)).all()
        adj = ag["adjacency"]
        assert (adj == adj.transpose(-1, -2)).all()
        assert not adj.diagonal(dim1=-2, dim2=-1).any()
        prev_cov = cov.clone()
        td = env.step_mdp(td)


@SETTINGS
@given(cfg=configs(), data=st.data())
def test_world_alone_equals_world_in_batch(cfg, data):
    """A world stepped alone (batch_size=[]) equals the same world inside a batch of 3."""
    batch, n = 3, cfg["uavs"]
    pos, energy = given_state(cfg, batch, data.draw)
    big = UAVExplorationEnv(**cfg, batch_size=[batch], seed=1)
    tdb = big.reset(TensorDict({"agents": {"position": pos, "energy": energy}}, batch_size=[batch]),
                    set_state=True)
    w = data.draw(st.integers(0, batch - 1))
    one = UAVExplorationEnv(**cfg, batch_size=[], seed=2)
    td1 = one.reset(TensorDict({"agents": {"position": pos[w], "energy": energy[w]}}, []),
                    set_state=True)
    for _ in range(data.draw(st.integers(1, 10))):
        actions = torch.tensor(data.draw(st.lists(st.integers(0, 4), min_size=batch * n,
                                                  max_size=batch * n))).view(batch, n)
        tdb["agents", "action"] = actions
        td1["agents", "action"] = actions[w]
        sb, s1 = big.step(tdb), one.step(td1)
        assert (sb["next"][w] == s1["next"]).all()
        tdb, td1 = big.step_mdp(sb), one.step_mdp(s1)


@pytest.mark.parametrize("rescue_range", [0.0, 1.0, 1.5, 2.0, 3.0])
def test_crowded_episodes_with_many_rescues_match_reference(rescue_range):
    """Long episodes of a crowded world (many faults, rescues, shared cells) match the reference."""
    cfg = dict(size=6, uavs=12, max_steps=40, comm_range=2.5, explore_radius=0,
               energy_init=(1, 4), energy_cost=1, rescue_range=rescue_range, rescue_energy=3,
               new_cell_reward=10.0, barrier_penalty=10.0, global_scale=100.0, view_radius=1,
               sense_radius=2)
    env = UAVExplorationEnv(**cfg, batch_size=[4], seed=5)
    td = env.reset()
    refs = reference_worlds(cfg, td)
    gen = torch.Generator().manual_seed(0)
    step_against_reference(env, td, refs,
                           (torch.randint(0, 5, (4, 12), generator=gen) for _ in range(40)))
    assert sum(r.repaired for r in refs) > 0  # range 0 still rescues on the same cell


def test_large_explore_squares_use_the_int32_mirror_and_match_reference():
    """N * (2r+1)^2 > 125 explorer entries per world: bookkeeping on an int32 mirror map."""
    cfg = dict(size=7, uavs=6, max_steps=30, comm_range=2.0, explore_radius=2, energy_init=(2, 6),
               energy_cost=1, rescue_range=1.0, rescue_energy=4, new_cell_reward=10.0,
               barrier_penalty=10.0, global_scale=100.0, view_radius=2, sense_radius=3)
    env = UAVExplorationEnv(**cfg, batch_size=[3], seed=2)
    assert env._s.work is not env._s.map
    td = env.reset()
    refs = reference_worlds(cfg, td)
    gen = torch.Generator().manual_seed(1)
    step_against_reference(env, td, refs,
                           (torch.randint(0, 5, (3, 6), generator=gen) for _ in range(30)))


@pytest.mark.parametrize("explore_radius", [0, 1])
def test_summed_area_table_stays_exact(explore_radius):
    """The incrementally updated summed-area table equals one rebuilt from the explored map, both
    when most worlds find new cells (one batched update) and when few do (only those updated)."""
    from ergn_rl.envs.observation import sat_from_explored

    env = UAVExplorationEnv(size=9, uavs=5, explore_radius=explore_radius, batch_size=[16],
                            seed=3, energy_init=(2, 30))
    td = env.reset()
    for _ in range(40):
        td = env.step_mdp(env.rand_step(td))
        assert torch.equal(env._s.sat, sat_from_explored(env.explored))
    energy = torch.zeros(16, 5, dtype=torch.int64)
    energy[:3] = 50  # 13 worlds of faulty UAVs: few worlds find anything
    td = env.reset(TensorDict({"agents": {"energy": energy}}, [16]), set_state=True)
    for _ in range(20):
        td = env.step_mdp(env.rand_step(td))
        assert torch.equal(env._s.sat, sat_from_explored(env.explored))


SWITCHES = [dict(frontier_sensors=f, near_offsets=n, beacon_radius=rb,
                 unexplored_beacon_radius=ru)
            for f in (True, False) for n in (True, False) for rb in (0, 3) for ru in (0, 2)]


@SETTINGS
@given(size=st.integers(1, 40), view_radius=st.integers(0, 3), extra_bits=st.integers(0, 2),
       switches=st.sampled_from(SWITCHES))
def test_layout_and_obs_dim_agree_for_every_switch_combination(size, view_radius, extra_bits,
                                                               switches):
    """The layout tiles ``0..obs_dim`` in order, has exactly the switched-on features with their
    lengths, and ``observation_dim``, ``observation_layout`` and the env (its spec and its
    output) agree on it."""
    from ergn_rl.envs import observation_dim, observation_layout

    bits = max(1, (size - 1).bit_length()) + extra_bits
    fields = dict(size=size, view_radius=view_radius, position_bits=bits, **switches)
    layout = observation_layout(**fields, uavs=1, comm_range=2.0)  # other fields are ignored
    per_status = 17 if switches["near_offsets"] else 9
    want = [("energy", 1), ("status", 1), ("x_bits", bits), ("y_bits", bits),
            ("patch", (2 * view_radius + 1) ** 2), ("healthy_neighbours", per_status),
            ("faulty_neighbours", per_status)]
    want += [("frontier", 4)] * switches["frontier_sensors"]
    want += [("beacons", 6)] * (switches["beacon_radius"] > 0)
    want += [("unexplored", 3)] * (switches["unexplored_beacon_radius"] > 0)
    assert [(name, b - a) for name, a, b in layout] == want
    assert [a for _, a, _ in layout] == [0] + [b for _, _, b in layout[:-1]]
    dim = (2 + 2 * bits + (2 * view_radius + 1) ** 2 + 2 * per_status
           + 4 * switches["frontier_sensors"] + 6 * (switches["beacon_radius"] > 0)
           + 3 * (switches["unexplored_beacon_radius"] > 0))
    assert layout[-1][2] == dim == observation_dim(**fields)
    assert UAVExplorationEnv.observation_dim(**fields, max_steps=3) == dim
    env = UAVExplorationEnv(**fields, uavs=1, batch_size=[2], seed=0)
    assert env.obs_dim == dim and env.observation_layout == layout
    assert env.observation_spec["agents", "observation"].shape == (2, 1, dim)
    assert env.reset()["agents", "observation"].shape == (2, 1, dim)


def merged_direction_counts(counts: torch.Tensor) -> torch.Tensor:
    """``[..., 17]`` near/far counts of one status -> the ``[..., 9]`` direction-only counts:
    direction ``(sx+1)*3 + (sy+1)`` sums the near offset of that index (the exact offset of a
    neighbour one cell away is its direction) and, except for the same cell, the far bucket of
    that direction."""
    far = [(sx, sy) for sx in (-1, 0, 1) for sy in (-1, 0, 1) if (sx, sy) != (0, 0)]
    out = counts[..., :9].clone()
    for k, (sx, sy) in enumerate(far):
        out[..., (sx + 1) * 3 + (sy + 1)] += counts[..., 9 + k]
    return out


def reduced_observation(full: torch.Tensor, layout: dict, frontier_sensors: bool,
                        near_offsets: bool, beacons: bool, unexplored: bool) -> torch.Tensor:
    """The full observation (every switch on) with the switched-off columns removed (and the
    near/far counts merged by direction)."""
    parts = []
    off = {"frontier": not frontier_sensors, "beacons": not beacons, "unexplored": not unexplored}
    for name, (a, b) in layout.items():
        col = full[..., a:b]
        if name.endswith("_neighbours") and not near_offsets:
            col = merged_direction_counts(col)
        if off.get(name, False):
            continue
        parts.append(col)
    return torch.cat(parts, -1)


@SETTINGS
@given(cfg=configs(), switches=st.sampled_from(SWITCHES), data=st.data())
def test_switching_features_off_removes_their_columns(cfg, switches, data):
    """Same world, same actions: an env with features switched off emits the full env's
    observation without those columns (direction counts = near + far counts with
    ``near_offsets=False``), and every other value unchanged."""
    batch = 2
    radii = ("beacon_radius", "unexplored_beacon_radius")
    cfg = {**cfg, **{r: max(cfg[r], 1) for r in radii}}
    pos, energy = given_state(cfg, batch, data.draw)
    start = TensorDict({"agents": {"position": pos, "energy": energy}}, batch_size=[batch])
    full = UAVExplorationEnv(**{**cfg, "frontier_sensors": True, "near_offsets": True},
                             batch_size=[batch], seed=0)
    part = UAVExplorationEnv(**{**cfg, **switches, **{r: cfg[r] if switches[r] else 0
                                                      for r in radii}},
                             batch_size=[batch], seed=0)
    layout = {name: (a, b) for name, a, b in full.observation_layout}
    td_full = full.reset(start.clone(), set_state=True)
    td_part = part.reset(start.clone(), set_state=True)
    n = batch * cfg["uavs"]
    for _ in range(data.draw(st.integers(0, 8)) + 1):
        want = reduced_observation(td_full["agents", "observation"], layout,
                                   switches["frontier_sensors"], switches["near_offsets"],
                                   switches["beacon_radius"] > 0,
                                   switches["unexplored_beacon_radius"] > 0)
        torch.testing.assert_close(td_part["agents", "observation"], want, rtol=0, atol=1e-6)
        for key in td_full.keys(True, True):
            if key not in (("agents", "observation"), ("next", "agents", "observation")):
                assert torch.equal(td_full[key], td_part[key]), key
        act = torch.tensor(data.draw(st.lists(st.integers(0, 4), min_size=n, max_size=n)))
        act = act.view(batch, cfg["uavs"])
        td_full = full.step_mdp(full.step(td_full.set(("agents", "action"), act)))
        td_part = part.step_mdp(part.step(td_part.set(("agents", "action"), act.clone())))


def test_without_frontier_sensors_no_summed_area_table_is_kept():
    env = UAVExplorationEnv(size=9, uavs=4, batch_size=[3], seed=0, frontier_sensors=False)
    env.rollout(5)
    assert env._s.sat is None and not env._tables.frontier


@SETTINGS
@given(cfg=configs(), data=st.data())
def test_pair_codes_equal_the_table_lookup_written_out(cfg, data):
    """The pair codes (one key lookup per UAV, then a broadcast difference) equal the pair-code
    table read at ``(dx + L-1) * (2L-1) + (dy + L-1)``, plus ``(2L-1)^2`` when j is no rescuer,
    pair by pair, with ``not_neighbour`` on the diagonal."""
    batch, n, size = 3, cfg["uavs"], cfg["size"]
    env = UAVExplorationEnv(**cfg, batch_size=[batch], seed=0)
    pos, _ = given_state(cfg, batch, data.draw)
    cell = (pos[..., 0] * size + pos[..., 1]).view(-1)
    rescuer = torch.tensor(data.draw(st.lists(st.booleans(), min_size=batch * n,
                                              max_size=batch * n)))
    t, span = env._tables, 2 * size - 1
    dx = pos[:, None, :, 0] - pos[:, :, None, 0]  # [B, i, j]: j minus i
    dy = pos[:, None, :, 1] - pos[:, :, None, 1]
    rel = (dx + size - 1) * span + (dy + size - 1)
    for who in (rescuer, None):
        no_rescuer = torch.ones(batch, 1, n, dtype=torch.int64) if who is None else \
            (~who).view(batch, 1, n).long()
        want = t.pair_code[rel + span * span * no_rescuer]
        want[:, range(n), range(n)] = t.not_neighbour
        got = env._builder.pair_codes(cell, who).view(batch, n, n)
        assert torch.equal(got, want)


def beacons_from_distances(pos: torch.Tensor, status: torch.Tensor, radius: int) -> torch.Tensor:
    """The beacons computed from the float distance matrix, as the environment first did
    (``[B, N, 2]`` positions, ``[B, N]`` statuses -> ``[B * N, 6]``)."""
    b, n = status.shape
    x, y = pos[..., 0].float(), pos[..., 1].float()
    dx = x.unsqueeze(1) - x.unsqueeze(2)  # [B, N(i), N(j)]: j minus i
    dy = y.unsqueeze(1) - y.unsqueeze(2)
    d2 = dx * dx + dy * dy
    d2.diagonal(dim1=1, dim2=2).fill_(float("inf"))
    d2 = torch.where(d2 <= radius ** 2, d2, float("inf"))
    healthy = status.view(b, 1, n)
    inf = d2.new_tensor(float("inf"))
    key = torch.stack([torch.where(healthy, d2, inf), torch.where(healthy, inf, d2)], 2)
    best, j = key.min(-1)
    off = torch.stack([torch.gather(dx, 2, j), torch.gather(dy, 2, j)], -1)
    found = (best <= radius ** 2).unsqueeze(-1)
    return torch.cat([off.mul_(1.0 / radius) * found, found.float()], -1).view(b * n, 6)


@SETTINGS
@given(cfg=configs(), radius=st.integers(1, 12), data=st.data())
def test_beacons_are_bit_identical_to_the_distance_matrix_computation(cfg, radius, data):
    """The beacons from the pair keys (nearest = minimum of ``d2 << shift | j``) equal, bit for
    bit (signed zeros included), the float distance-matrix computation, on random states."""
    batch = 3
    cfg = {**cfg, "beacon_radius": radius}
    env = UAVExplorationEnv(**cfg, batch_size=[batch], seed=0)
    pos, energy = given_state(cfg, batch, data.draw)
    td = env.reset(TensorDict({"agents": {"position": pos, "energy": energy}}, [batch]),
                   set_state=True)
    a, b = {name: (a, b) for name, a, b in env.observation_layout}["beacons"]
    n = batch * cfg["uavs"]
    for _ in range(3):
        want = beacons_from_distances(td["agents", "position"], td["agents", "status"], radius)
        got = td["agents", "observation"].reshape(-1, env.obs_dim)[:, a:b]
        assert torch.equal(got.view(torch.int32), want.view(torch.int32))
        act = torch.tensor(data.draw(st.lists(st.integers(0, 4), min_size=n, max_size=n)))
        td = env.step_mdp(env.step(td.set(("agents", "action"), act.view(batch, -1))))


def unexplored_by_brute_force(cells: list, explored: np.ndarray, radius: int) -> np.ndarray:
    """The unexplored beacon of UAVs on ``cells`` (``[W][N]`` lists of ``(x, y)``) over the
    maps ``explored`` ``[W, L, L]``, by scanning every cell in index order (``[W * N, 3]``)."""
    size, rows = explored.shape[1], []
    for w, world in enumerate(cells):
        for x, y in world:
            best = None
            for c in range(size * size):  # index order: the first of equal distances is kept
                a, b = divmod(c, size)
                d2 = (a - x) ** 2 + (b - y) ** 2
                if not explored[w, a, b] and d2 <= radius * radius and (
                        best is None or d2 < best[0]):
                    best = (d2, a - x, b - y)
            rows.append([0.0, 0.0, 0.0] if best is None else
                        [best[1] / radius, best[2] / radius, 1.0])
    return np.array(rows, dtype=np.float32)


@SETTINGS
@given(size=st.integers(1, 16), uavs=st.integers(1, 4), radius=st.integers(1, 24),
       data=st.data())
def test_unexplored_beacon_equals_a_scan_of_every_cell(size, uavs, radius, data):
    """The unexplored beacon (ranks of the offsets, minimum over the unexplored cells) equals,
    bit for bit, a scan of the cells in index order, on random maps larger than the reference's
    (every share of explored cells, the off-map marker untouched)."""
    batch, n_cells = 2, size * size
    env = UAVExplorationEnv(size=size, uavs=min(uavs, n_cells), unexplored_beacon_radius=radius,
                            batch_size=[batch], seed=0)
    n = env.n_agents
    share = data.draw(st.sampled_from([0.0, 0.5, 0.9, 1.0]))
    gen = torch.Generator().manual_seed(data.draw(st.integers(0, 2**16)))
    explored = torch.rand(batch, n_cells, generator=gen) < share
    cell = torch.randint(0, n_cells, (batch * n,), generator=gen)
    cell_map = torch.cat([explored.to(torch.int8), torch.full((batch, 1), -1, dtype=torch.int8)],
                         1)
    out = torch.full((batch * n, 3), float("nan"))
    env._builder._unexplored(out, cell, cell_map)
    cells = [[divmod(int(c), size) for c in cell[w * n:(w + 1) * n]] for w in range(batch)]
    want = unexplored_by_brute_force(cells, explored.view(batch, size, size).numpy(), radius)
    assert np.array_equal(out.numpy().view(np.int32), want.view(np.int32))
