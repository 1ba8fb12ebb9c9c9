"""``FusedDQNLoss``: torchrl's ``DQNLoss`` with one update's duplicated work taken out.

``DQNLoss.forward`` clones the sample, runs the whole ``QValueActor`` (every module reading and
writing a tensordict) once on the observation, then, for double DQN, ``step_mdp`` +
``clone`` + two more full passes on the next observation (online for the argmax, target for
the value), each under ``to_module`` parameter swaps. :class:`FusedDQNLoss` computes the same
numbers with:

- plain tensors: each module's inner ``nn.Module`` is called on the tensors its ``in_keys``
  name (the same ops TensorDictModule runs, so the results are bitwise the same), no
  ``clone``, ``step_mdp``, ``QValueModule`` or per-module tensordict reads and writes;
- the parameter-free stages (the rescue / plain attention mask) computed once, on the
  observation and the next observation concatenated along the batch, and shared by the three
  passes (``DQNLoss`` builds the next mask twice);
- the online pass on the next observation run under ``no_grad`` (only its argmax is used) and
  without a parameter swap (the module's parameters are the online ones); one swap for the
  target pass.

Everything else is ``DQNLoss``'s own: the constructor, ``set_keys``, the value estimator (its
``value_estimate``, so ``steps_to_next_obs`` n-step discounts apply), the priority written to
the sample, ``distance_loss`` and the reduction, the ``"loss"`` output, ``SoftUpdate`` /
``HardUpdate``. A sample the fused path does not cover (a batch with more than one dim, as in
sequence training; a module it does not know; another value estimator) goes to
``DQNLoss.forward`` unchanged.

Recurrent states (:class:`~ergn_rl.modules.AgentLSTM`, step mode)
------------------------------------------------------------------
The observation's pass reads the stored ``("agents", "recurrent_state_h" | "_c")`` as
``DQNLoss`` does (one LSTM step, zeroed where ``is_init``). For the next observation,
``DQNLoss`` does **not** read the stored ``("next", "agents", "recurrent_state_*")``: its
online pass overwrites them in its copy of the sample with the state it just computed,
``LSTM(h_t, x_t)`` with the current online weights and with its autograd graph, so
``step_mdp`` hands that state to both next passes. Two consequences: the TD target is
differentiable (the loss's gradient has a term through the target network back into the online
LSTM and everything before it), and with n-step transitions the next observation (step
``t + m``) meets the state after step ``t`` instead of the stored one after step ``t + m - 1``.
``next_recurrent_state`` picks:

=================  ==========================================================================
``"recomputed"``   ``DQNLoss``'s behaviour, bit for bit (default: wiring this class in changes
                   no number)
``"stored"``       the stored next state (paper Algorithm 1), no gradient through the target:
                   the semi-gradient TD update. Equals ``DQNLoss`` on a network that does not
                   write its next state back into the sample.
=================  ==========================================================================

Both modes are identical for networks without memory.

Also here: :func:`dqn_loss_like` (torchrl's ``DQNLoss`` configured as a given loss, e.g. as the
reference of a test or a benchmark) and :class:`ForeachSoftUpdate` (``SoftUpdate``'s numbers with
one ``torch._foreach_lerp_``). Timings: ``benchmarks/update.py`` and ``docs/benchmarks.md``.

Examples:
    >>> import torch
    >>> from tensordict import TensorDict
    >>> from torchrl.data import Categorical, Composite
    >>> from ergn_rl.policies.factory import make_qvalue_actor, make_value_network
    >>> net = make_value_network("ergn", obs_dim=8, hidden=16, q_hidden=(16,))
    >>> spec = Composite({"agents": Composite({"action": Categorical(5, shape=(3,))},
    ...                                       shape=(3,))})
    >>> loss = FusedDQNLoss(make_qvalue_actor(net, spec), double_dqn=True,
    ...                     action_space="categorical")
    >>> loss.set_keys(action=("agents", "action"), action_value=("agents", "action_value"),
    ...               value=("agents", "chosen_action_value"), reward=("agents", "reward"),
    ...               done=("agents", "done"), terminated=("agents", "terminated"))
    >>> def agents(**kw):
    ...     return TensorDict(kw, batch_size=[4, 3])
    >>> obs = dict(observation=torch.randn(4, 3, 8), adjacency=torch.eye(3, dtype=torch.bool)
    ...            .expand(4, 3, 3), status=torch.ones(4, 3, dtype=torch.bool))
    >>> flags = torch.zeros(4, 3, 1, dtype=torch.bool)
    >>> sample = TensorDict({
    ...     "agents": agents(action=torch.randint(5, (4, 3)), **obs),
    ...     "next": {"agents": agents(reward=torch.randn(4, 3, 1), done=flags,
    ...                               terminated=flags, **obs)}}, batch_size=[4])
    >>> loss(sample)["loss"].shape
    torch.Size([])

==============================================  ======================================
key (with the project's ``set_keys``)           role
==============================================  ======================================
the value network's ``in_keys``                 in: the observation pass
``("next", <in_key>)`` for each of them         in: the next passes (``"stored"`` mode
                                                reads the recurrent states here too)
``("agents", "action")`` int64 ``[B, N]``       in: the action taken
``("next", "agents", <reward>)`` ``[B, N, 1]``  in: reward (the n-step return)
``("next", "agents", "done" | "terminated")``   in: flags ``[B, N, 1]``; only
                                                ``terminated`` stops the bootstrap
``("agents", "steps_to_next_obs")``             in: ``[B, N, 1]`` when the estimator's key
                                                is set (n-step discount ``gamma ** m``)
``"td_error"`` ``[B, N, 1]``                    written into the sample (priority)
``"loss"``                                      out: scalar
==============================================  ======================================
"""

