"""ONNX export of a value network: one swarm per call, the number of UAVs ``N`` dynamic.

The same graph interface for every variant (``docs/deployment.md``):

==================  =======  =============================  ======================================
name                dtype    shape                          meaning
==================  =======  =============================  ======================================
``observation``     float32  ``[N, obs_dim]``               every UAV's local observation
``adjacency``       bool     ``[N, N]``                     communication links (no self loops)
``status``          bool     ``[N]``                        True = healthy
``h``, ``c``        float32  ``[N, lstm_layers, H]``        ``ergn_lstm`` only: recurrent state
                                                            (zeros at the start of an episode)
``action``          int64    ``[N]``                        greedy action (argmax, first on ties)
``action_value``    float32  ``[N, 5]``                     Q-values (a PPO actor's logits)
``h_next``,         float32  ``[N, lstm_layers, H]``        ``ergn_lstm`` only: the state to feed
``c_next``                                                  back at the next step
==================  =======  =============================  ======================================

Every input is in the signature of every variant; ``dqn`` ignores ``adjacency`` and ``status``,
``dgn`` ignores ``status``.

:class:`OnnxPolicy` is a plain ``nn.Module`` that runs the modules of a
:func:`~ergn_rl.policies.make_value_network` network on tensors (no tensordict), with two
export-friendly pieces that compute the same values:

- the rescue mask (:func:`closure_rescue_mask`): the connected rescue groups come from the
  transitive closure of "shares a rescue group" by ``ceil(log2(max_agents - 1))`` boolean matrix
  squarings, a fixed count (TorchRL's module runs a data-dependent number of label-propagation
  rounds, which a static graph cannot); exact for every ``N <= max_agents``;
- the LSTM (:func:`lstm_step`): one step written out from the ``nn.LSTM`` weights (the role of
  TorchRL's ``make_python_based()``), instead of the fused ``aten::lstm`` op.
"""

from __future__ import annotations

import contextlib
import copy
import logging
import math
import time
import warnings
from pathlib import Path

import numpy as np
import torch
from tensordict.nn import TensorDictModule, TensorDictModuleBase
from tensordict.utils import unravel_key
from torch import nn
from torchrl.envs.utils import ExplorationType, set_exploration_type, step_mdp

from ergn_rl.envs.keys import (
    ACTION,
    ACTION_VALUE,
    ADJACENCY,
    OBSERVATION,
    RECURRENT_STATE_C,
    RECURRENT_STATE_H,
    STATUS,
)
from ergn_rl.modules import AgentLSTM, RescueMaskBuilder, plain_mask

__all__ = [
    "INPUTS",
    "OUTPUTS",
    "OnnxPolicy",
    "closure_rescue_mask",
    "export_onnx",
    "lstm_step",
    "onnx_actions",
    "record_episode",
    "squarings_for",
    "verify_onnx",
]

INPUTS = ("observation", "adjacency", "status")
RECURRENT_INPUTS = ("h", "c")
OUTPUTS = ("action", "action_value")
RECURRENT_OUTPUTS = ("h_next", "c_next")


def squarings_for(max_agents: int) -> int:
    """Matrix squarings that close every path of a graph on ``max_agents`` nodes (``2^k >=
    max_agents - 1``)."""
    return max(0, math.ceil(math.log2(max(max_agents - 1, 1))))


