"""The variant factory: keys, shapes, equivariance, masking, LSTM state handling and DQNLoss."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict
from torchrl.data import Categorical, Composite, OneHot, Unbounded
from torchrl.envs import Compose, EnvBase, InitTracker, TransformedEnv, step_mdp
from torchrl.modules import set_recurrent_mode
from torchrl.modules.utils import get_primers_from_module
from torchrl.objectives import DQNLoss, HardUpdate

from ergn_rl.modules import rescue_mask
from ergn_rl.policies import (
    DQN_LOSS_KEYS,
    VARIANTS,
    make_qvalue_actor,
    make_value_network,
    value_net_primers,
)

OBS = 7
SMALL = {"hidden": 16, "q_hidden": (16,), "lstm_hidden": 8}
CONFIGS = [
    ("dqn", {}),
    ("dgn", {}),
    ("ergn", {}),
    ("ergn_lstm", {}),
    ("ergn_lstm", {"lstm_position": "before_gat"}),
]
IDS = ["dqn", "dgn", "ergn", "ergn_lstm", "ergn_lstm_before"]


@pytest.fixture(autouse=True)
def _seed():
    torch.manual_seed(0)


def build(variant, kw=None, **extra):
    return make_value_network(variant, OBS, **{**SMALL, **(kw or {}), **extra})


def action_spec(n):
    return Composite(agents=Composite(action=Categorical(5, shape=(n,)), shape=(n,)))


def make_td(batch, n, *, states=True, lstm_hidden=8, layers=1, is_init=False):
    adj = torch.rand(*batch, n, n) < 0.35
    adj = (adj | adj.transpose(-1, -2)) & ~torch.eye(n, dtype=torch.bool)
    agents = {
        "observation": torch.randn(*batch, n, OBS),
        "adjacency": adj,
        "status": torch.rand(*batch, n) < 0.6,
    }
    if states:
        agents["recurrent_state_h"] = torch.randn(*batch, n, layers, lstm_hidden)
        agents["recurrent_state_c"] = torch.randn(*batch, n, layers, lstm_hidden)
    return TensorDict(
        {
            "agents": TensorDict(agents, batch_size=(*batch, n)),
            "is_init": torch.full((*batch, 1), is_init, dtype=torch.bool),
        },
        batch_size=batch,
    )


def transition_batch(batch, n):
    """A hand-made replay sample with agent-level reward/done/terminated, as the loss wants."""
    td = make_td(batch, n)
    td["agents", "action"] = torch.randint(5, (*batch, n))
    nxt = make_td(batch, n)
    nxt["agents", "reward"] = torch.randn(*batch, n, 1)
    nxt["agents", "done"] = torch.rand(*batch, n, 1) < 0.2
    nxt["agents", "terminated"] = nxt["agents", "done"].clone()
    td["next"] = nxt
    return td


def q_values(net, td):
    return net(td.clone())["agents", "action_value"]


# --------------------------------------------------------------------------- factory API


def test_variants_and_keys():
    assert VARIANTS == ("dqn", "dgn", "ergn", "ergn_lstm")
    obs, adj, status = ("agents", "observation"), ("agents", "adjacency"), ("agents", "status")
    h, c = ("agents", "recurrent_state_h"), ("agents", "recurrent_state_c")
    expected_in = {
        "dqn": {obs},
        "dgn": {obs, adj},
        "ergn": {obs, adj, status},
        "ergn_lstm": {obs, adj, status, h, c, "is_init"},
    }
    for variant in VARIANTS:
        net = build(variant)
        assert set(net.in_keys) == expected_in[variant], variant
        out = [("agents", "action_value")]
        if variant == "ergn_lstm":
            out += [("next", *h), ("next", *c)]
        assert net.out_keys == out
        # intermediate features are not written back
        td = net(make_td((2,), 3))
        assert ("agents", "embedding") not in td.keys(True)
        assert ("agents", "mask") not in td.keys(True)


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"variant": "ppo"}, "variant"),
        ({"obs_dim": 0}, "obs_dim"),
        ({"hidden": -1}, "hidden"),
        ({"hidden": True}, "hidden"),
        ({"gat_layers": 0}, "gat_layers"),
        ({"heads": 3}, "heads"),
        ({"heads": 0}, "heads"),
        ({"q_hidden": "128"}, "q_hidden"),
        ({"q_hidden": (16, 0)}, "q_hidden"),
        ({"lstm_hidden": 0}, "lstm_hidden"),
        ({"lstm_layers": 1.5}, "lstm_layers"),
        ({"lstm_position": "middle"}, "lstm_position"),
        ({"skip": "yes"}, "skip"),
        ({"n_agents": 0}, "n_agents"),
    ],
)
def test_bad_config_raises_value_error_naming_field(kwargs, field):
    args = {"variant": "ergn_lstm", "obs_dim": OBS, **kwargs}
    with pytest.raises(ValueError, match=field):
        make_value_network(args.pop("variant"), args.pop("obs_dim"), **args)


def test_actor_outputs_and_spec_forms():
    n = 4
    net = build("ergn")
    for spec in (
        action_spec(n),
        Categorical(5, shape=(n,)),
        OneHot(5, shape=(n, 5)),
    ):
        actor = make_qvalue_actor(net, spec)
        td = actor(make_td((3,), n, states=False))
        q = td["agents", "action_value"]
        action = td["agents", "action"]
        if isinstance(spec, OneHot):  # a one-hot spec gives one-hot actions
            assert action.shape == (3, n, 5)
            action = action.argmax(-1)
        assert action.dtype == torch.int64
        assert torch.equal(action, q.argmax(-1))
        assert torch.allclose(td["agents", "chosen_action_value"], q.max(-1, keepdim=True).values)
    with pytest.raises(ValueError, match="5 actions"):
        make_qvalue_actor(net, Categorical(4, shape=(n,)))
    with pytest.raises(ValueError, match="action_spec"):
        make_qvalue_actor(net, Unbounded(shape=(n,)))


# --------------------------------------------------------------------------- shapes, N, grads


@pytest.mark.parametrize("variant, kw", CONFIGS, ids=IDS)
@pytest.mark.parametrize("batch", [(), (3,), (2, 3)], ids=["unbatched", "B", "BT"])
def test_shapes_for_batch_dims(variant, kw, batch):
    n = 5
    actor = make_qvalue_actor(build(variant, kw), action_spec(n))
    td = actor(make_td(batch, n))
    assert td["agents", "action_value"].shape == (*batch, n, 5)
    assert td["agents", "action"].shape == (*batch, n)
    assert td["agents", "chosen_action_value"].shape == (*batch, n, 1)
    if variant == "ergn_lstm":
        assert td["next", "agents", "recurrent_state_h"].shape == (*batch, n, 1, 8)
        assert td["next", "agents"].batch_size == (*batch, n)


@pytest.mark.parametrize("variant, kw", CONFIGS, ids=IDS)
def test_any_number_of_uavs(variant, kw):
    net = build(variant, kw)
    for n in (4, 11, 1):
        assert q_values(net, make_td((2,), n)).shape == (2, n, 5)
    # a policy "trained" at N=4 acts at N=11 with an N=4 action spec (parameter sharing)
    actor = make_qvalue_actor(net, action_spec(4))
    assert actor(make_td((2,), 11))["agents", "action"].shape == (2, 11)


@pytest.mark.parametrize("variant, kw", CONFIGS, ids=IDS)
@pytest.mark.parametrize("skip", [True, False])
def test_gradients_reach_every_parameter(variant, kw, skip):
    net = build(variant, kw, gat_layers=2, skip=skip)
    q = q_values(net, make_td((4,), 6))
    (q * torch.randn_like(q)).sum().backward()
    for name, p in net.named_parameters():
        assert p.grad is not None and p.grad.abs().sum() > 0, name


# --------------------------------------------------------------------------- structure


@pytest.mark.parametrize("variant, kw", CONFIGS, ids=IDS)
def test_permutation_equivariance(variant, kw):
    n = 7
    net = build(variant, kw, gat_layers=2, heads=2)
    td = make_td((3,), n)
    perm = torch.randperm(n)
    permuted = td.clone()
    agents = permuted["agents"]
    for key in ("observation", "status", "recurrent_state_h", "recurrent_state_c"):
        agents[key] = td["agents", key][:, perm]
    agents["adjacency"] = td["agents", "adjacency"][:, perm][:, :, perm]
    q, q_perm = q_values(net, td), q_values(net, permuted)
    assert torch.allclose(q_perm, q[:, perm], atol=1e-5)


@pytest.mark.parametrize("variant, kw", CONFIGS, ids=IDS)
def test_uav_outside_mask_does_not_change_q(variant, kw):
    """With one attention layer, Q_i depends only on the observations of the UAVs in i's mask."""
    n = 8
    net = build(variant, kw, gat_layers=1)
    td = make_td((), n)
    adj = torch.zeros(n, n, dtype=torch.bool)
    for i in range(n - 1):  # a path 0-1-...-7, UAVs 1 and 6 faulty
        adj[i, i + 1] = adj[i + 1, i] = True
    status = torch.ones(n, dtype=torch.bool)
    status[[1, 6]] = False
    td["agents", "adjacency"], td["agents", "status"] = adj, status
    if variant == "dqn":
        mask = torch.eye(n, dtype=torch.bool)
    elif variant == "dgn":
        mask = adj | torch.eye(n, dtype=torch.bool)
    else:
        mask = rescue_mask(adj, status)
    assert (~mask).any()
    q = q_values(net, td)
    for i in range(n):
        for j in (~mask[i]).nonzero().flatten().tolist():
            other = td.clone()
            other["agents", "observation"][j] += 5 * torch.randn(OBS)
            assert torch.allclose(q_values(net, other)[i], q[i], atol=1e-5), (i, j)
    if variant != "dqn":  # a UAV inside the mask does matter
        i, j = (mask & ~torch.eye(n, dtype=torch.bool)).nonzero()[0].tolist()
        other = td.clone()
        other["agents", "observation"][j] += 5
        assert not torch.allclose(q_values(net, other)[i], q[i])


