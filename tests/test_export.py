"""ONNX export: the export-friendly pieces compute the same values as the TorchRL modules, and
onnxruntime picks the torch policy's action at every step of recorded episodes, for every variant,
at the traced N and at another N (random weights and committed checkpoints)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from tensordict import TensorDict

ort = pytest.importorskip("onnxruntime")
onnx = pytest.importorskip("onnx")

from ergn_rl.envs import UAVExplorationEnv, make_env  # noqa: E402
from ergn_rl.export import load_checkpoint_policy, value_net_of  # noqa: E402
from ergn_rl.modules import plain_mask, rescue_mask  # noqa: E402
from ergn_rl.policies import (  # noqa: E402
    VARIANTS,
    make_qvalue_actor,
    make_value_network,
    value_net_primers,
)
from ergn_rl.policies.onnx_export import (  # noqa: E402
    OnnxPolicy,
    closure_rescue_mask,
    export_onnx,
    lstm_step,
    onnx_actions,
    record_episode,
    squarings_for,
    verify_onnx,
)

from .conftest import ROOT, run_cli  # noqa: E402

# low batteries and a wide comm range: faults, rescues and merged rescue groups within 40 steps
SMALL = dict(size=10, uavs=4, max_steps=40, energy_init=(4, 9), comm_range=3.0, rescue_energy=8)
TINY_NET = dict(hidden=16, q_hidden=(16,), lstm_hidden=8, lstm_layers=2)
CHECKPOINTS = {v: ROOT / "docs/results/sixth_report/runs" / f"{i}_{v}_s0/policy.pt"
               for i, v in enumerate(VARIANTS)}


def _random_graphs(batch: int, n: int, p_link: float, p_fault: float, seed: int):
    g = torch.Generator().manual_seed(seed)
    adj = torch.rand(batch, n, n, generator=g) < p_link
    adj = (adj | adj.transpose(-1, -2)) & ~torch.eye(n, dtype=torch.bool)
    return adj, torch.rand(batch, n, generator=g) >= p_fault


@pytest.mark.parametrize("n", [1, 2, 3, 7, 16, 40])
def test_closure_mask_equals_rescue_mask(n):
    for p_link, p_fault in [(0.1, 0.3), (0.3, 0.5), (0.6, 0.9), (0.2, 0.0), (0.2, 1.0)]:
        adj, status = _random_graphs(64, n, p_link, p_fault, seed=n)
        got = closure_rescue_mask(adj, status, squarings_for(n))
        assert torch.equal(got, rescue_mask(adj, status)), (n, p_link, p_fault)


def test_closure_mask_on_a_long_chain():
    """A path where every other UAV is faulty: one group chaining all 41 UAVs."""
    n = 41
    adj = torch.zeros(n, n, dtype=torch.bool)
    idx = torch.arange(n - 1)
    adj[idx, idx + 1] = adj[idx + 1, idx] = True
    status = torch.arange(n) % 2 == 0
    got = closure_rescue_mask(adj, status, squarings_for(1024))
    assert torch.equal(got, rescue_mask(adj, status))
    assert bool(got.all())


def test_squarings_for():
    assert [squarings_for(n) for n in (1, 2, 3, 5, 1024, 1025)] == [0, 0, 1, 2, 10, 10]


def test_lstm_step_equals_nn_lstm():
    torch.manual_seed(0)
    lstm = torch.nn.LSTM(6, 5, 2, batch_first=True)
    x, h, c = torch.randn(7, 6), torch.randn(7, 2, 5), torch.randn(7, 2, 5)
    y, h1, c1 = lstm_step(lstm, x, h, c)
    ref, (rh, rc) = lstm(x.unsqueeze(1), (h.transpose(0, 1), c.transpose(0, 1)))
    torch.testing.assert_close(y, ref[:, 0])
    torch.testing.assert_close(h1, rh.transpose(0, 1))
    torch.testing.assert_close(c1, rc.transpose(0, 1))


NET_VARIANTS = [(v, {}) for v in VARIANTS] + [
    ("ergn_lstm", dict(lstm_position="before_gat", lstm_cell="raw")),
    ("ergn", dict(gat_layers=2, heads=2, dueling=True)),
    ("dgn", dict(skip=False)),
    ("dqn", dict(gat_layers=2)),
]


@pytest.mark.parametrize("variant, extra", NET_VARIANTS)
def test_onnx_policy_equals_value_net(variant, extra):
    """The tensor-only module (what is exported) against the TensorDict network."""
    torch.manual_seed(1)
    net = make_value_network(variant, 12, **{**TINY_NET, **extra}).eval()
    model = OnnxPolicy(net)
    obs, adj, status, *state = model.example_inputs(9, 12, seed=2)
    agents = {"observation": obs, "adjacency": adj, "status": status}
    if model.recurrent:
        state = [torch.randn(model.state_shape(9)), torch.randn(model.state_shape(9))]
        agents.update(recurrent_state_h=state[0], recurrent_state_c=state[1])
    td = TensorDict({"agents": TensorDict({k: v[None] for k, v in agents.items()},
                                          batch_size=[1, 9]),
                     "is_init": torch.zeros(1, 1, dtype=torch.bool)}, batch_size=[1])
    with torch.no_grad():
        ref = net(td)
        out = model(obs, adj, status, *state)
    torch.testing.assert_close(out[1], ref["agents", "action_value"][0])
    assert torch.equal(out[0], out[1].argmax(-1))
    if model.recurrent:
        torch.testing.assert_close(out[2], ref["next", "agents", "recurrent_state_h"][0])
        torch.testing.assert_close(out[3], ref["next", "agents", "recurrent_state_c"][0])


def _session(path) -> ort.InferenceSession:
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = 1
    return ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])


@pytest.fixture(scope="module", params=VARIANTS)
def exported(request, tmp_path_factory):
    """``(variant, value_net, session)``: a seeded random small network exported at N = 4."""
    torch.manual_seed(VARIANTS.index(request.param))
    net = make_value_network(request.param, UAVExplorationEnv.observation_dim(**SMALL),
                             **TINY_NET).eval()
    path = tmp_path_factory.mktemp("onnx") / f"{request.param}.onnx"
    info = export_onnx(net, path, n_agents_example=SMALL["uavs"])
    assert info["bytes"] == path.stat().st_size > 0
    return request.param, net, _session(path)


def test_graph_interface(exported):
    variant, _, session = exported
    recurrent = variant == "ergn_lstm"
    inputs = {i.name: (i.type, i.shape) for i in session.get_inputs()}
    outputs = {o.name: (o.type, o.shape) for o in session.get_outputs()}
    n, obs_dim = "n_agents", UAVExplorationEnv.observation_dim(**SMALL)
    expected_in = {"observation": ("tensor(float)", [n, obs_dim]),
                   "adjacency": ("tensor(bool)", [n, n]), "status": ("tensor(bool)", [n])}
    expected_out = {"action": ("tensor(int64)", [n]), "action_value": ("tensor(float)", [n, 5])}
    if recurrent:
        for name in ("h", "c"):
            expected_in[name] = ("tensor(float)", [n, 2, 8])
            expected_out[f"{name}_next"] = ("tensor(float)", [n, 2, 8])
    assert inputs == expected_in
    assert outputs == expected_out


def _episode(net, uavs: int) -> dict:
    """A greedy torch episode of ``net`` on ``SMALL`` with ``uavs`` UAVs (faults included)."""
    scenario = {**SMALL, "uavs": uavs}
    spec = UAVExplorationEnv(**scenario, batch_size=[1]).full_action_spec_unbatched
    policy = make_qvalue_actor(net, spec).eval()
    env = make_env(scenario, 1, seed=3, primers=tuple(value_net_primers(net, uavs)))
    episode = record_episode(policy, env)
    assert episode["action"].shape == (SMALL["max_steps"], uavs)
    assert not episode["status"].all(), "the episode should have faulty UAVs"
    return episode


@pytest.mark.parametrize("uavs", [SMALL["uavs"], 7])
def test_onnxruntime_picks_the_torch_action(exported, uavs):
    """A recorded greedy episode, replayed through onnxruntime with its own recurrent state:
    the same action at every step, at the traced N and at another N."""
    _, net, session = exported
    episode = _episode(net, uavs)
    actions, values = onnx_actions(session, episode["observation"], episode["adjacency"],
                                   episode["status"])
    np.testing.assert_array_equal(actions, episode["action"])
    np.testing.assert_allclose(values, episode["action_value"], atol=1e-5, rtol=1e-5)


def _needs(variant: str, adjacency: np.ndarray, status: np.ndarray) -> np.ndarray:
    """``[N, N]`` bool: row i = the UAVs whose inputs UAV i's action depends on (one layer)."""
    adj, st = torch.from_numpy(adjacency), torch.from_numpy(status)
    if variant == "dqn":
        return np.eye(len(status), dtype=bool)
    return (plain_mask(adj) if variant == "dgn" else rescue_mask(adj, st)).numpy()