from __future__ import annotations

import math

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModule, TensorDictSequential, dispatch
from tensordict.utils import NestedKey, unravel_key
from torchrl.modules.tensordict_module.actors import QValueModule
from torchrl.objectives import DQNLoss, SoftUpdate
from torchrl.objectives.utils import distance_loss
from torchrl.objectives.value import TD0Estimator

from ergn_rl.modules import (
    AgentLSTM,
    GraphAttentionNet,
    RescueMaskBuilder,
    plain_mask,
    rescue_mask,
)
from ergn_rl.training.exploration import GUIDE_ACTION

__all__ = ["FusedDQNLoss", "ForeachSoftUpdate", "NEXT_STATE_MODES", "dqn_loss_like",
           "large_margin"]

NEXT_STATE_MODES = ("recomputed", "stored")

Env = dict  # nested key (tuple) -> tensor


def _key(key: NestedKey) -> tuple:
    key = unravel_key(key)
    return key if isinstance(key, tuple) else (key,)


def _has_params(module: torch.nn.Module) -> bool:
    return next(module.parameters(), None) is not None


class _Stage:
    """One module of the value network run on an :data:`Env` (a dict of tensors).

    ``in_keys`` / ``out_keys`` are tuples; ``static`` stages (no parameters, inputs read from the
    sample only) are computed once for the observation and the next observation together.
    """

    def __init__(self, module, in_keys, out_keys):
        self.module = module
        self.in_keys = [_key(k) for k in in_keys]
        self.out_keys = [_key(k) for k in out_keys]
        self.static = False

    def __call__(self, env: Env) -> None:
        raise NotImplementedError


class _ModuleStage(_Stage):
    """A ``TensorDictModule``: its inner module on the tensors of its ``in_keys``."""

    def __call__(self, env: Env) -> None:
        out = self.module.module(*(env[k] for k in self.in_keys))
        out = out if isinstance(out, tuple) else (out,)
        env.update(zip(self.out_keys, out))