def test_ergn_and_dgn_differ_only_through_the_mask():
    n = 6
    dgn, ergn = build("dgn"), build("ergn")
    ergn.load_state_dict(dgn.state_dict())
    td = make_td((2,), n)
    td["agents", "status"] = torch.ones(2, n, dtype=torch.bool)  # no fault: same mask
    assert torch.allclose(q_values(dgn, td), q_values(ergn, td))
    td["agents", "status"][:, 0] = False
    td["agents", "adjacency"][:, 0, 1:3] = td["agents", "adjacency"][:, 1:3, 0] = True
    assert not torch.allclose(q_values(dgn, td), q_values(ergn, td))


# --------------------------------------------------------------------------- LSTM state


class TinySwarm(EnvBase):
    """A minimal batched multi-agent env with this package's keys (random dynamics)."""

    def __init__(self, n=4, batch=(2,)):
        super().__init__(batch_size=torch.Size(batch))
        b = self.batch_size
        self.n = n
        self.full_observation_spec = Composite(
            agents=Composite(
                observation=Unbounded((*b, n, OBS)),
                adjacency=Categorical(2, (*b, n, n), dtype=torch.bool),
                status=Categorical(2, (*b, n), dtype=torch.bool),
                shape=(*b, n),
            ),
            shape=b,
        )
        self.full_action_spec = Composite(
            agents=Composite(action=Categorical(5, (*b, n)), shape=(*b, n)), shape=b
        )
        self.full_reward_spec = Composite(
            agents=Composite(reward=Unbounded((*b, n, 1)), shape=(*b, n)), shape=b
        )

    def _obs(self):
        td = make_td(self.batch_size, self.n, states=False)
        return td.exclude("is_init")

    def _reset(self, tensordict=None):
        out = self._obs()
        out["done"] = torch.zeros(*self.batch_size, 1, dtype=torch.bool)
        out["terminated"] = out["done"].clone()
        return out

    def _step(self, tensordict):
        out = self._obs()
        action = tensordict["agents", "action"].float().unsqueeze(-1)
        out["agents", "reward"] = action - 2.0
        out["done"] = torch.zeros(*self.batch_size, 1, dtype=torch.bool)
        out["terminated"] = out["done"].clone()
        return out

    def _set_seed(self, seed):
        return seed


