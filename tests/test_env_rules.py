"""Hand-worked cases of the rules contract (docs/environment.md, "One step, in this order", and
the observation layout).

Each test sets a world up through reset with given positions and energies, steps it with chosen
actions and checks the numbers worked out by hand. Actions: 0 forward (y+1), 1 backward (y-1),
2 left (x-1), 3 right (x+1), 4 hover.
"""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict

from ergn_rl.envs import UAVExplorationEnv

FWD, BACK, LEFT, RIGHT, HOVER = range(5)


def make(positions, energies, batch=(), **kw):
    """A small world (5 x 5 unless told) reset to the given positions and energies."""
    kw.setdefault("size", 5)
    env = UAVExplorationEnv(uavs=len(positions) if not batch else len(positions[0]),
                            batch_size=batch, seed=0, **kw)
    td = env.reset(TensorDict({"agents": {"position": torch.tensor(positions),
                                          "energy": torch.tensor(energies)}}, batch_size=batch),
                   set_state=True)
    return env, td


def step(env, td, actions):
    """Step once; returns (the "next" tensordict, the tensordict for the following step)."""
    td["agents", "action"] = torch.tensor(actions)
    stepped = env.step(td)
    return stepped["next"], env.step_mdp(stepped)


def glob(coverage, size=5, scale=100.0):
    return (coverage - size * size) / scale


def rewards(nxt):
    return nxt["agents", "reward"].squeeze(-1).tolist()


def test_reset_from_given_state():
    env, td = make([[0, 0], [0, 0], [4, 3]], [5, 0, 99])
    ag = td["agents"]
    assert ag["position"].tolist() == [[0, 0], [0, 0], [4, 3]]  # cells may be shared
    assert ag["energy"].tolist() == [5, 0, 99]  # energies outside energy_init are kept
    assert ag["status"].tolist() == [True, False, True]  # energy 0: faulty from the start
    assert td["faults"].item() == 0 and td["repaired"].item() == 0  # ... which is no fault event
    assert td["coverage"].item() == 2
    assert td["explored"][0, 0] and td["explored"][4, 3] and td["explored"].sum() == 2
    assert not td["done"].any() and not td["terminated"].any() and not td["truncated"].any()
    assert ag["adjacency"].tolist() == [[False, True, False], [True, False, False],
                                        [False, False, False]]


def test_barrier_hit():
    env, td = make([[0, 0]], [10])
    nxt, td = step(env, td, [BACK])  # y-1 leaves the map
    assert nxt["agents", "position"].tolist() == [[0, 0]]
    assert nxt["agents", "energy"].tolist() == [9]  # the attempt still costs energy
    assert rewards(nxt) == pytest.approx([-10 + glob(1)])
    nxt, td = step(env, td, [LEFT])
    assert rewards(nxt) == pytest.approx([-10 + glob(1)])
    nxt, td = step(env, td, [FWD])  # a legal move onto a new cell
    assert nxt["agents", "position"].tolist() == [[0, 1]]
    assert rewards(nxt) == pytest.approx([10 + glob(2)])
    nxt, td = step(env, td, [HOVER])  # hovering costs energy too, no reward but the global term
    assert nxt["agents", "energy"].tolist() == [6]
    assert rewards(nxt) == pytest.approx([glob(2)])


def test_fault_and_rescue_in_the_same_step():
    env, td = make([[2, 2], [2, 4]], [1, 10], rescue_energy=20)
    nxt, td = step(env, td, [HOVER, BACK])
    # UAV 0 runs dry (fault); UAV 1 arrives next to it (distance 1) and rescues it (repair)
    assert nxt["agents", "position"].tolist() == [[2, 2], [2, 3]]
    assert nxt["agents", "energy"].tolist() == [20, 9]
    assert nxt["agents", "status"].tolist() == [True, True]
    assert nxt["faults"].item() == 1 and nxt["repaired"].item() == 1
    assert rewards(nxt) == pytest.approx([glob(3), 10 + glob(3)])