class _MaskStage(_Stage):
    """:class:`~ergn_rl.modules.RescueMaskBuilder`: the attention mask from the graph."""

    def __call__(self, env: Env) -> None:
        adjacency = env[self.in_keys[0]]
        if self.module.mode == "rescue":
            mask = rescue_mask(adjacency, env[self.in_keys[1]])
        else:
            mask = plain_mask(adjacency)
        env[self.out_keys[0]] = mask


class _AttentionStage(_ModuleStage):
    """:class:`~ergn_rl.modules.GraphAttention` as an explicit masked softmax, taken over the
    keys with the batch innermost: at ``N = 10`` the CPU kernels of
    ``scaled_dot_product_attention`` and of a last-dim softmax cost more than the products
    themselves (``exact=False`` only: equal to rounding)."""

    def __call__(self, env: Env) -> None:
        net = self.module.module
        h, mask = (env[k] for k in self.in_keys)
        q, k, v = (net._split(f(h)) for f in (net.query, net.key, net.value))  # [*B, h, N, d]
        eye = torch.eye(mask.shape[-1], dtype=torch.bool, device=mask.device)
        scores = (q @ k.transpose(-1, -2)) / math.sqrt(net.head_dim)
        scores = scores.masked_fill(~(mask | eye).unsqueeze(-3), float("-inf"))
        keys_first = scores.movedim((-2, -1), (0, 1)).contiguous()  # [N, N, *B, h]
        weights = torch.softmax(keys_first, dim=1).movedim((0, 1), (-2, -1)).contiguous()
        mixed = (weights @ v).transpose(-3, -2).flatten(-2)
        env[self.out_keys[0]] = torch.relu(net.out(mixed))


class _LSTMStage(_Stage):
    """:class:`~ergn_rl.modules.AgentLSTM` in step mode, as ``LSTMModule`` runs it: the
    stored state zeroed where ``is_init``, one LSTM step over the ``B * N`` agents. ``exact``:
    through the ``nn.LSTM`` module (oneDNN on CPU, as at acting time); else ``torch.lstm_cell``
    per layer (equal to rounding, several times faster to differentiate on CPU)."""

    def __init__(self, module: AgentLSTM, exact: bool):
        super().__init__(module, module.in_keys, module.out_keys)
        lstm = module.lstm
        self.exact = exact or lstm.proj_size > 0 or lstm.dropout > 0 or lstm.bidirectional

    def __call__(self, env: Env) -> None:
        m = self.module
        x = env[self.in_keys[0]]
        batch, rows = x.shape[:-1], x.shape[:-1].numel()
        state = self._state(env, x, rows)
        step = self._module_step if self.exact else self._cell_step
        y, h1, c1 = step(x.reshape(rows, x.shape[-1]), *state)
        h1, c1 = (s.reshape(*batch, m.num_layers, m.hidden_size) for s in (h1, c1))
        y = y.reshape(*batch, y.shape[-1])
        if m.concat_cell:
            cell = c1[..., -1, :]
            y = torch.cat([y, torch.tanh(cell) if m.squash_cell else cell], dim=-1)
        env.update(zip(self.out_keys, (y, h1, c1)))

    def _state(self, env: Env, x: torch.Tensor, rows: int) -> tuple:
        """The incoming ``(h, c)``, ``[B*N, L, H]`` each, zero where an episode starts."""
        m = self.module
        h, c = env.get(self.in_keys[1]), env.get(self.in_keys[2])
        if h is None:
            h = c = x.new_zeros(rows, m.num_layers, m.hidden_size)
        is_init = env[self.in_keys[3]]
        if is_init.shape != (*x.shape[:-1], 1):  # root [B, 1] -> per agent [B, N, 1]
            is_init = is_init.unsqueeze(-2).expand(*x.shape[:-1], 1)
        reset = is_init.reshape(rows, 1, 1)
        flat = (s.reshape(rows, m.num_layers, m.hidden_size) for s in (h, c))
        return tuple(torch.where(reset, torch.zeros_like(s), s) for s in flat)

    def _module_step(self, x, h, c) -> tuple:
        """``nn.LSTM`` on a length-1 sequence (``LSTMModule``'s call)."""
        state = tuple(s.transpose(0, 1).contiguous() for s in (h, c))  # [L, B*N, H]
        y, (h1, c1) = self.module.lstm(x.unsqueeze(1), state)
        return y[:, 0], h1.transpose(0, 1), c1.transpose(0, 1)

    def _cell_step(self, x, h, c) -> tuple:
        """``torch.lstm_cell`` layer by layer, on the module's current weights."""
        lstm, hs, cs = self.module.lstm, [], []
        for layer in range(lstm.num_layers):
            weights = [getattr(lstm, f"{name}_l{layer}", None)
                       for name in ("weight_ih", "weight_hh", "bias_ih", "bias_hh")]
            x, c_out = torch.lstm_cell(x, (h[:, layer], c[:, layer]), *weights)
            hs.append(x)
            cs.append(c_out)
        return x, torch.stack(hs, 1), torch.stack(cs, 1)