def lstm_rollout(n=4, steps=5, **kw):
    net = build("ergn_lstm", kw)
    actor = make_qvalue_actor(net, action_spec(n))
    primers = value_net_primers(net, n)
    env = TransformedEnv(TinySwarm(n), Compose(InitTracker(), *primers))
    with torch.no_grad():
        rollout = env.rollout(steps, actor, break_when_any_done=False)
    return net, actor, rollout


def agent_flags(rollout):
    n = rollout["agents"].shape[-1]
    for key in ("done", "terminated"):
        flag = rollout["next", key]
        rollout["next", "agents", key] = flag.unsqueeze(-2).expand(*flag.shape[:-1], n, 1)
    return rollout


@pytest.mark.parametrize("position", ["after_gat", "before_gat"])
def test_lstm_state_carried_by_env_and_reset_at_is_init(position):
    net, actor, rollout = lstm_rollout(lstm_position=position)
    h = rollout["agents", "recurrent_state_h"]  # [B, T, N, 1, H]
    h_next = rollout["next", "agents", "recurrent_state_h"]
    assert rollout["is_init"][:, 0].all() and not rollout["is_init"][:, 1:].any()
    assert (h[:, 0] == 0).all()  # the primer's zeros at reset
    assert torch.equal(h[:, 1:], h_next[:, :-1])  # step_mdp carries the policy's new state
    assert not torch.allclose(h_next[:, 1:], h_next[:, :-1])  # and it advances
    # is_init resets the state even when a stale one is stored
    td = rollout[:, 2].clone()
    fresh = td.clone().set("is_init", torch.ones_like(td["is_init"]))
    stale = fresh.clone()
    stale["agents", "recurrent_state_h"] = torch.randn_like(stale["agents", "recurrent_state_h"])
    stale["agents", "recurrent_state_c"] = torch.randn_like(stale["agents", "recurrent_state_c"])
    fresh["agents", "recurrent_state_h"].zero_()
    fresh["agents", "recurrent_state_c"].zero_()
    assert torch.allclose(q_values(net, stale), q_values(net, fresh))
    assert not torch.allclose(q_values(net, stale), q_values(net, td))