def test_rescued_uav_moves_from_the_next_step_on():
    env, td = make([[2, 2], [2, 3]], [0, 10])
    nxt, td = step(env, td, [RIGHT, HOVER])  # faulty at the start: the action is ignored
    assert nxt["agents", "position"].tolist() == [[2, 2], [2, 3]]
    assert nxt["agents", "status"].tolist() == [True, True]
    assert rewards(nxt)[0] == pytest.approx(glob(2))  # no hit, no share: global term only
    nxt, td = step(env, td, [RIGHT, HOVER])
    assert nxt["agents", "position"].tolist() == [[3, 2], [2, 3]]
    assert nxt["agents", "energy"].tolist() == [19, 8]


def test_two_uavs_split_a_new_cell():
    env, td = make([[1, 2], [3, 2]], [10, 10])
    nxt, td = step(env, td, [RIGHT, LEFT])  # both enter (2, 2), which is new
    assert nxt["agents", "position"].tolist() == [[2, 2], [2, 2]]
    assert nxt["coverage"].item() == 3
    assert rewards(nxt) == pytest.approx([5 + glob(3), 5 + glob(3)])


def test_three_uavs_split_a_new_cell_and_a_faulty_one_gets_nothing():
    env, td = make([[1, 2], [3, 2], [2, 1], [2, 2]], [10, 10, 10, 0])
    nxt, _ = step(env, td, [RIGHT, LEFT, FWD, FWD])
    # (2, 2) was explored at reset by the faulty UAV 3 standing on it: nothing new
    assert rewards(nxt) == pytest.approx([glob(4)] * 4)
    env, td = make([[1, 2], [3, 2], [2, 1], [0, 0]], [10, 10, 10, 0])
    nxt, _ = step(env, td, [RIGHT, LEFT, FWD, FWD])
    assert rewards(nxt) == pytest.approx([10 / 3 + glob(5)] * 3 + [glob(5)])


def test_faulty_uavs_side_by_side_do_not_rescue_each_other():
    env, td = make([[1, 1], [1, 2], [4, 4]], [0, 0, 10])
    for _ in range(3):
        nxt, td = step(env, td, [FWD, FWD, HOVER])
        assert nxt["agents", "status"].tolist() == [False, False, True]
        assert nxt["agents", "position"].tolist() == [[1, 1], [1, 2], [4, 4]]
        assert nxt["repaired"].item() == 0 and nxt["faults"].item() == 0
        assert rewards(nxt) == pytest.approx([glob(3)] * 3)


def test_a_uav_running_dry_does_not_rescue():
    env, td = make([[1, 1], [1, 2]], [1, 0])
    nxt, _ = step(env, td, [HOVER, HOVER])  # UAV 0 faults this step: it is no rescuer
    assert nxt["agents", "status"].tolist() == [False, False]
    assert nxt["faults"].item() == 1 and nxt["repaired"].item() == 0


def test_no_rescue_chains():
    # UAV 2 arrives next to UAV 1 (rescued), which is next to UAV 0: no chain this step
    env, td = make([[0, 0], [0, 1], [0, 3]], [0, 0, 10])
    nxt, td = step(env, td, [HOVER, HOVER, BACK])
    assert nxt["agents", "status"].tolist() == [False, True, True]
    assert nxt["repaired"].item() == 1
    nxt, td = step(env, td, [HOVER, HOVER, HOVER])  # now UAV 1 is a rescuer
    assert nxt["agents", "status"].tolist() == [True, True, True]
    assert nxt["agents", "energy"].tolist() == [20, 19, 8]
    assert nxt["repaired"].item() == 2


@pytest.mark.parametrize("dxy, rescued", [((0, 0), True), ((1, 0), True), ((0, -1), True),
                                          ((1, 1), False), ((2, 0), False)])