def _leaves(module) -> list:
    """The modules of nested ``TensorDictSequential``s, in call order."""
    if isinstance(module, TensorDictSequential):
        return [leaf for child in module.module for leaf in _leaves(child)]
    return [module]


def _stage(module, exact: bool) -> _Stage | None:
    if isinstance(module, AgentLSTM):
        return _LSTMStage(module, exact) if module.step_mode else None
    if isinstance(module, RescueMaskBuilder):
        return _MaskStage(module, module.in_keys, module.out_keys)
    if type(module).forward is TensorDictModule.forward and module._kwargs is None \
            and module.method is None and not module.method_kwargs:
        fast = not exact and isinstance(module.module, GraphAttentionNet)
        return (_AttentionStage if fast else _ModuleStage)(module, module.in_keys,
                                                           module.out_keys)
    return None


def compile_stages(actor, exact: bool = True) -> tuple[list[_Stage], QValueModule] | None:
    """``(stages, q_module)`` for a ``QValueActor`` made of modules this file knows, or
    ``None`` (then :class:`FusedDQNLoss` uses ``DQNLoss.forward``).

    Example:
        >>> from torchrl.data import Categorical
        >>> from ergn_rl.policies.factory import make_qvalue_actor, make_value_network
        >>> actor = make_qvalue_actor(make_value_network("dgn", 8), Categorical(5, shape=(3,)))
        >>> stages, _ = compile_stages(actor)
        >>> [(type(s).__name__, s.static) for s in stages][:2]
        [('_ModuleStage', False), ('_MaskStage', True)]
    """
    leaves = _leaves(actor)
    q_module = leaves.pop()
    if not isinstance(q_module, QValueModule) or q_module.action_space != "categorical" \
            or q_module.action_mask_key is not None:
        return None
    stages = [_stage(m, exact) for m in leaves]
    if any(s is None for s in stages):
        return None
    produced: set = set()
    for s in stages:
        s.static = not _has_params(s.module) and not produced.intersection(s.in_keys)
        produced.update(s.out_keys)
    return stages, q_module