def _bool_matmul(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Boolean matrix product ``[*B, N, M] x [*B, M, K]`` (exact: counts stay far below 2^24)."""
    return torch.matmul(a.to(torch.float32), b.to(torch.float32)) > 0


def closure_rescue_mask(adjacency: torch.Tensor, status: torch.Tensor,
                        squarings: int) -> torch.Tensor:
    """The ERGN rescue-group mask with a fixed number of operations (exportable, dynamic N).

    ``member[f, j]``: UAV ``j`` is in faulty UAV ``f``'s group (``f`` itself or a neighbour);
    two members are linked when they share a group, and the merged groups are the connected
    components of that graph: its reflexive transitive closure after ``squarings`` squarings
    (exact when ``2^squarings >= N - 1``, see :func:`squarings_for`). Same result as
    :func:`ergn_rl.modules.rescue_mask`.

    ======================  ======  ==============
    argument / result       dtype   shape
    ======================  ======  ==============
    ``adjacency``           bool    ``[*B, N, N]``
    ``status``              bool    ``[*B, N]``
    result                  bool    ``[*B, N, N]``
    ======================  ======  ==============

    Cost ``O(squarings B N^3)`` (float matrix products), ``O(B N^2)`` memory.
    """
    n = adjacency.shape[-1]
    eye = torch.eye(n, dtype=torch.bool, device=adjacency.device)
    member = (~status).unsqueeze(-1) & (adjacency | eye)  # [*B, f, j]
    in_group = member.any(-2)
    reach = _bool_matmul(member.transpose(-1, -2), member) | eye
    for _ in range(squarings):
        reach = _bool_matmul(reach, reach)
    both = in_group.unsqueeze(-1) & in_group.unsqueeze(-2)
    alone = adjacency & ~in_group.unsqueeze(-1)
    return (both & reach) | alone | eye


def lstm_step(lstm: nn.LSTM, x: torch.Tensor, h: torch.Tensor, c: torch.Tensor):
    """One step of ``lstm`` written out from its weights (PyTorch's gate order i, f, g, o).

    ==========  ===================  =====================================
    tensor      shape                meaning
    ==========  ===================  =====================================
    ``x``       ``[*M, F]``          input
    ``h``, c    ``[*M, layers, H]``  state (the tensordict layout)
    returns     ``(y, h', c')``      ``y`` ``[*M, H]`` (last layer's h')
    ==========  ===================  =====================================
    """
    hs, cs = [], []
    for k in range(lstm.num_layers):
        gates = (x @ getattr(lstm, f"weight_ih_l{k}").T + getattr(lstm, f"bias_ih_l{k}")
                 + h[..., k, :] @ getattr(lstm, f"weight_hh_l{k}").T
                 + getattr(lstm, f"bias_hh_l{k}"))
        i, f, g, o = gates.chunk(4, dim=-1)
        c_k = torch.sigmoid(f) * c[..., k, :] + torch.sigmoid(i) * torch.tanh(g)
        x = torch.sigmoid(o) * torch.tanh(c_k)
        hs.append(x)
        cs.append(c_k)
    return x, torch.stack(hs, dim=-2), torch.stack(cs, dim=-2)


def _key(key):
    key = unravel_key(key)
    return key if isinstance(key, tuple) else (key,)


def _check_lstm(m: AgentLSTM) -> None:
    lstm = m.lstm
    if not lstm.bias or lstm.proj_size or lstm.bidirectional or not lstm.batch_first:
        raise ValueError("OnnxPolicy supports the AgentLSTM's plain nn.LSTM only (bias, no "
                         "projection, one direction)")


class OnnxPolicy(nn.Module):
    """Tensor-in, tensor-out view of a value network, ready for ``torch.onnx.export``.

    ``forward(observation, adjacency, status, h=None, c=None)`` with the shapes of the module
    table (no batch dim: one swarm); returns ``(action, action_value)``, plus ``(h_next,
    c_next)`` for a recurrent network. The parameters are the value network's own (shared).

    Args:
        value_net: from :func:`~ergn_rl.policies.make_value_network` (any variant).
        max_agents: the largest swarm the rescue mask must be exact for (sets the squarings).
    """

    def __init__(self, value_net: TensorDictModuleBase, max_agents: int = 1024):
        super().__init__()
        self.stages = nn.ModuleList(getattr(value_net, "module", [value_net]))
        self.squarings = squarings_for(max_agents)
        self.max_agents = max_agents
        self.lstm = None
        for m in self.stages:
            if isinstance(m, AgentLSTM):
                if self.lstm is not None:
                    raise ValueError("OnnxPolicy supports one AgentLSTM")
                _check_lstm(m)
                self.lstm = m
            elif not isinstance(m, (RescueMaskBuilder, TensorDictModule)):
                raise TypeError(f"OnnxPolicy cannot export a {type(m).__name__} stage")
        self.out_key = _key(self.stages[-1].out_keys[0])

    @property
    def recurrent(self) -> bool:
        return self.lstm is not None

    @property
    def input_names(self) -> tuple[str, ...]:
        return INPUTS + (RECURRENT_INPUTS if self.recurrent else ())

    @property
    def output_names(self) -> tuple[str, ...]:
        return OUTPUTS + (RECURRENT_OUTPUTS if self.recurrent else ())

    def state_shape(self, n_agents: int) -> tuple[int, int, int]:
        """``(N, lstm_layers, H)`` of ``h`` and ``c`` (recurrent networks only)."""
        return n_agents, self.lstm.num_layers, self.lstm.hidden_size

    def forward(self, observation, adjacency, status, h=None, c=None):
        feats = {_key(OBSERVATION): observation.unsqueeze(0),
                 _key(ADJACENCY): adjacency.unsqueeze(0), _key(STATUS): status.unsqueeze(0)}
        if self.recurrent:
            feats[_key(RECURRENT_STATE_H)] = h.unsqueeze(0)
            feats[_key(RECURRENT_STATE_C)] = c.unsqueeze(0)
        for m in self.stages:
            self._run(m, feats)
        value = feats[self.out_key][0]
        out = (value.argmax(-1), value)
        if self.recurrent:
            out += tuple(feats[_key(k)][0] for k in self.lstm.out_keys[1:])
        return out

    def _run(self, m, feats: dict) -> None:
        """Apply one stage to ``feats`` (a dict of ``[1, N, ...]`` tensors by key)."""
        ins = [feats.get(_key(k)) for k in m.in_keys]
        outs = [_key(k) for k in m.out_keys]
        if isinstance(m, RescueMaskBuilder):
            result = (closure_rescue_mask(ins[0], ins[1], self.squarings)
                      if m.mode == "rescue" else plain_mask(ins[0]))
            feats[outs[0]] = result
        elif isinstance(m, AgentLSTM):
            y, h1, c1 = lstm_step(m.lstm, ins[0], ins[1], ins[2])
            if m.concat_cell:
                cell = c1[..., -1, :]
                y = torch.cat([y, torch.tanh(cell) if m.squash_cell else cell], dim=-1)
            feats.update(zip(outs, (y, h1, c1)))
        else:
            result = m.module(*ins)
            feats.update(zip(outs, result if isinstance(result, tuple) else (result,)))

    def example_inputs(self, n_agents: int, obs_dim: int, seed: int = 0) -> tuple:
        """Random inputs of the right shapes and dtypes (some UAVs faulty, some links)."""
        g = torch.Generator().manual_seed(seed)
        adj = torch.rand(n_agents, n_agents, generator=g) < 0.3
        adj = (adj | adj.T) & ~torch.eye(n_agents, dtype=torch.bool)
        args = (torch.rand(n_agents, obs_dim, generator=g), adj,
                torch.rand(n_agents, generator=g) < 0.7)
        if self.recurrent:
            # two distinct tensors: the exporter would alias one object passed twice
            shape = self.state_shape(n_agents)
            args += (torch.zeros(shape), torch.zeros(shape))
        return args


def _obs_dim(value_net) -> int:
    stages = getattr(value_net, "module", [value_net])
    return stages[0].module[0].in_features


@contextlib.contextmanager
def _quiet():
    """Silence the exporter's progress logs and its torch-internal warnings."""
    loggers = [logging.getLogger(name) for name in ("torch.onnx", "onnxscript", "onnx_ir")]
    levels = [lg.level for lg in loggers]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", (FutureWarning, UserWarning, DeprecationWarning))
        for lg in loggers:
            lg.setLevel(logging.ERROR)
        try:
            yield
        finally:
            for lg, level in zip(loggers, levels):
                lg.setLevel(level)


def export_onnx(value_net: TensorDictModuleBase, path: str | Path, *, n_agents_example: int = 10,
                max_agents: int = 1024, opset_version: int | None = None,
                obs_dim: int | None = None) -> dict:
    """Export ``value_net`` to ``path`` (dynamo exporter), ``N`` dynamic in ``1..max_agents``.

    Args:
        value_net: from :func:`~ergn_rl.policies.make_value_network` (eval mode is set); the
            export runs on the CPU (a network on another device is exported from a CPU copy).
        path: the ``.onnx`` file to write.
        n_agents_example: the swarm size traced with (any ``N`` runs afterwards).
        max_agents: the upper bound of the dynamic dimension (and of an exact rescue mask).
        opset_version: ONNX opset (``None``: the exporter's default).
        obs_dim: observation size (``None``: read from the encoder).

    Returns:
        ``{"path", "seconds", "bytes", "inputs", "outputs", "opset"}``.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if any(t.device.type != "cpu" for t in (*value_net.parameters(), *value_net.buffers())):
        value_net = copy.deepcopy(value_net).cpu()
    model = OnnxPolicy(value_net.eval(), max_agents=max_agents).eval()
    args = model.example_inputs(n_agents_example, obs_dim or _obs_dim(value_net))
    n = torch.export.Dim("n_agents", min=1, max=max_agents)
    shapes = {"observation": {0: n}, "adjacency": {0: n, 1: n}, "status": {0: n}}
    if model.recurrent:
        shapes.update(h={0: n}, c={0: n})
    start = time.perf_counter()
    with torch.no_grad(), _quiet():
        program = torch.onnx.export(
            model, args, input_names=list(model.input_names),
            output_names=list(model.output_names), dynamic_shapes=shapes, dynamo=True,
            opset_version=opset_version, external_data=False, verbose=False)
    program.save(str(path))
    seconds = time.perf_counter() - start
    return {"path": str(path), "seconds": seconds, "bytes": path.stat().st_size,
            "inputs": list(model.input_names), "outputs": list(model.output_names),
            "opset": program.model.opset_imports.get("", None)}


def onnx_actions(session, observation: np.ndarray, adjacency: np.ndarray,
                 status: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Run an onnxruntime ``session`` over a recorded episode, step by step, carrying its own
    recurrent state (zeros at step 0).

    ===============  =======  ===============
    argument         dtype    shape
    ===============  =======  ===============
    ``observation``  float32  ``[T, N, D]``
    ``adjacency``    bool     ``[T, N, N]``
    ``status``       bool     ``[T, N]``
    returns          int64,   ``[T, N]``,
                     float32  ``[T, N, 5]``
    ===============  =======  ===============
    """
    names = [i.name for i in session.get_inputs()]
    state = {}
    if "h" in names:
        shape = [observation.shape[1], *session.get_inputs()[names.index("h")].shape[1:]]
        state = {"h": np.zeros(shape, np.float32), "c": np.zeros(shape, np.float32)}
    actions, values = [], []
    for t in range(observation.shape[0]):
        feed = {"observation": observation[t], "adjacency": adjacency[t], "status": status[t],
                **state}
        out = session.run(None, feed)
        actions.append(out[0])
        values.append(out[1])
        if state:
            state = {"h": out[2], "c": out[3]}
    return np.stack(actions), np.stack(values)


@torch.no_grad()
def record_episode(policy, env, *, steps: int | None = None) -> dict:
    """A greedy episode of ``policy`` (a ``QValueActor``) in ``env``, one world (batch ``[1]``)
    with the transforms the policy needs (``ergn_rl.envs.make_env`` with its primers, or the env
    of ``ergn_rl.load_policy``).

    Returns numpy arrays ``observation`` ``[T, N, D]``, ``adjacency`` ``[T, N, N]``,
    ``status`` ``[T, N]``, ``action`` ``[T, N]`` and ``action_value`` ``[T, N, 5]``: the inputs
    the policy acted on at each step and what it chose (``T``: ``steps`` or the episode);
    ``action_value`` is the head's output, Q-values or a PPO actor's logits.
    """
    steps = steps or env.base_env.config.max_steps
    head = getattr(policy.module[-1], "action_value_key", ACTION_VALUE)  # QValueModule's
    keys = {"observation": OBSERVATION, "adjacency": ADJACENCY, "status": STATUS,
            "action": ACTION, "action_value": head}
    rec = {name: [] for name in keys}
    td = env.reset()
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        for _ in range(steps):
            td = policy(td)
            for name, key in keys.items():
                rec[name].append(td.get(key)[0].cpu().numpy().copy())
            td = env.step(td)
            if bool(td.get(("next", "done")).any()):
                break
            td = step_mdp(td)
    return {name: np.stack(v) for name, v in rec.items()}


def verify_onnx(path: str | Path, policy, env, *, steps: int | None = None) -> dict:
    """Replay a greedy torch episode of ``policy`` in ``env`` (:func:`record_episode`) through
    the onnxruntime session of ``path``.

    Returns ``{"steps", "uavs", "agreement", "max_abs_q_diff"}``: the fraction of the UAV-steps
    where onnxruntime's action equals the torch policy's, and the largest Q-value difference.
    """
    import onnxruntime as ort

    episode = record_episode(policy, env, steps=steps)
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = 1
    session = ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])
    actions, values = onnx_actions(session, episode["observation"], episode["adjacency"],
                                   episode["status"])
    return {"steps": int(actions.shape[0]), "uavs": int(actions.shape[1]),
            "agreement": float((actions == episode["action"]).mean()),
            "max_abs_q_diff": float(np.abs(values - episode["action_value"]).max())}