def test_rescue_range_one_is_the_cell_and_its_four_sides(dxy, rescued):
    env, td = make([[2, 2], [2 + dxy[0], 2 + dxy[1]]], [0, 10], rescue_range=1.0)
    nxt, _ = step(env, td, [HOVER, HOVER])
    assert nxt["agents", "status"].tolist() == [rescued, True]


@pytest.mark.parametrize("comm_range, diagonal", [(1.0, False), (1.4142135, False),
                                                  (1.4142136, True), (2.0, True)])
def test_adjacency_boundaries_are_exact(comm_range, diagonal):
    env, td = make([[1, 1], [2, 2], [1, 2], [4, 4]], [5] * 4, comm_range=comm_range)
    adj = td["agents", "adjacency"]
    assert adj[0, 1].item() == diagonal and adj[1, 0].item() == diagonal
    assert adj[0, 2] and adj[2, 1]  # distance 1
    assert not adj[0, 3] and not adj.diagonal().any()


def test_truncation_at_max_steps():
    env, td = make([[0, 0]], [50], max_steps=3)
    for k in range(1, 4):
        nxt, td = step(env, td, [HOVER])
        assert nxt["truncated"].item() == (k == 3)
        assert nxt["done"].item() == (k == 3)
        assert not nxt["terminated"].item()


def test_termination_on_full_coverage():
    env, td = make([[0, 0]], [50], size=2, max_steps=3)
    for k, a in enumerate([FWD, RIGHT, BACK], start=1):
        nxt, td = step(env, td, [a])
        assert nxt["coverage"].item() == k + 1
    assert nxt["terminated"].item() and nxt["truncated"].item() and nxt["done"].item()
    assert rewards(nxt) == pytest.approx([10.0])  # the global term is 0 at full coverage


def test_no_ending_when_every_uav_is_faulty():
    env, td = make([[0, 0], [4, 4]], [1, 1], max_steps=5)
    nxt, td = step(env, td, [HOVER, HOVER])
    assert nxt["agents", "status"].tolist() == [False, False]
    assert not nxt["done"].item()
    for _ in range(3):
        nxt, td = step(env, td, [FWD, FWD])
        assert rewards(nxt) == pytest.approx([glob(2)] * 2) and not nxt["done"].item()


def test_explore_radius():
    env, td = make([[0, 0]], [10], explore_radius=1)
    assert td["coverage"].item() == 4  # the 3 x 3 square, clipped to the map
    nxt, _ = step(env, td, [RIGHT])  # at (1, 0): (2, 0) and (2, 1) are new
    assert nxt["coverage"].item() == 6
    assert rewards(nxt) == pytest.approx([20 + glob(6)])


def test_energy_cost_zero_never_faults_and_rescue_energy_zero_never_repairs():
    env, td = make([[0, 0], [0, 1]], [1, 0], energy_cost=0, rescue_energy=0)
    for _ in range(3):
        nxt, td = step(env, td, [HOVER, HOVER])
        assert nxt["agents", "energy"].tolist() == [1, 0]
        assert nxt["faults"].item() == 0 and nxt["repaired"].item() == 0


def test_partial_reset():
    env = UAVExplorationEnv(size=6, uavs=3, batch_size=[3], seed=7, max_steps=50)
    td = env.reset()
    for _ in range(4):
        td = env.step_mdp(env.rand_step(td))
    before = td.clone()
    # TorchRL's convention: pass the current tensordict with the "_reset" mask; set_state=False
    # (what collectors do) so that the current positions are not taken as a state to start from
    td["_reset"] = torch.tensor([[True], [False], [True]])
    out = env.reset(td, set_state=False)
    for w in (0, 2):
        assert out["coverage"][w].item() == out["explored"][w].sum().item()
        assert out["repaired"][w].item() == 0 and out["faults"][w].item() == 0
        assert out["agents", "status"][w].all()
        assert not torch.equal(out["agents", "observation"][w], before["agents", "observation"][w])
    for key in [("agents", "position"), ("agents", "energy"), ("agents", "observation"),
                ("agents", "adjacency"), "explored", "coverage", "repaired", "faults"]:
        assert torch.equal(out[key][1], before[key][1]), key
    # the kept world's step counter runs on: 4 steps done, truncation after 46 more
    td = out
    for k in range(46):
        td = env.rand_step(td)
        assert td["next", "truncated"][1].item() == (k == 45)
        assert not td["next", "truncated"][0].item()
        td = env.step_mdp(td)