class FusedDQNLoss(DQNLoss):
    """``DQNLoss`` computing the same loss with less work per update (see the module docs).

    Args:
        value_network: a ``QValueActor`` over a network of :func:`make_value_network`.

    Keyword Args:
        next_recurrent_state: ``"recomputed"`` (``DQNLoss``'s numbers, default) or
            ``"stored"`` (read the stored next LSTM state; semi-gradient target).
        exact: ``True`` (default): the modules' own kernels, so the loss and its gradients are
            ``DQNLoss``'s bit for bit. ``False``: the LSTM step as ``torch.lstm_cell`` and the
            attention as an explicit masked softmax, equal to float32 rounding (about 1e-7
            relative) and faster on CPU.
        margin_coef: weight of a large-margin term toward a guide's actions (DQfD, Hester et
            al. 2018, eq. 2), added to the TD loss: the mean over transitions and agents of
            ``max_a [Q(s, a) + margin * (a != a_G)] - Q(s, a_G)``, ``a_G`` read at
            ``guide_action_key`` (int64 ``[B, N]``). ``0`` (default): the TD loss alone, and
            the key is not read. Needs the fused path (single transitions).
        margin: the margin ``l(a_G, a)`` for every action but the guide's.
        guide_action_key: where the sample holds the guide's action.
        **kwargs: ``DQNLoss``'s (``loss_function``, ``delay_value``, ``double_dqn``,
            ``action_space``, ``reduction``, ...).

    Attributes:
        fused: whether the network is one the fused path runs (else ``DQNLoss.forward``).

    Output keys: ``"loss"`` (what to minimise), and with ``margin_coef > 0`` also
    ``"loss_td"`` and ``"loss_margin"`` (its two terms, before the weight).

    Examples:
        >>> from torchrl.data import Categorical
        >>> from ergn_rl.policies.factory import make_qvalue_actor, make_value_network
        >>> net = make_value_network("ergn_lstm", 8)
        >>> actor = make_qvalue_actor(net, Categorical(5, shape=(3,)))
        >>> loss = FusedDQNLoss(actor, double_dqn=True, action_space="categorical",
        ...                     next_recurrent_state="stored")
        >>> loss.fused, loss.next_recurrent_state
        (True, 'stored')
    """

    def __init__(self, value_network, *, next_recurrent_state: str = "recomputed",
                 exact: bool = True, margin_coef: float = 0.0, margin: float = 0.8,
                 guide_action_key: NestedKey = GUIDE_ACTION, **kwargs):
        if next_recurrent_state not in NEXT_STATE_MODES:
            raise ValueError(f"next_recurrent_state must be one of {NEXT_STATE_MODES}, "
                             f"got {next_recurrent_state!r}")
        if margin_coef < 0 or margin < 0:
            raise ValueError(f"margin_coef and margin must be >= 0, got {margin_coef}, {margin}")
        super().__init__(value_network, **kwargs)
        self.next_recurrent_state = next_recurrent_state
        self.exact = exact
        self.margin_coef, self.margin = float(margin_coef), float(margin)
        self.guide_action_key = guide_action_key
        compiled = compile_stages(self.value_network, exact)
        online = {id(t) for t in self.value_network_params.values(True, True)}
        own = {id(t) for t in (*self.value_network.parameters(), *self.value_network.buffers())}
        if online != own:
            compiled = None  # the online passes use the module's own tensors: they must be these
        self._stages, self._q_module = compiled if compiled else (None, None)
        self._net_in_keys = [_key(k) for k in self.value_network.in_keys]

    @classmethod
    def from_dqn(cls, loss: DQNLoss, **kwargs) -> FusedDQNLoss:
        """A ``FusedDQNLoss`` configured as ``loss`` (see :func:`dqn_loss_like`). (Not
        ``from_dqn_loss``: torchrl wraps every public method whose name ends in ``loss`` as a
        forward.)

        Example:
            >>> from torchrl.data import Categorical
            >>> from ergn_rl.policies.factory import (DQN_LOSS_KEYS, make_qvalue_actor,
            ...                                       make_value_network)
            >>> actor = make_qvalue_actor(make_value_network("dqn", 8), Categorical(5, shape=(3,)))
            >>> old = DQNLoss(actor, double_dqn=True, action_space="categorical")
            >>> old.set_keys(**DQN_LOSS_KEYS)
            >>> old.make_value_estimator(gamma=0.9)
            >>> new = FusedDQNLoss.from_dqn(old)
            >>> new.value_estimator is old.value_estimator, new.double_dqn
            (True, True)
        """
        return dqn_loss_like(loss, cls, **kwargs)

    @property
    def fused(self) -> bool:
        return self._stages is not None

    def _use_fused(self, tensordict: TensorDictBase) -> bool:
        estimator = self.value_estimator
        step_mode = all(s.module.step_mode for s in self._stages or ()
                        if isinstance(s, _LSTMStage))  # use_sequence_training may come later
        return (self.fused and step_mode and self.action_space == "categorical"
                and self.delay_value and tensordict.batch_dims == 1
                and type(estimator) is TD0Estimator and not estimator.average_rewards)

    @dispatch
    def forward(self, tensordict: TensorDictBase) -> TensorDict:
        """The DQN loss of a sample ``[B]`` of transitions (keys: see the module docs); writes
        the priority ``"td_error"`` into ``tensordict`` as ``DQNLoss`` does."""
        if not self._use_fused(tensordict):
            if self.margin_coef:
                raise ValueError("margin_coef > 0 needs the fused path (single transitions of "
                                 "a network FusedDQNLoss knows)")
            return super().forward(tensordict)
        now = {k: tensordict.get(k) for k in self._net_in_keys}
        nxt = {k: tensordict.get(("next", *k)) for k in self._net_in_keys}
        self._share_static(now, nxt)
        online = self._run(now)
        if self.next_recurrent_state == "recomputed":  # what DQNLoss's step_mdp hands over
            nxt.update({k[1:]: v for k, v in online.items() if k[0] == "next"})
        next_value = self._next_value(nxt)
        action = tensordict.get(self.tensor_keys.action)
        pred_val = online[_key(self._q_module.action_value_key)]
        pred_val_index = pred_val.gather(-1, action.unsqueeze(-1)).squeeze(-1)
        target_value = self.value_estimator.value_estimate(
            tensordict, next_value=next_value).squeeze(-1)
        out = self._loss_from(tensordict, pred_val_index, target_value)
        if self.margin_coef:
            hinge = large_margin(pred_val, tensordict.get(self.guide_action_key), self.margin)
            out.update({"loss_td": out["loss"], "loss_margin": hinge.mean()})
            out.set("loss", out["loss_td"] + self.margin_coef * out["loss_margin"])
        return out

    def _share_static(self, now: Env, nxt: Env) -> None:
        """The parameter-free stages, once for both inputs (concatenated along the batch)."""
        for stage in self._stages:
            if stage.static:
                both = {k: torch.cat([now[k], nxt[k]]) for k in stage.in_keys}
                stage(both)
                for k in stage.out_keys:
                    now[k], nxt[k] = both[k].chunk(2)

    def _run(self, inputs: Env) -> Env:
        """Every non-static stage on ``inputs`` (a fresh dict) with the current parameters."""
        env = dict(inputs)
        for stage in self._stages:
            if not stage.static:
                stage(env)
        return env

    def _next_value(self, nxt: Env) -> torch.Tensor:
        """The bootstrap value ``[B, N, 1]``: the target network's value of the online argmax
        (double DQN) or of its own argmax, as ``DQNLoss`` and its TD(0) estimator take it."""
        key = _key(self._q_module.action_value_key)
        with torch.no_grad():
            online = self._run(nxt)[key] if self.double_dqn else None
        grad = any(v.requires_grad for v in nxt.values())  # "recomputed" LSTM state
        with torch.set_grad_enabled(grad), self.target_value_network_params.to_module(
                self.value_network, preserve_module_state=False):
            target = self._run(nxt)[key]
        choice = (online if self.double_dqn else target).argmax(-1)
        return target.gather(-1, choice.unsqueeze(-1))

    def _loss_from(self, tensordict: TensorDictBase, pred_val_index: torch.Tensor,
                   target_value: torch.Tensor) -> TensorDict:
        """``DQNLoss.forward``'s tail: priority into the sample, distance, weights, reduction."""
        with torch.no_grad():
            priority = (pred_val_index - target_value).pow(2).unsqueeze(-1)
        if tensordict.device is not None:
            priority = priority.to(tensordict.device)
        tensordict.set(self.tensor_keys.priority, priority, inplace=True)
        loss = distance_loss(pred_val_index, target_value, self.loss_function)
        weights = None
        if self.use_prioritized_weights in (True, "auto") \
                and self.tensor_keys.priority_weight in tensordict.keys():
            weights = tensordict.get(self.tensor_keys.priority_weight)
        return TensorDict(loss=self._reduce_loss(loss, tensordict=tensordict, weights=weights))


