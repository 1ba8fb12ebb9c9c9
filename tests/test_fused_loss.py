"""``FusedDQNLoss`` against torchrl's ``DQNLoss`` on replayed transitions built as the loop
builds them (collector-style rollout, ``make_postproc``, ``transition_keys``, n-step returns):
the same loss, gradients and priorities, bit for bit, for every variant; the recurrent
variant's ``"stored"`` next state; the fallbacks; checkpoints and the target updater."""

from __future__ import annotations

import functools

import pytest
import torch
from tensordict.nn import TensorDictModuleBase
from torchrl.data import Categorical
from torchrl.objectives import DQNLoss, SoftUpdate

from ergn_rl.envs import make_env, scenario_fields
from ergn_rl.envs.keys import (
    ACTION_VALUE,
    AGENT_TERMINATED,
    RECURRENT_STATE_C,
    RECURRENT_STATE_H,
)
from ergn_rl.modules import AgentLSTM
from ergn_rl.policies import make_qvalue_actor, make_value_net_from_cfg, value_net_primers
from ergn_rl.training import builders as B
from ergn_rl.training.fused_loss import ForeachSoftUpdate, FusedDQNLoss, dqn_loss_like
from ergn_rl.training.n_step import n_step_returns
from ergn_rl.training.replay import transition_keys, use_sequence_training
from tests.conftest import compose

pytestmark = pytest.mark.filterwarnings("ignore:No target network updater")

WORLDS, STEPS, SAMPLE = 4, 24, 48
VARIANTS = [["algo=dqn"], ["algo=dgn"], ["algo=ergn"], ["algo=ergn_lstm"],
            ["algo=ergn_lstm", "algo.lstm_position=before_gat"]]


@functools.cache
def _rollout(overrides: tuple):
    """``(cfg, actor, batch [WORLDS, STEPS])``: a seeded rollout of the configured policy on
    10-step episodes, post-processed as the collector does (per-agent flags, TD reward)."""
    from tests.conftest import TINY

    cfg = compose([*TINY, *overrides, "env.max_steps=10"])
    torch.manual_seed(0)
    probe = make_env(scenario_fields(cfg.env), 1)
    net = make_value_net_from_cfg(cfg.algo, probe.base_env.obs_dim, "cpu")
    primers = tuple(value_net_primers(net, probe.base_env.n_agents))
    env = make_env(scenario_fields(cfg.env), WORLDS, "cpu", 0, primers)
    actor = make_qvalue_actor(net, env.full_action_spec_unbatched)
    with torch.no_grad():
        rollout = env.rollout(STEPS, actor, break_when_any_done=False)
    return cfg, actor, B.make_postproc(cfg.reward, cfg.env)(rollout)


def _sample(overrides: tuple, n_step: int):
    """``(cfg, actor, sample [SAMPLE])``: replayed transitions with ``n_step``-step returns,
    a few UAVs terminated (out of energy) besides the episode ends, noise in the stored LSTM
    state of the first steps (the loss must zero it there), drawn at random."""
    cfg, actor, batch = _rollout(overrides)
    net = actor.module[0]
    transitions = n_step_returns(batch.select(*transition_keys(net, keep_next_state=True)), n_step,
                                 float(cfg.td.gamma)).reshape(-1)
    terminated = transitions.get(("next", *AGENT_TERMINATED)).clone()
    terminated[::7, 0] = True
    transitions.set(("next", *AGENT_TERMINATED), terminated)
    if RECURRENT_STATE_H in transitions.keys(True):  # resets must zero the stored state
        starts = transitions.get("is_init").squeeze(-1)
        noise = torch.Generator().manual_seed(3)
        for key in (RECURRENT_STATE_H, RECURRENT_STATE_C):
            state = transitions.get(key).clone()
            state[starts] = torch.randn(state[starts].shape, generator=noise)
            transitions.set(key, state)
    rows = torch.randperm(transitions.shape[0], generator=torch.Generator().manual_seed(1))
    sample = transitions[rows[:SAMPLE]].clone()
    assert sample.get(("next", "agents", "done")).any() and terminated.any()
    return cfg, actor, sample


def _losses(overrides: tuple, n_step: int, double: bool, loss: str = "l2", **fused_kwargs):
    """``(cfg, actor, sample, torchrl's DQNLoss, FusedDQNLoss)``, both configured as the loop's
    ``make_loss``; the target network is moved off the online one so that the double-DQN
    choice matters."""
    cfg, actor, sample = _sample(overrides, n_step)
    wired, _ = B.make_loss(actor, _td(n_step, double, loss))
    reference = dqn_loss_like(wired)
    assert type(reference) is DQNLoss
    generator = torch.Generator().manual_seed(2)
    with torch.no_grad():
        for p in reference.target_value_network_params.values(True, True):
            p.add_(0.1 * torch.randn(p.shape, generator=generator))
    return cfg, actor, sample, reference, FusedDQNLoss.from_dqn(reference, **fused_kwargs)