def test_partial_reset_to_given_state_and_maybe_reset():
    env = UAVExplorationEnv(size=6, uavs=2, batch_size=[2], seed=3, max_steps=2)
    td = env.reset()
    td = env.step_mdp(env.rand_step(td))
    kept = td["agents", "position"][0].clone()
    td["_reset"] = torch.tensor([[False], [True]])
    td["agents", "position"] = torch.tensor([[kept.tolist(), [[0, 0], [1, 0]]]])[0]
    td["agents", "energy"] = torch.tensor([[1, 1], [7, 0]])
    out = env.reset(td.clone(), set_state=True)  # only world 1 starts from the given state
    assert out["agents", "position"][1].tolist() == [[0, 0], [1, 0]]
    assert out["agents", "energy"][1].tolist() == [7, 0]
    assert out["coverage"][1].item() == 2
    assert torch.equal(out["agents", "position"][0], kept)
    assert torch.equal(env.positions[0], kept)  # the world that was not reset did not move
    # collectors: step_and_maybe_reset resets the finished worlds by themselves
    env = UAVExplorationEnv(size=6, uavs=2, batch_size=[2], seed=3, max_steps=2)
    td = env.reset()
    for k in range(5):
        stepped, td = env.step_and_maybe_reset(env.rand_action(td))
        assert stepped["next", "truncated"].all().item() == (k % 2 == 1)
        assert not td["done"].any()


def test_reset_ignores_given_state_with_set_state_false():
    env = UAVExplorationEnv(size=5, uavs=2, seed=0)
    given = TensorDict({"agents": {"position": torch.tensor([[0, 0], [0, 0]])}}, [])
    out = env.reset(given.clone(), set_state=False)
    assert out["agents", "position"].tolist() != [[0, 0], [0, 0]]  # sampled: distinct cells
    out = env.reset(given.clone(), set_state=True)
    assert out["agents", "position"].tolist() == [[0, 0], [0, 0]]
    with pytest.warns(FutureWarning):  # TorchRL 0.14: honoured without set_state, with a warning
        out = env.reset(given.clone())
    assert out["agents", "position"].tolist() == [[0, 0], [0, 0]]


def test_observation_by_hand():
    env, td = make([[5, 29], [5, 27], [6, 28], [9, 29]], [40, 0, 10, 20], size=30)
    assert env.obs_dim == 59 == UAVExplorationEnv.observation_dim(size=30, view_radius=1)
    o = td["agents", "observation"][0].tolist()
    assert o[0] == pytest.approx(1.0) and o[1] == 1.0  # energy 40 / max(40, 20), healthy
    assert o[2:7] == [0, 0, 1, 0, 1]  # x = 5
    assert o[7:12] == [1, 1, 1, 0, 1]  # y = 29
    # patch (dx, dy) for dx, dy in -1..1: y = 30 is off the map
    assert o[12:21] == [0, 0, -1, 0, 1, -1, 1, 0, -1]  # (6, 28) holds UAV 2: explored
    healthy, faulty = o[21:38], o[38:55]
    # UAV 2 at (+1, -1) is near: offset bucket (1+1)*3 + (-1+1) = 6; UAV 3 at (+4, 0), distance
    # exactly 4, is far: direction (1, 0) is far bucket 6 -> 9 + 6 = 15
    assert healthy == pytest.approx([0] * 6 + [0.25] + [0] * 8 + [0.25, 0])
    # UAV 1 at (0, -2) is faulty and far: direction (0, -1) is far bucket 3 -> 12
    assert faulty == pytest.approx([0] * 12 + [0.25] + [0] * 4)
    # frontier: north is off the map; south x 0..10, y 24..28 = 55 cells, of which (5, 27) and
    # (6, 28) are explored
    assert o[55] == 0.0
    assert o[56] == pytest.approx(53 / 55)
    assert o[57] == pytest.approx(1.0)  # west: x 0..4, y 24..29: nothing explored
    # east: x 6..10, y 24..29 = 30 cells; (6, 28) and (9, 29) explored
    assert o[58] == pytest.approx(28 / 30)
    assert env.observation_layout == [("energy", 0, 1), ("status", 1, 2), ("x_bits", 2, 7),
                                      ("y_bits", 7, 12), ("patch", 12, 21),
                                      ("healthy_neighbours", 21, 38),
                                      ("faulty_neighbours", 38, 55), ("frontier", 55, 59)]


