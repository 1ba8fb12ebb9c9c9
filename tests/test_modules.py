"""The building blocks of ergn_rl.modules, on hand-made tensordicts."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictSequential
from torch import nn
from torchrl.modules import set_recurrent_mode
from torchrl.modules.utils import get_primers_from_module

from ergn_rl.modules import (
    AgentLSTM,
    AgentMLP,
    Encoder,
    GraphAttention,
    GraphAttentionNet,
    QHead,
    RescueMaskBuilder,
)


@pytest.fixture(autouse=True)
def _seed():
    torch.manual_seed(0)


def agents_td(batch, n, **agents):
    return TensorDict({"agents": TensorDict(agents, batch_size=(*batch, n))}, batch_size=batch)


def random_mask(*shape, p=0.4):
    n = shape[-1]
    mask = torch.rand(*shape) < p
    return mask & ~torch.eye(n, dtype=torch.bool)


# --------------------------------------------------------------------------- encoder / head


@pytest.mark.parametrize("batch", [(), (3,), (2, 3)])
def test_encoder_shape_and_relu(batch):
    enc = Encoder(7, 16)
    td = enc(agents_td(batch, 4, observation=torch.randn(*batch, 4, 7)))
    h = td["agents", "embedding"]
    assert h.shape == (*batch, 4, 16)
    assert (h >= 0).all()
    lin = enc.module[0]
    assert torch.allclose(h, torch.relu(td["agents", "observation"] @ lin.weight.T + lin.bias))


def test_agent_mlp_and_q_head_concat():
    mlp = AgentMLP(8, 8, out_key=("agents", "mlp"))
    head = QHead(16, num_cells=(), in_keys=[("agents", "embedding"), ("agents", "mlp")])
    td = agents_td((2,), 3, embedding=torch.randn(2, 3, 8))
    out = head(mlp(td))["agents", "action_value"]
    assert out.shape == (2, 3, 5)
    lin = head.module.mlp[0]
    x = torch.cat([td["agents", "embedding"], td["agents", "mlp"]], -1)
    assert torch.allclose(out, x @ lin.weight.T + lin.bias)


# --------------------------------------------------------------------------- attention


@pytest.mark.parametrize("heads", [1, 4])
def test_attention_weights_are_zero_outside_mask(heads):
    net = GraphAttentionNet(8, 8, heads=heads)
    h = torch.randn(3, 6, 8)
    mask = random_mask(3, 6, 6)
    mask[0, 2] = False  # row 2 of world 0: only itself
    w = net.attention_weights(h, mask)
    assert w.shape == (3, heads, 6, 6)
    allowed = mask | torch.eye(6, dtype=torch.bool)
    assert (w[~allowed.unsqueeze(1).expand_as(w)] == 0).all()
    assert torch.allclose(w.sum(-1), torch.ones(3, heads, 6))
    assert torch.equal(w[0, :, 2], torch.eye(6)[2].expand(heads, 6))
    assert torch.isfinite(net(h, torch.zeros(3, 6, 6, dtype=torch.bool))).all()


def test_attention_ignores_uavs_outside_mask():
    net = GraphAttentionNet(8, 8, heads=2)
    h = torch.randn(6, 8)
    mask = random_mask(6, 6)
    out = net(h, mask)
    for i in range(6):
        for j in range(6):
            if i == j or mask[i, j]:
                continue
            h2 = h.clone()
            h2[j] += 10 * torch.randn(8)
            assert torch.allclose(net(h2, mask)[i], out[i], atol=1e-6)
    # and changing a neighbour does matter
    i, j = mask.nonzero()[0].tolist()
    h2 = h.clone()
    h2[j] += 10
    assert not torch.allclose(net(h2, mask)[i], out[i])


def test_attention_matches_eq_11_14_single_head():
    net = GraphAttentionNet(4, 4)
    h = torch.randn(5, 4)
    mask = random_mask(5, 5) | torch.eye(5, dtype=torch.bool)
    q, k, v = net.query(h), net.key(h), net.value(h)
    expected = torch.empty(5, 4)
    for i in range(5):
        idx = mask[i].nonzero().flatten()
        a = torch.softmax(q[i] @ k[idx].T / 2.0, -1)
        expected[i] = torch.relu(net.out(a @ v[idx]))
    assert torch.allclose(net(h, mask), expected, atol=1e-6)


def test_attention_module_keys_and_validation():
    gat = GraphAttention(8, 8)
    assert gat.in_keys == [("agents", "embedding"), ("agents", "mask")]
    assert gat.out_keys == [("agents", "embedding")]
    with pytest.raises(ValueError, match="heads"):
        GraphAttentionNet(8, 8, heads=3)
    assert GraphAttentionNet(8, 8, heads=3, head_dim=5).query.out_features == 15


# --------------------------------------------------------------------------- custom keys


def test_modules_with_custom_keys_in_foreign_tensordict():
    """Another TorchRL project with its own layout: group "drones", no "agents" anywhere."""
    n = 5
    policy = TensorDictSequential(
        Encoder(3, 16, in_key=("drones", "obs"), out_key=("drones", "z")),
        RescueMaskBuilder(
            adjacency_key=("drones", "links"),
            status_key=("drones", "alive"),
            out_key=("drones", "attn"),
        ),
        GraphAttention(16, 16, in_key=("drones", "z"), mask_key=("drones", "attn")),
        AgentLSTM(
            16,
            8,
            in_key=("drones", "z"),
            out_key=("drones", "mem"),
            recurrent_state_keys=(("drones", "hx"), ("drones", "cx")),
            is_init_key="first",
        ),
        QHead(8, num_actions=3, in_keys=[("drones", "mem")], out_key=("drones", "q")),
    )
    links = random_mask(2, n, n)
    td = TensorDict(
        {
            "drones": TensorDict(
                {
                    "obs": torch.randn(2, n, 3),
                    "links": links | links.transpose(-1, -2),
                    "alive": torch.tensor([[1, 0, 1, 1, 1], [1, 1, 1, 1, 1]], dtype=torch.bool),
                },
                batch_size=[2, n],
            ),
            "first": torch.ones(2, 1, dtype=torch.bool),
        },
        batch_size=[2],
    )
    out = policy(td)
    assert out["drones", "q"].shape == (2, n, 3)
    assert out["drones", "attn"].shape == (2, n, n)
    assert out["next", "drones", "hx"].shape == (2, n, 1, 8)
    assert out["next", "drones"].batch_size == (2, n)
    assert "agents" not in out.keys()
    primer = policy[3].make_tensordict_primer(n_agents=n)
    assert set(primer.primers.keys(True, True)) == {("drones", "hx"), ("drones", "cx")}


# --------------------------------------------------------------------------- LSTM


def lstm_td(batch, n, f=6, h=None, c=None, is_init=None):
    td = agents_td(batch, n, embedding=torch.randn(*batch, n, f))
    td["is_init"] = torch.zeros(*batch, 1, dtype=torch.bool) if is_init is None else is_init
    if h is not None:
        td["agents", "recurrent_state_h"] = h
        td["agents", "recurrent_state_c"] = c
    return td


def manual_step(lstm: nn.LSTM, x, h, c):
    """One nn.LSTM step on [M, F] inputs with [M, L, H] states."""
    y, (h1, c1) = lstm(
        x.unsqueeze(1), (h.transpose(0, 1).contiguous(), c.transpose(0, 1).contiguous())
    )
    return y.squeeze(1), h1.transpose(0, 1), c1.transpose(0, 1)


@pytest.mark.parametrize("layers", [1, 2])
def test_lstm_state_advances_across_steps(layers):
    mod = AgentLSTM(6, 8, layers)
    b, n, steps = 3, 4, 4
    td = lstm_td((b,), n, is_init=torch.ones(b, 1, dtype=torch.bool))
    h = torch.zeros(b * n, layers, 8)
    c = torch.zeros(b * n, layers, 8)
    for t in range(steps):
        out = mod(td.clone())
        y, h, c = manual_step(mod.lstm, td["agents", "embedding"].reshape(b * n, 6), h, c)
        assert torch.allclose(out["agents", "memory"].reshape(b * n, 8), y, atol=1e-6)
        h_next = out["next", "agents", "recurrent_state_h"]
        assert h_next.shape == (b, n, layers, 8)
        assert torch.allclose(h_next.reshape(b * n, layers, 8), h, atol=1e-6)
        if t:
            assert not torch.allclose(h_next, td["agents", "recurrent_state_h"])
        # next step: carry the state forward, as step_mdp does
        td = lstm_td((b,), n, h=h_next, c=out["next", "agents", "recurrent_state_c"])


def test_lstm_resets_where_is_init():
    mod = AgentLSTM(6, 8)
    b, n = 3, 4
    h, c = torch.randn(b, n, 1, 8), torch.randn(b, n, 1, 8)
    is_init = torch.tensor([[True], [False], [True]])
    td = lstm_td((b,), n, h=h, c=c, is_init=is_init)
    out = mod(td.clone())
    fresh = mod(
        lstm_td((b,), n, is_init=torch.ones(b, 1, dtype=torch.bool)).update(
            {("agents", "embedding"): td["agents", "embedding"]}
        )
    )
    carried = mod(td.clone().set("is_init", torch.zeros(b, 1, dtype=torch.bool)))
    for w in range(b):
        ref = fresh if is_init[w] else carried
        assert torch.allclose(out["agents", "memory"][w], ref["agents", "memory"][w])
        assert torch.allclose(
            out["next", "agents", "recurrent_state_h"][w],
            ref["next", "agents", "recurrent_state_h"][w],
        )
    assert not torch.allclose(fresh["agents", "memory"][1], carried["agents", "memory"][1])
    # a per-agent is_init [B, N, 1] is accepted too
    per_agent = is_init.unsqueeze(-2).expand(b, n, 1)
    out2 = mod(
        lstm_td((b,), n, h=h, c=c, is_init=per_agent).update(
            {("agents", "embedding"): td["agents", "embedding"]}
        )
    )
    assert torch.allclose(out2["agents", "memory"], out["agents", "memory"])


def test_lstm_missing_state_is_zero_and_missing_is_init_raises():
    mod = AgentLSTM(6, 8)
    td = lstm_td((2,), 3)
    zeros = torch.zeros(2, 3, 1, 8)
    a = mod(td.clone())
    b = mod(
        td.clone().update(
            {("agents", "recurrent_state_h"): zeros, ("agents", "recurrent_state_c"): zeros}
        )
    )
    assert torch.allclose(a["agents", "memory"], b["agents", "memory"])
    del td["is_init"]
    with pytest.raises(KeyError, match="InitTracker"):
        mod(td)


@pytest.mark.parametrize("batch", [(), (5,), (2, 3)])
def test_lstm_step_mode_forced_under_recurrent_mode(batch):
    """Loss modules run under set_recurrent_mode(True): each transition is still one step."""
    mod = AgentLSTM(6, 8, concat_cell=True)
    n = 4
    h, c = torch.randn(*batch, n, 1, 8), torch.randn(*batch, n, 1, 8)
    is_init = torch.rand(*batch, 1) < 0.5
    td = lstm_td(batch, n, h=h, c=c, is_init=is_init)
    ref = mod(td.clone())
    with set_recurrent_mode(True):
        out = mod(td.clone())
    assert out["agents", "memory"].shape == (*batch, n, 16)
    assert torch.allclose(out["agents", "memory"], ref["agents", "memory"])
    # every transition is independent: compare with a one-transition call
    flat = td.reshape(-1)
    for i in range(flat.shape[0]):
        single = mod(flat[i].clone())
        assert torch.allclose(
            single["agents", "memory"], out.reshape(-1)[i]["agents", "memory"], atol=1e-6
        )


def test_lstm_sequence_mode_matches_step_by_step():
    """step_mode=False + set_recurrent_mode(True) on [B, T, N] rollouts (SliceSampler training)."""
    mod = AgentLSTM(6, 8, step_mode=False)
    b, t, n = 2, 5, 3
    x = torch.randn(b, t, n, 6)
    is_init = torch.zeros(b, t, 1, dtype=torch.bool)
    is_init[:, 0] = True
    is_init[1, 3] = True  # an episode boundary inside world 1's slice
    h = c = None
    expected = []
    for step in range(t):
        td = lstm_td((b,), n, h=h, c=c, is_init=is_init[:, step])
        td["agents", "embedding"] = x[:, step]
        out = mod(td)
        expected.append(out["agents", "memory"])
        h, c = (
            out["next", "agents", "recurrent_state_h"],
            out["next", "agents", "recurrent_state_c"],
        )
    seq = TensorDict(
        {"agents": TensorDict({"embedding": x}, batch_size=[b, t, n]), "is_init": is_init},
        batch_size=[b, t],
    )
    with set_recurrent_mode(True):
        got = mod(seq)["agents", "memory"]
    assert torch.allclose(got, torch.stack(expected, 1), atol=1e-5)


def test_lstm_primer_and_discovery():
    mod = AgentLSTM(6, 8, 2)
    with pytest.raises(ValueError, match="n_agents"):
        mod.make_tensordict_primer()
    primer = mod.make_tensordict_primer(n_agents=7)
    spec = primer.primers
    assert spec["agents"].shape == (7,)
    assert spec["agents", "recurrent_state_h"].shape == (7, 2, 8)
    assert spec["agents", "recurrent_state_c"].shape == (7, 2, 8)
    assert primer.expand_specs
    # TorchRL's discovery finds exactly this primer, not one for the wrapped LSTMModule's keys
    seq = TensorDictSequential(AgentLSTM(6, 8, n_agents=7))
    found = get_primers_from_module(seq, warn=False)
    assert set(found.primers.keys(True, True)) == {
        ("agents", "recurrent_state_h"),
        ("agents", "recurrent_state_c"),
    }
    # parameters live in the registered nn.LSTM
    assert {k for k, _ in mod.named_parameters()} >= {"lstm.weight_ih_l0", "lstm.weight_hh_l1"}
    assert mod._lstm_module.lstm is mod.lstm


# --------------------------------------------------------------------------- docstring examples


@pytest.mark.parametrize(
    "name",
    ["encoder", "rescue_mask", "attention", "recurrent", "q_head"],
)
def test_docstring_examples(name):
    import doctest
    import importlib
    import sys

    importlib.import_module(f"ergn_rl.modules.{name}")
    module = sys.modules[f"ergn_rl.modules.{name}"]  # the package attribute may be a function
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS)
    assert result.failed == 0 and result.attempted > 0


def test_dueling_head_is_value_plus_mean_free_advantage():
    from ergn_rl.modules import QHeadNet

    torch.manual_seed(0)
    head = QHeadNet(6, 5, (8,), dueling=True)
    x = torch.randn(4, 3, 6)
    q = head(x)
    raw = head.mlp(x)  # [V, A_0..A_4]
    assert q.shape == (4, 3, 5)
    torch.testing.assert_close(q.mean(-1, keepdim=True), raw[..., :1])  # mean Q = V
    torch.testing.assert_close(q - q.mean(-1, keepdim=True),
                               raw[..., 1:] - raw[..., 1:].mean(-1, keepdim=True))


def test_lstm_squash_cell_writes_tanh_of_the_cell_state():
    torch.manual_seed(0)
    raw, squashed = AgentLSTM(6, 8, concat_cell=True), AgentLSTM(6, 8, concat_cell=True,
                                                                  squash_cell=True)
    squashed.load_state_dict(raw.state_dict())
    c = torch.full((2, 4, 1, 8), 30.0)  # a cell state grown over a long episode
    td = lstm_td((2,), 4, h=torch.zeros(2, 4, 1, 8), c=c, is_init=torch.zeros(2, 1, dtype=bool))
    a, b = raw(td.clone()), squashed(td.clone())
    c1 = a["next", "agents", "recurrent_state_c"][..., -1, :]
    assert c1.abs().max() > 20  # the raw feature leaves the range of H
    torch.testing.assert_close(a["agents", "memory"][..., :8], b["agents", "memory"][..., :8])
    torch.testing.assert_close(b["agents", "memory"][..., 8:], torch.tanh(c1))