def _td(n_step: int, double: bool, loss: str = "l2"):
    """The ``td`` config node (``make_loss``'s input) with these fields."""
    return compose(["recipe=base", f"td.n_step={n_step}", f"td.double_dqn={str(double).lower()}",
                    f"td.loss={loss}"]).td


def _run(loss, sample, params):
    """``(loss value, gradients of params, written priority)`` of one forward + backward."""
    for p in params:
        p.grad = None
    sample = sample.clone()
    value = loss(sample)["loss"]
    value.backward()
    return value.detach(), [p.grad.clone() for p in params], sample.get("td_error")


def _assert_same(a, b):
    assert torch.equal(a[0], b[0]), (a[0], b[0])
    for ga, gb in zip(a[1], b[1]):
        assert torch.equal(ga, gb), (ga - gb).abs().max()
    assert torch.equal(a[2], b[2])


@pytest.mark.parametrize("overrides", VARIANTS, ids=lambda o: "-".join(o))
@pytest.mark.parametrize("double", [True, False], ids=["double", "single"])
@pytest.mark.parametrize("n_step", [1, 3])
def test_same_loss_gradients_and_priority_as_dqn_loss(overrides, double, n_step):
    _, actor, sample, reference, fused = _losses(tuple(overrides), n_step, double)
    assert fused.fused and fused.double_dqn == double
    params = list(actor.parameters())
    _assert_same(_run(reference, sample, params), _run(fused, sample, params))


@pytest.mark.parametrize("loss", ["smooth_l1", "l1"])
def test_other_loss_functions_match_too(loss):
    _, actor, sample, reference, fused = _losses(("algo=ergn_lstm",), 3, True, loss)
    params = list(actor.parameters())
    _assert_same(_run(reference, sample, params), _run(fused, sample, params))


@pytest.mark.parametrize("overrides", VARIANTS, ids=lambda o: "-".join(o))
@pytest.mark.parametrize("mode", ["recomputed", "stored"])
def test_fast_kernels_agree_to_rounding(overrides, mode):
    """``exact=False`` (``torch.lstm_cell``, explicit attention softmax): float32 rounding."""
    _, actor, sample, _, exact = _losses(tuple(overrides), 3, True, next_recurrent_state=mode)
    _, _, _, _, fast = _losses(tuple(overrides), 3, True, next_recurrent_state=mode,
                               exact=False)
    params = list(actor.parameters())
    a, b = _run(exact, sample, params), _run(fast, sample, params)
    for x, y in zip(a, b):
        torch.testing.assert_close(y, x)


def test_make_loss_wires_the_fused_loss_with_dqn_loss_numbers():
    cfg, actor, sample = _sample(("algo=ergn_lstm",), 3)
    wired, _ = B.make_loss(actor, cfg.td)
    assert isinstance(wired, FusedDQNLoss) and wired.fused
    reference = dqn_loss_like(wired)
    params = list(actor.parameters())
    _assert_same(_run(reference, sample, params), _run(wired, sample, params))


def test_double_dqn_and_n_step_change_the_target():
    """The cases above are not vacuous: each switch moves the loss."""
    values = {}
    for double in (True, False):
        for n_step in (1, 3):
            _, actor, sample, _, fused = _losses(("algo=ergn",), n_step, double)
            values[double, n_step] = fused(sample.clone())["loss"].item()
    assert len(set(values.values())) == 4


class _KeepStoredNext(TensorDictModuleBase):
    """The value network writing only its action values back: ``DQNLoss`` over it reads the
    stored next recurrent state, the reference of ``next_recurrent_state="stored"``."""

    def __init__(self, net):
        super().__init__()
        self.net = net
        self.in_keys, self.out_keys = net.in_keys, [ACTION_VALUE]

    def forward(self, tensordict):
        return tensordict.set(ACTION_VALUE, self.net(tensordict.clone(False)).get(ACTION_VALUE))