def large_margin(action_value: torch.Tensor, guide_action: torch.Tensor,
                 margin: float) -> torch.Tensor:
    """DQfD's supervised term per agent: ``max_a [Q(a) + margin * (a != a_G)] - Q(a_G)``.

    ``action_value`` ``[*B, N, A]``, ``guide_action`` int ``[*B, N]`` -> ``[*B, N]``, 0 where the
    guide's action already leads every other by ``margin``.

    Example:
        >>> q = torch.tensor([[1.0, 2.0, 0.0]])
        >>> large_margin(q, torch.tensor([0]), 0.8)  # max(1, 2.8, 0.8) - 1
        tensor([1.8000])
    """
    guide = guide_action.long().unsqueeze(-1)
    bumped = (action_value + margin).scatter(-1, guide, action_value.gather(-1, guide))
    return bumped.max(-1).values - action_value.gather(-1, guide).squeeze(-1)


def dqn_loss_like(loss: DQNLoss, cls: type = DQNLoss, **kwargs) -> DQNLoss:
    """A ``cls`` (torchrl's ``DQNLoss`` by default, or :class:`FusedDQNLoss`) configured as
    ``loss``: the same value network (shared), constructor settings, keys, value estimator
    (shared, with its ``steps_to_next_obs`` key) and a copy of its target parameters.
    ``kwargs`` go to ``cls`` (``next_recurrent_state``, ``exact``).

    Example:
        >>> from torchrl.data import Categorical
        >>> from ergn_rl.policies.factory import make_qvalue_actor, make_value_network
        >>> actor = make_qvalue_actor(make_value_network("dgn", 8), Categorical(5, shape=(3,)))
        >>> fused = FusedDQNLoss(actor, double_dqn=True, action_space="categorical")
        >>> type(dqn_loss_like(fused)).__name__  # torchrl's own, e.g. as a reference
        'DQNLoss'
    """
    new = cls(loss.value_network, loss_function=loss.loss_function,
              delay_value=loss.delay_value, double_dqn=loss.double_dqn,
              action_space=loss.action_space, reduction=loss.reduction,
              use_prioritized_weights=loss.use_prioritized_weights, **kwargs)
    new.set_keys(**vars(loss.tensor_keys))
    if loss._value_estimator is not None:
        new._value_estimator = loss.value_estimator  # (nn.Module.__setattr__ skips the setter)
    if loss.delay_value:
        new.target_value_network_params.update_(loss.target_value_network_params)
    return new