def test_each_uav_needs_only_its_mask_row(exported):
    """Decentralised use (docs/deployment.md): UAV i runs the graph on itself plus the UAVs of its
    mask row (DQN: none, DGN: its neighbours, ERGN: its whole rescue group), itself first, with
    its own recurrent state, and gets the whole swarm's action and Q-values for itself."""
    variant, net, session = exported
    episode = _episode(net, 7)
    state = {}
    for t in range(episode["action"].shape[0]):
        full = {k: episode[k][t] for k in ("observation", "adjacency", "status")}
        if variant == "ergn_lstm" and not state:
            state = {k: np.zeros((7, 2, 8), np.float32) for k in ("h", "c")}
        out = session.run(None, {**full, **state})
        needs = _needs(variant, full["adjacency"], full["status"])
        for i in range(7):
            rows = [i] + [j for j in np.flatnonzero(needs[i]) if j != i]
            local = {k: v[rows] if k != "adjacency" else v[np.ix_(rows, rows)]
                     for k, v in full.items()}
            for k, v in state.items():  # its own state; the others' rows do not matter
                local[k] = np.zeros_like(v[rows])
                local[k][0] = v[i]
            mine = session.run(None, local)
            assert mine[0][0] == out[0][i], (t, i)
            np.testing.assert_allclose(mine[1][0], out[1][i], atol=1e-5, rtol=1e-5)
        if state:
            state = {"h": out[2], "c": out[3]}


