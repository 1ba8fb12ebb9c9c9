"""The four policy variants of the paper, built from :mod:`ergn_rl.modules`.

=============  ====================================================================================
variant        chain
=============  ====================================================================================
``dqn``        Encoder -> AgentMLP x gat_layers -> QHead (no communication)
``dgn``        Encoder -> RescueMaskBuilder("plain") -> GraphAttention x gat_layers -> QHead
``ergn``       Encoder -> RescueMaskBuilder("rescue") -> GraphAttention x gat_layers -> QHead
``ergn_lstm``  Encoder -> RescueMaskBuilder -> GraphAttention x gat_layers -> AgentLSTM -> QHead
               (``lstm_position="after_gat"``, default), or
               Encoder -> AgentLSTM -> RescueMaskBuilder -> GraphAttention x gat_layers -> QHead
               (``lstm_position="before_gat"``: the paper's Algorithm 1, GAT over concat(H, C))
=============  ====================================================================================

With ``skip=True`` (default) the Q head reads the concatenation of every stage's output (the
encoder embedding, each attention / MLP layer, the LSTM memory), as DGN does with its layers; with
``skip=False`` it reads the last stage only. The LSTM stage writes ``concat(H_t, tanh(C_t))``
(Figure 5's ``concat(H_t, C_t)`` with the unbounded cell state squashed; ``lstm_cell="raw"``
keeps it as is).

Every weight is shared by the UAVs, so a network built for one N runs with any other N.

The same chains are the *bodies* of the other training algorithms (``algo.body``, see
:data:`BODIES`): the per-UAV Q networks of ``qmix`` / ``vdn``, and the actor of ``mappo`` /
``ippo``, whose head writes the logits of a categorical policy (``out_key=LOGITS``).
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from tensordict.nn import TensorDictModuleBase, TensorDictSequential
from torchrl.data import Categorical, Composite, OneHot, TensorSpec
from torchrl.envs import TensorDictPrimer
from torchrl.modules import QValueActor

from ergn_rl.envs import keys
from ergn_rl.envs.keys import (
    ACTION,
    ACTION_VALUE,
    ADJACENCY,
    CHOSEN_ACTION_VALUE,
    IS_INIT,
    NUM_ACTIONS,
    OBSERVATION,
    RECURRENT_STATE_C,
    RECURRENT_STATE_H,
    STATUS,
)
from ergn_rl.modules import (
    AgentLSTM,
    AgentMLP,
    Encoder,
    GraphAttention,
    QHead,
    RescueMaskBuilder,
)

__all__ = [
    "BODIES",
    "DQN_LOSS_KEYS",
    "LOGITS",
    "POLICY_GRADIENT",
    "VALUE_DECOMPOSITION",
    "body_variant",
    "policy_label",
    "NUM_ACTIONS",
    "VARIANTS",
    "make_qvalue_actor",
    "make_value_network",
    "value_net_primers",
]

VARIANTS = ("dqn", "dgn", "ergn", "ergn_lstm")
#: ``algo.body`` of the algorithms that take one: ``mlp`` is the ``dqn`` variant's chain
BODIES = ("mlp", "dgn", "ergn", "ergn_lstm")
#: algorithms over a body: value decomposition (a mixer over per-UAV Q networks) ...
VALUE_DECOMPOSITION = ("qmix", "vdn")
#: ... and policy gradient (a categorical actor whose head writes logits)
POLICY_GRADIENT = ("mappo", "ippo")
LSTM_POSITIONS = ("after_gat", "before_gat")
LSTM_CELLS = ("tanh", "raw")
GROUP = keys.GROUP
MASK = (GROUP, "mask")
EMBEDDING = (GROUP, "embedding")
LOGITS = (GROUP, "logits")
MEMORY = (GROUP, "memory")

#: ``DQNLoss(actor, action_space="categorical").set_keys(**DQN_LOSS_KEYS)``: the loss reads the
#: per-agent action, values, reward and the done/terminated flags expanded to ``[*B, N, 1]``.
DQN_LOSS_KEYS = {
    "action": ACTION,
    "action_value": ACTION_VALUE,
    "value": CHOSEN_ACTION_VALUE,
    "reward": keys.REWARD,
    "done": keys.AGENT_DONE,
    "terminated": keys.AGENT_TERMINATED,
}


def _positive_int(name: str, value) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ValueError(f"{name} must be a positive int, got {value!r}")
    return value


def make_value_network(
    variant: str,
    obs_dim: int,
    *,
    hidden: int = 128,
    gat_layers: int = 1,
    heads: int = 1,
    q_hidden: Sequence[int] = (128,),
    lstm_hidden: int = 128,
    lstm_layers: int = 1,
    lstm_position: str = "after_gat",
    lstm_cell: str = "tanh",
    skip: bool = True,
    dueling: bool = False,
    n_agents: int | None = None,
    out_key: tuple[str, str] = ACTION_VALUE,
    device: torch.device | str | None = None,
) -> TensorDictSequential:
    """Build the value network of one variant.

    Args:
        variant: one of :data:`VARIANTS`.
        obs_dim: size of ``("agents", "observation")``'s last dim.
        hidden: encoder and attention width (128 in the paper).
        gat_layers: number of attention layers (``dqn``: number of per-agent dense layers).
        heads: attention heads; must divide ``hidden``.
        q_hidden: hidden widths of the Q-head MLP (may be empty).
        lstm_hidden, lstm_layers: LSTM size (``ergn_lstm`` only).
        lstm_position: ``"after_gat"`` (default) or ``"before_gat"`` (``ergn_lstm`` only).
        lstm_cell: how the memory feature carries the cell state: ``"tanh"`` (default,
            ``concat(H_t, tanh(C_t))``) or ``"raw"`` (``concat(H_t, C_t)``, Figure 5 literally).
        skip: Q head on the concatenation of every stage's output (see module docs).
        dueling: dueling Q head (state value plus mean-free advantages).
        n_agents: optional; only stored on the LSTM so that TorchRL's ``get_primers_from_module``
            (and the collector's primer check) can build the primer without being told N.
        out_key: where the head writes its 5 outputs (``ACTION_VALUE``; a PPO actor's
            ``LOGITS``).
        device: parameter device (``None``: torch's default).

    Returns:
        A ``TensorDictSequential`` reading ``("agents", "observation" | "adjacency" | "status")``
        (``dqn``: observation only; ``dgn``: no status) plus, for ``ergn_lstm``, ``"is_init"`` and
        ``("agents", "recurrent_state_h" | "recurrent_state_c")``; writing
        ``("agents", "action_value")`` ``[*B, N, 5]`` (and, for ``ergn_lstm``,
        ``("next", "agents", "recurrent_state_h" | "recurrent_state_c")``). Intermediate features
        are not written back to the caller's tensordict.

    Raises:
        ValueError: unknown variant or invalid value, naming the field.

    Examples:
        >>> net = make_value_network("ergn", obs_dim=32)
        >>> sorted(net.in_keys)
        [('agents', 'adjacency'), ('agents', 'observation'), ('agents', 'status')]
    """
    if variant not in VARIANTS:
        raise ValueError(f"variant must be one of {VARIANTS}, got {variant!r}")
    _positive_int("obs_dim", obs_dim)
    _positive_int("hidden", hidden)
    _positive_int("gat_layers", gat_layers)
    _positive_int("heads", heads)
    if hidden % heads:
        raise ValueError(f"heads must divide hidden ({hidden}), got heads={heads!r}")
    if isinstance(q_hidden, (str, bytes)) or not isinstance(q_hidden, Sequence):
        raise ValueError(f"q_hidden must be a sequence of positive ints, got {q_hidden!r}")
    for width in q_hidden:
        _positive_int("q_hidden", width)
    _positive_int("lstm_hidden", lstm_hidden)
    _positive_int("lstm_layers", lstm_layers)
    if lstm_cell not in LSTM_CELLS:
        raise ValueError(f"lstm_cell must be one of {LSTM_CELLS}, got {lstm_cell!r}")
    if lstm_position not in LSTM_POSITIONS:
        raise ValueError(f"lstm_position must be one of {LSTM_POSITIONS}, got {lstm_position!r}")
    if not isinstance(skip, bool):
        raise ValueError(f"skip must be a bool, got {skip!r}")
    if not isinstance(dueling, bool):
        raise ValueError(f"dueling must be a bool, got {dueling!r}")
    if n_agents is not None:
        _positive_int("n_agents", n_agents)

    modules: list[TensorDictModuleBase] = [
        Encoder(obs_dim, hidden, in_key=OBSERVATION, out_key=EMBEDDING, device=device)
    ]
    features: list[tuple[tuple[str, str], int]] = [(EMBEDDING, hidden)]

    def add_lstm(in_key, in_size):
        lstm = AgentLSTM(
            in_size,
            lstm_hidden,
            lstm_layers,
            in_key=in_key,
            out_key=MEMORY,
            recurrent_state_keys=(RECURRENT_STATE_H, RECURRENT_STATE_C),
            is_init_key=IS_INIT,
            concat_cell=True,
            squash_cell=lstm_cell == "tanh",
            n_agents=n_agents,
            device=device,
        )
        modules.append(lstm)
        features.append((MEMORY, lstm.out_features))

    if variant == "ergn_lstm" and lstm_position == "before_gat":
        add_lstm(EMBEDDING, hidden)
    if variant == "dqn":
        for layer in range(gat_layers):
            key = (GROUP, f"mlp_{layer}")
            in_key, in_size = features[-1]
            modules.append(AgentMLP(in_size, hidden, in_key=in_key, out_key=key, device=device))
            features.append((key, hidden))
    else:
        mode = "plain" if variant == "dgn" else "rescue"
        modules.append(
            RescueMaskBuilder(mode, adjacency_key=ADJACENCY, status_key=STATUS, out_key=MASK)
        )
        for layer in range(gat_layers):
            key = (GROUP, f"gat_{layer}")
            in_key, in_size = features[-1]
            modules.append(
                GraphAttention(
                    in_size, hidden, heads, in_key=in_key, mask_key=MASK, out_key=key, device=device
                )
            )
            features.append((key, hidden))
    if variant == "ergn_lstm" and lstm_position == "after_gat":
        add_lstm(*features[-1])

    head_inputs = features if skip else features[-1:]
    modules.append(
        QHead(
            sum(size for _, size in head_inputs),
            NUM_ACTIONS,
            tuple(q_hidden),
            in_keys=[key for key, _ in head_inputs],
            out_key=out_key,
            device=device,
            dueling=dueling,
        )
    )
    selected = [out_key]
    if variant == "ergn_lstm":
        selected += [("next", *RECURRENT_STATE_H), ("next", *RECURRENT_STATE_C)]
    net = TensorDictSequential(*modules, selected_out_keys=selected)
    net.variant = variant
    return net


def body_variant(algo) -> str:
    """The chain of :func:`make_value_network` an ``algo`` config node builds: a value-based
    variant's own name, else its ``algo.body`` (``mlp`` is the ``dqn`` chain)."""
    if algo["name"] in VARIANTS:
        return algo["name"]
    body = algo["body"]
    return "dqn" if body == "mlp" else body


def policy_label(algo) -> str:
    """A run's label: ``ergn_lstm``, ``qmix``, ``mappo``, or ``mappo_ergn`` for a non-MLP body."""
    name, body = algo["name"], algo.get("body", "mlp")
    return name if name in VARIANTS or body == "mlp" else f"{name}_{body}"


def _action_spec(action_spec: TensorSpec, action_key) -> Composite:
    if isinstance(action_spec, Composite):
        if action_key not in action_spec.keys(True, True):
            raise ValueError(f"action_spec has no entry {action_key!r}: {action_spec}")
        leaf = action_spec[action_key]
        spec = action_spec
    elif isinstance(action_spec, (Categorical, OneHot)):
        # a leaf spec [N] (Categorical) or [N, 5] (OneHot): wrap it in its agent group
        leaf = action_spec
        group_shape = leaf.shape if isinstance(leaf, Categorical) else leaf.shape[:-1]
        spec = Composite({action_key[0]: Composite({action_key[1]: leaf}, shape=group_shape)})
    else:
        raise ValueError(
            f"action_spec must be a Composite (env.full_action_spec_unbatched) or a Categorical / "
            f"OneHot leaf, got {type(action_spec).__name__}"
        )
    n = getattr(leaf.space, "n", None)
    if n != NUM_ACTIONS:
        raise ValueError(f"action_spec: expected {NUM_ACTIONS} actions, got {n}")
    return spec


def make_qvalue_actor(
    value_net: TensorDictModuleBase,
    action_spec: TensorSpec,
    *,
    action_key=ACTION,
    action_value_key=ACTION_VALUE,
    chosen_action_value_key=CHOSEN_ACTION_VALUE,
) -> QValueActor:
    """Greedy actor over a value network, usable by ``DQNLoss``.

    Args:
        value_net: from :func:`make_value_network` (any module writing ``action_value_key``).
        action_spec: ``env.full_action_spec_unbatched`` (a ``Composite`` holding
            ``("agents", "action")`` ``Categorical(5)`` of shape ``(N,)``), or that leaf itself.

    Returns:
        TorchRL's ``QValueActor`` (a ``TensorDictSequential(value_net, QValueModule)``) writing
        ``("agents", "action")`` int64 ``[*B, N]``, ``("agents", "action_value")`` ``[*B, N, 5]``
        and
        ``("agents", "chosen_action_value")`` ``[*B, N, 1]``. Its ``action_space`` is set, so
        ``DQNLoss(actor)`` finds it; passing ``action_space="categorical"`` is also fine. Wrap it
        with ``EGreedyModule`` for exploration.
    """
    spec = _action_spec(action_spec, action_key)
    return QValueActor(
        value_net,
        in_keys=value_net.in_keys,
        spec=spec,
        action_key=action_key,
        action_value_key=action_value_key,
        chosen_action_value_key=chosen_action_value_key,
    )


def value_net_primers(module: TensorDictModuleBase, n_agents: int) -> list[TensorDictPrimer]:
    """The ``TensorDictPrimer`` transforms an environment with ``n_agents`` UAVs needs for this
    network (one per :class:`~ergn_rl.modules.AgentLSTM`; empty for the non-LSTM variants).

    Append them to the env together with ``InitTracker``::

        env = TransformedEnv(base_env, Compose(InitTracker(), *value_net_primers(net, n)))
    """
    _positive_int("n_agents", n_agents)
    return [
        m.make_tensordict_primer(n_agents) for m in module.modules() if isinstance(m, AgentLSTM)
    ]