def test_position_bits_pad_the_binary_code_and_must_fit_the_map():
    env = UAVExplorationEnv(size=30, uavs=2, position_bits=6)
    assert env.obs_dim == 59 + 2
    td = env.reset(TensorDict({"agents": TensorDict(
        {"position": torch.tensor([[5, 29], [0, 0]])}, [2])}, []), set_state=True)
    o = td["agents", "observation"][0].tolist()
    assert o[2:8] == [0, 0, 0, 1, 0, 1]  # x = 5 in 6 bits
    assert o[8:14] == [0, 1, 1, 1, 0, 1]  # y = 29
    assert UAVExplorationEnv(size=40, uavs=2, position_bits=6).obs_dim == env.obs_dim
    with pytest.raises(ValueError, match=r"position_bits must be >= 6 .*size=40"):
        UAVExplorationEnv(size=40, position_bits=5)


def test_beacons_point_to_the_nearest_healthy_and_faulty_uav_in_reach():
    # reach 5: UAV 1 (faulty) is exactly 5 from UAV 0 (3-4-5), UAV 2 is 10 away from 0 and
    # sqrt(65) from 1; UAV 3 (healthy) shares UAV 2's cell. Reach is Euclidean and inclusive
    env, td = make([[0, 0], [3, 4], [10, 0], [10, 0]], [10, 0, 10, 10], size=30,
                   beacon_radius=5)
    assert env.obs_dim == 59 + 6 == UAVExplorationEnv.observation_dim(beacon_radius=5)
    assert env.observation_layout[-1] == ("beacons", 59, 65)
    b = td["agents", "observation"][:, 59:].tolist()
    assert b[0] == pytest.approx([0, 0, 0, 0.6, 0.8, 1])  # no healthy in reach; faulty 1
    assert b[1] == pytest.approx([-0.6, -0.8, 1, 0, 0, 0])  # healthy 0; a faulty UAV sees too
    assert b[2] == pytest.approx([0, 0, 1, 0, 0, 0])  # healthy 3 on its own cell
    assert b[3] == pytest.approx([0, 0, 1, 0, 0, 0])
    # the beacons follow the state: UAV 0 moves right to (1, 0), faulty 1 is now at (2, 4)
    td = env.step(td.set(("agents", "action"), torch.tensor([3, 4, 4, 4])))
    b = td["next", "agents", "observation"][:, 59:]
    torch.testing.assert_close(b[0], torch.tensor([0, 0, 0, 0.4, 0.8, 1]))
    torch.testing.assert_close(b[1], torch.tensor([-0.4, -0.8, 1, 0, 0, 0]))


def painted(observer, unexplored, size):
    """Positions that leave exactly ``unexplored`` unexplored at reset (every UAV explores its
    cell): ``observer`` first, then one faulty UAV on each other cell; and their energies."""
    others = [[x, y] for x in range(size) for y in range(size)
              if (x, y) not in unexplored and [x, y] != list(observer)]
    return [list(observer)] + others, [10] + [0] * len(others)