@pytest.mark.parametrize("variant", VARIANTS)
def test_committed_checkpoint_agrees(variant, tmp_path):
    """A committed checkpoint (paper scenario, N = 10), checked at N = 10 and N = 20."""
    path = str(CHECKPOINTS[variant])
    policy, env = load_checkpoint_policy(path)
    assert env.base_env.n_agents == 10
    out = tmp_path / f"{variant}.onnx"
    export_onnx(value_net_of(policy), out, n_agents_example=10)
    for uavs in (10, 20):
        policy, env = load_checkpoint_policy(path, seed=uavs, uavs=uavs)
        check = verify_onnx(out, policy, env, steps=80)
        assert check["steps"] == 80 and check["uavs"] == uavs
        assert check["agreement"] == 1.0, check
        assert check["max_abs_q_diff"] < 1e-3, check


def test_export_cli(tmp_path):
    out = tmp_path / "dqn.onnx"
    proc = run_cli("ergn_rl.export", [f"checkpoint={CHECKPOINTS['dqn']}", f"out={out}",
                                      "verify_uavs=6"], timeout=240)
    assert out.is_file()
    assert "100.00% of the actions agree" in proc.stdout
    assert "at N = 6" in proc.stdout


def test_export_cli_needs_checkpoint_and_out():
    from hydra import compose, initialize_config_dir

    from ergn_rl.config.compose import conf_dir
    from ergn_rl.export import export_checkpoint

    with initialize_config_dir(str(conf_dir()), version_base="1.3"):
        cfg = compose("export", overrides=[f"checkpoint={CHECKPOINTS['dqn']}"])
    with pytest.raises(ValueError, match="out is required"):
        export_checkpoint(cfg)


def _script(name: str):
    """Import ``scripts/NAME.py`` (which imports its sibling scripts)."""
    import importlib.util
    import sys

    sys.path.insert(0, str(ROOT / "scripts"))
    try:
        spec = importlib.util.spec_from_file_location(name, ROOT / f"scripts/{name}.py")
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
    finally:
        sys.path.remove(str(ROOT / "scripts"))
    return module


# a path 0-1-2-3-4 (4 cells apart, comm range 4) with 1 and 3 faulty, and a lone faulty UAV 5
PATH_POSITION = torch.tensor([[[0, 0], [4, 0], [8, 0], [12, 0], [16, 0], [29, 29]]])
PATH_STATUS = torch.tensor([[True, False, True, False, True, False]])


def test_rescue_group_hops_by_hand():
    """scripts/rescue_group_hops.py on the path: groups {0, 1, 2} and {2, 3, 4} merge through 2,
    the lone faulty UAV 5 is a group of its own: diameters 4 and 0."""
    hops = _script("rescue_group_hops")
    position, status = PATH_POSITION, PATH_STATUS
    adjacency = hops.adjacency_from(position, comm_d2=16)
    stats = hops.group_hops(adjacency, status)
    assert sorted(stats["diameter"].tolist()) == [0, 4]
    assert sorted(stats["size"].tolist()) == [1, 5]
    assert sorted(stats["faulty"].tolist()) == [1, 2]
    assert sorted(stats["eccentricity"].tolist()) == [0, 2, 3, 3, 4, 4]
    assert torch.equal(stats["eccentricity_inside"].sort().values,
                       stats["eccentricity"].sort().values)


def test_mask_difference_by_hand():
    """scripts/mask_difference.py on the path: the merged group {0..4} gives each of its rows
    the whole group (rows 0 and 4 gain 3 links, rows 1-3 gain 2, none lose one); UAV 5's row is
    itself in both masks."""
    diff = _script("mask_difference")
    adjacency = _script("rescue_group_hops").adjacency_from(PATH_POSITION, comm_d2=16)
    s = diff.mask_difference(adjacency, PATH_STATUS)
    assert s["rows"] == pytest.approx(5 / 6) and s["steps"] == 1.0
    assert s["rows_healthy"] == 1.0 and s["rows_faulty"] == pytest.approx(2 / 3)
    assert s["added"] == pytest.approx(12 / 5) and s["dropped"] == 0.0
    assert s["links"] == pytest.approx(14 / 6) and s["links_ergn"] == pytest.approx(26 / 6)