class ForeachSoftUpdate(SoftUpdate):
    """``SoftUpdate`` (Polyak averaging, ``target <- target + tau (online - target)``) whose
    ``step`` is one ``torch._foreach_lerp_`` over every target tensor instead of a tensordict
    ``lerp_`` per parameter group; same constructor, same numbers (bit for bit).

    Example:
        >>> from torchrl.data import Categorical
        >>> from ergn_rl.policies.factory import make_qvalue_actor, make_value_network
        >>> actor = make_qvalue_actor(make_value_network("dqn", 8), Categorical(5, shape=(3,)))
        >>> loss = FusedDQNLoss(actor, action_space="categorical")
        >>> updater = ForeachSoftUpdate(loss, tau=0.005)
        >>> updater.step()
    """

    def step(self) -> None:
        if not self.initialized:
            raise RuntimeError(f"{type(self).__name__} must be initialized (init_()) first")
        for name in self._target_names:  # materialises lazily built target parameters
            getattr(self.loss_module, name)
        sources, targets = [], []
        for key, source in self._sources.items(True, True):
            key = key if isinstance(key, tuple) else (key,)
            sources.append(source.data)
            targets.append(self._targets.get((f"target_{key[0]}", *key[1:])).data)
        torch._foreach_lerp_(targets, sources, 1 - self.eps)