@pytest.mark.parametrize("double", [True, False], ids=["double", "single"])
@pytest.mark.parametrize("n_step", [1, 3])
def test_stored_next_state_is_dqn_loss_on_the_stored_state(double, n_step):
    cfg, actor, sample, reference, fused = _losses(("algo=ergn_lstm",), n_step, double,
                                                   next_recurrent_state="stored")
    net = actor.module[0]
    stored = make_qvalue_actor(_KeepStoredNext(net), Categorical(5, shape=(cfg.env.uavs,)))
    expected = dqn_loss_like(B.make_loss(stored, _td(n_step, double))[0])
    expected.target_value_network_params.update_(
        dict(zip(expected.target_value_network_params.keys(True, True),
                 reference.target_value_network_params.values(True, True))))
    params = list(net.parameters())
    _assert_same(_run(expected, sample, params), _run(fused, sample, params))


def test_dqn_loss_recomputes_the_next_state_and_differentiates_the_target():
    """What ``"recomputed"`` reproduces: ``DQNLoss`` ignores the stored next LSTM state (it
    uses ``LSTM(h_t, x_t)`` with the online weights) and its TD target carries a gradient;
    ``"stored"`` reads the stored state and its target carries none."""
    _, actor, sample, reference, stored = _losses(("algo=ergn_lstm",), 3, True,
                                                  next_recurrent_state="stored")
    noisy = sample.clone()
    key = ("next", *RECURRENT_STATE_H)
    noisy.set(key, noisy.get(key) + 1.0)
    assert reference(noisy.clone())["loss"] == reference(sample.clone())["loss"]
    assert stored(noisy.clone())["loss"] != stored(sample.clone())["loss"]
    params = list(actor.parameters())
    grads = _run(reference, sample, params)[1], _run(stored, sample, params)[1]
    assert any(not torch.allclose(a, b) for a, b in zip(*grads))


def test_sequence_batches_and_sequence_mode_fall_back_to_dqn_loss():
    _, actor, sample, reference, fused = _losses(("algo=ergn",), 1, True)
    runs = sample.reshape(-1, 4)  # [runs, T]: what sequence training hands the loss
    params = list(actor.parameters())
    _assert_same(_run(reference, runs, params), _run(fused, runs, params))
    _, actor, sample, reference, _ = _losses(("algo=ergn_lstm",), 1, True)
    params = list(actor.parameters())
    built_before = FusedDQNLoss.from_dqn(reference)
    use_sequence_training(actor.module[0])  # the LSTM reads [runs, T] as sequences
    try:
        assert not FusedDQNLoss.from_dqn(reference).fused
        flat = sample.clone()  # even a flat batch: the loss built before the switch falls back
        _assert_same(_run(reference, flat, params), _run(built_before, flat, params))
    finally:
        for m in actor.modules():
            if isinstance(m, AgentLSTM):
                m.step_mode = True  # the cached rollout's network, as it was


def test_checkpoints_and_soft_update_carry_over():
    """Same state_dict keys as ``DQNLoss`` (checkpoints load either way), and a training step
    with Adam and ``SoftUpdate`` moves the online and the target network."""
    _, actor, sample, reference, fused = _losses(("algo=ergn_lstm",), 3, True)
    assert fused.state_dict().keys() == reference.state_dict().keys()
    fused.load_state_dict(reference.state_dict())
    updater = SoftUpdate(fused, tau=0.5)
    optimizer = torch.optim.Adam(fused.parameters(), lr=1e-2)
    target = [p.clone() for p in fused.target_value_network_params.values(True, True)]
    online = [p.clone() for p in actor.parameters()]
    fused(sample.clone())["loss"].backward()
    optimizer.step()
    updater.step()
    assert all(not torch.equal(a, p) for a, p in zip(online, actor.parameters()))
    moved = fused.target_value_network_params.values(True, True)
    assert all(not torch.equal(a, p) for a, p in zip(target, moved))


def test_bad_next_state_mode_is_refused():
    _, actor, _ = _rollout(("algo=dqn",))
    with pytest.raises(ValueError, match="next_recurrent_state"):
        FusedDQNLoss(actor, action_space="categorical", next_recurrent_state="fresh")


def test_docstring_examples_run():
    import doctest

    from ergn_rl.training import fused_loss

    assert doctest.testmod(fused_loss).failed == 0


def test_foreach_soft_update_is_soft_update():
    _, actor, sample, reference, fused = _losses(("algo=ergn_lstm",), 3, True)
    slow, fast = SoftUpdate(reference, tau=0.3), ForeachSoftUpdate(fused, tau=0.3)
    with torch.no_grad():
        for p in actor.parameters():
            p.add_(torch.randn_like(p))
    for _ in range(2):
        slow.step()
        fast.step()
    pairs = zip(reference.target_value_network_params.values(True, True),
                fused.target_value_network_params.values(True, True))
    assert all(torch.equal(a, b) for a, b in pairs)