@pytest.mark.parametrize("observer, unexplored, radius, want", [
    # nearest: (3, 2) at sqrt(5); (0, 4) at sqrt(10) is in reach too, (4, 4) is not
    ((1, 1), [(3, 2), (0, 4), (4, 4)], 4, [2 / 4, 1 / 4, 1]),
    # a tie at sqrt(2): (1, 3) (cell 1*6 + 3 = 9) before (3, 1) (cell 19) and (3, 3) (21)
    ((2, 2), [(3, 1), (1, 3), (3, 3)], 2, [-1 / 2, 1 / 2, 1]),
    # a tie at 1 in one column: (2, 1) (cell 13) before (2, 3) (cell 15)
    ((2, 2), [(2, 3), (2, 1)], 2, [0, -1 / 2, 1]),
    ((0, 0), [(3, 4)], 5, [3 / 5, 4 / 5, 1]),  # exactly at the reach: counts
    ((0, 0), [(5, 1)], 5, [0, 0, 0]),  # sqrt(26), just past the reach: nothing found
    ((0, 0), [], 9, [0, 0, 0]),  # nothing unexplored at all
])
def test_unexplored_beacon_points_to_the_nearest_unexplored_cell(observer, unexplored, radius,
                                                                 want):
    """The offset / Ru to the nearest unexplored cell within Ru (Euclidean, inclusive), ties to
    the lower cell index ``x * L + y``; a 6 x 6 map whose only unexplored cells are listed."""
    positions, energies = painted(observer, unexplored, 6)
    env, td = make(positions, energies, size=6, unexplored_beacon_radius=radius)
    assert env.observation_layout[-1] == ("unexplored", 55, 58)
    assert env.obs_dim == UAVExplorationEnv.observation_dim(size=6) + 3 == 58
    assert td["agents", "observation"][0, 55:].tolist() == pytest.approx(want)


def test_unexplored_beacon_reads_the_map_after_the_step_and_follows_the_beacons():
    """The observer flies onto the nearest unexplored cell: explored in that step, so the beacon
    of the same step's observation points to the next one. With the UAV beacons on, the three
    values come right after them."""
    positions, energies = painted((1, 1), [(1, 2), (1, 4)], 5)
    env, td = make(positions, energies, unexplored_beacon_radius=3, beacon_radius=2)
    assert [name for name, _, _ in env.observation_layout][-3:] == [
        "frontier", "beacons", "unexplored"]
    assert env.obs_dim == UAVExplorationEnv.observation_dim(beacon_radius=2, size=5) + 3
    assert td["agents", "observation"][0, -3:].tolist() == pytest.approx([0, 1 / 3, 1])
    nxt, _ = step(env, td, [FWD] + [HOVER] * (len(positions) - 1))
    assert nxt["agents", "position"][0].tolist() == [1, 2]
    assert nxt["agents", "observation"][0, -3:].tolist() == pytest.approx([0, 2 / 3, 1])
    # the faulty UAV on (0, 0) sees (1, 4) at sqrt(17), out of reach 3
    assert nxt["agents", "observation"][1, -3:].tolist() == [0, 0, 0]
    # without frontier or beacons the values follow the neighbour counts
    env, _ = make(positions, energies, unexplored_beacon_radius=3, frontier_sensors=False)
    assert [name for name, _, _ in env.observation_layout][-2:] == [
        "faulty_neighbours", "unexplored"]


def test_direction_only_neighbours_by_hand():
    """``near_offsets=False``: 9 buckets per status by ``(sign dx + 1) * 3 + (sign dy + 1)``,
    4 = the same cell; the same world as :func:`test_observation_by_hand`."""
    env, td = make([[5, 29], [5, 27], [6, 28], [9, 29]], [40, 0, 10, 20], size=30,
                   near_offsets=False)
    assert env.obs_dim == 59 - 16 == UAVExplorationEnv.observation_dim(near_offsets=False)
    o = td["agents", "observation"][0].tolist()
    healthy, faulty = o[21:30], o[30:39]
    # UAV 2 at (+1, -1): direction 2*3 + 0 = 6; UAV 3 at (+4, 0): 2*3 + 1 = 7
    assert healthy == pytest.approx([0] * 6 + [0.25, 0.25, 0])
    assert faulty == pytest.approx([0, 0, 0, 0.25, 0, 0, 0, 0, 0])  # UAV 1 at (0, -2): 1*3 + 0
    assert o[39:43] == pytest.approx([0.0, 53 / 55, 1.0, 28 / 30])  # the frontier follows
    assert [name for name, _, _ in env.observation_layout][-3:] == [
        "healthy_neighbours", "faulty_neighbours", "frontier"]