def test_loss_time_q_equals_acting_time_q():
    """Transition-level training from stored states (Algorithm 1) reproduces the acting values."""
    net, actor, rollout = lstm_rollout(steps=6)
    acting_q = rollout["agents", "action_value"]  # [B, T, N, 5]
    flat = rollout.reshape(-1)
    shuffle = torch.randperm(flat.shape[0])
    with set_recurrent_mode(True):  # as inside every TorchRL loss
        for sample, q in (
            (rollout, acting_q),
            (flat[shuffle], acting_q.reshape(-1, 4, 5)[shuffle]),
        ):
            assert torch.allclose(q_values(net, sample), q, atol=1e-6)
        # the target side: Q(next) from the stored next state equals the next acting-time Q
        next_q = q_values(net, step_mdp(rollout, keep_other=False))
    assert torch.allclose(next_q[:, :-1], acting_q[:, 1:], atol=1e-6)

    # and the DQN loss built from the same pieces is the hand-computed one
    loss = DQNLoss(actor, action_space="categorical", delay_value=False)
    loss.set_keys(**DQN_LOSS_KEYS)
    loss.make_value_estimator(gamma=0.9)
    data = agent_flags(flat[shuffle].clone())
    value = loss(data)["loss"]
    with torch.no_grad():
        q = q_values(net, data)
        q_next = q_values(net, step_mdp(data, keep_other=False))
    chosen = q.gather(-1, data["agents", "action"].unsqueeze(-1)).squeeze(-1)
    target = data["next", "agents", "reward"].squeeze(-1) + 0.9 * q_next.max(-1).values
    assert torch.allclose(value, (chosen - target).pow(2).mean(), atol=1e-5)


def test_primers():
    for variant in ("dqn", "dgn", "ergn"):
        assert value_net_primers(build(variant), 5) == []
    net = build("ergn_lstm", lstm_layers=2)
    (primer,) = value_net_primers(net, 5)
    assert primer.primers["agents", "recurrent_state_c"].shape == (5, 2, 8)
    # with n_agents given at build time TorchRL's own discovery works (collector auto-registration)
    found = get_primers_from_module(build("ergn_lstm", n_agents=5), warn=False)
    assert set(found.primers.keys(True, True)) == {
        ("agents", "recurrent_state_h"),
        ("agents", "recurrent_state_c"),
    }


# --------------------------------------------------------------------------- DQNLoss


@pytest.mark.parametrize("variant, kw", CONFIGS, ids=IDS)
@pytest.mark.parametrize("double_dqn", [False, True])
def test_dqn_loss_backward(variant, kw, double_dqn):
    n = 5
    actor = make_qvalue_actor(build(variant, kw), action_spec(n))
    loss = DQNLoss(actor, action_space="categorical", delay_value=True, double_dqn=double_dqn)
    loss.set_keys(**DQN_LOSS_KEYS)
    HardUpdate(loss, value_network_update_interval=10)
    out = loss(transition_batch((6,), n))
    assert out["loss"].shape == () and torch.isfinite(out["loss"])
    out["loss"].backward()
    for name, p in loss.named_parameters():
        if "target" not in name:
            assert p.grad is not None, name
    # the target copy is really separate (for ergn_lstm: a functional swap reaching the nn.LSTM)
    with torch.no_grad():
        for key, p in loss.target_value_network_params.items(True, True):
            if variant != "ergn_lstm" or "lstm" in str(key):
                p.add_(1.0)
    td = transition_batch((2,), n)
    with loss.target_value_network_params.to_module(loss.value_network):
        q_target = q_values(loss.value_network, td)
    with loss.value_network_params.to_module(loss.value_network):
        q_online = q_values(loss.value_network, td)
    assert not torch.allclose(q_target, q_online)