def test_paper_observation_by_hand():
    """Frontier sensors off, direction-only neighbours, no beacons: 2 + 2*3 + 9 + 18 = 35 values.
    UAV 0 (healthy) and 1 (faulty) share (2, 2); UAV 2 is at (0, 4), distance sqrt(8) <= 4."""
    env, td = make([[2, 2], [2, 2], [0, 4]], [10, 0, 20], frontier_sensors=False,
                   near_offsets=False)
    assert env.obs_dim == 35
    assert env.observation_layout == [("energy", 0, 1), ("status", 1, 2), ("x_bits", 2, 5),
                                      ("y_bits", 5, 8), ("patch", 8, 17),
                                      ("healthy_neighbours", 17, 26),
                                      ("faulty_neighbours", 26, 35)]
    third = 1 / 3
    patch = [0, 0, 0, 0, 1, 0, 0, 0, 0]  # only the own cell is explored around (2, 2)
    want = [
        # energy 10 / 40, healthy, x = 010, y = 010; healthy UAV 2 at (-2, +2): direction
        # 0*3 + 2 = 2; faulty UAV 1 on the same cell: 4
        [0.25, 1, 0, 1, 0, 0, 1, 0, *patch, 0, 0, third, 0, 0, 0, 0, 0, 0,
         0, 0, 0, 0, third, 0, 0, 0, 0],
        # the faulty UAV sees UAV 0 on its cell (4) and UAV 2 (2), both healthy
        [0.0, 0, 0, 1, 0, 0, 1, 0, *patch, 0, 0, third, 0, third, 0, 0, 0, 0, *[0] * 9],
        # energy 20 / 40, x = 000, y = 100; x = -1 and y = 5 are off the map; UAV 0 at
        # (+2, -2): direction 2*3 + 0 = 6; faulty UAV 1 likewise
        [0.5, 1, 0, 0, 0, 1, 0, 0, -1, -1, -1, 0, 1, -1, 0, 0, -1,
         0, 0, 0, 0, 0, 0, third, 0, 0, 0, 0, 0, 0, 0, 0, third, 0, 0],
    ]
    assert td["agents", "observation"].tolist() == [pytest.approx(row) for row in want]
    # UAV 2 moves down to (0, 3): the others are now at (+2, -1), still direction 6, and UAV 0
    # has rescued UAV 1 on its cell, so both count as healthy
    nxt, _ = step(env, td, [HOVER, HOVER, BACK])
    assert nxt["agents", "status"].tolist() == [True, True, True]
    o = nxt["agents", "observation"][2].tolist()
    assert o[8:17] == [-1, -1, -1, 0, 1, 1, 0, 0, 0]  # (0, 4) above it is explored now
    assert o[17:] == pytest.approx([0] * 6 + [2 * third, 0, 0] + [0] * 9)


def test_frontier_sensors_off_drops_the_four_columns():
    """The full hand-worked observation without its frontier columns 55..58."""
    positions, energies = [[5, 29], [5, 27], [6, 28], [9, 29]], [40, 0, 10, 20]
    full = make(positions, energies, size=30, beacon_radius=5)[1]["agents", "observation"]
    env, td = make(positions, energies, size=30, beacon_radius=5, frontier_sensors=False)
    assert env.obs_dim == 61 and env.observation_layout[-1] == ("beacons", 55, 61)
    assert torch.equal(td["agents", "observation"],
                       torch.cat([full[:, :55], full[:, 59:]], 1))
