"""Per-agent LSTM memory (paper eq. 15-19) on top of TorchRL's ``LSTMModule``."""

from __future__ import annotations

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModuleBase
from tensordict.utils import NestedKey, unravel_key
from torch import nn
from torchrl.data import Composite, Unbounded
from torchrl.envs import TensorDictPrimer
from torchrl.modules import LSTMModule, set_recurrent_mode
from torchrl.modules.tensordict_module.rnn import recurrent_mode as _recurrent_mode

__all__ = ["AgentLSTM"]


def _as_tuple(key: NestedKey) -> tuple[str, ...]:
    key = unravel_key(key)
    return key if isinstance(key, tuple) else (key,)


class AgentLSTM(TensorDictModuleBase):
    """An LSTM shared by every UAV whose ``(H, C)`` state travels in the tensordict.

    Keys (defaults), batch ``[*B, N]`` under ``"agents"``:

    - in ``("agents", "embedding")``: float ``[*B, N, input_size]``
    - in ``("agents", "recurrent_state_h")``, ``("agents", "recurrent_state_c")``: float
      ``[*B, N, num_layers, H]``, the state the policy acts with (zeros when absent)
    - in ``"is_init"``: bool ``[*B, 1]`` (root, from ``InitTracker``) or ``[*B, N, 1]``
    - out ``("agents", "memory")``: float ``[*B, N, H]`` (``[*B, N, 2H]`` with ``concat_cell``)
    - out ``("next", "agents", "recurrent_state_h")``, ``("next", "agents", "recurrent_state_c")``:
      float ``[*B, N, num_layers, H]``, the state after this step

    Internally the inputs are gathered into a ``[*B, N]`` tensordict (``is_init`` broadcast from the
    root ``[*B, 1]`` to ``[*B, N, 1]``) and passed to a :class:`torchrl.modules.LSTMModule`, whose
    step mode zeroes the incoming state wherever ``is_init`` is True.

    **Step mode is forced** (``step_mode=True``, the default): TorchRL's losses run every forward
    under ``set_recurrent_mode(True)``, which would read a flat batch of sampled transitions as one
    long sequence. With stored states (the paper's Algorithm 1, lines 17-29) each transition must
    be evaluated on its own: one LSTM step from the stored state, whatever the batch dims
    (``[B]``, ``[B, T]``, ...). With ``step_mode=False`` the module follows TorchRL's recurrent
    mode:
    under ``set_recurrent_mode(True)`` an input with batch ``[*B, T, N]`` is read as sequences along
    ``T`` for sequence training with a ``SliceSampler``: the LSTM unrolls from the stored state of
    the first step (zeroed wherever ``is_init`` is set), and every output, ``("next", ...)`` states
    included, holds its step's value (TorchRL's own recurrent mode keeps only the last state,
    which would break the ``concat_cell`` feature).

    The wrapped ``LSTMModule`` is deliberately not a registered submodule (its ``nn.LSTM`` is, so
    parameters, ``state_dict``, ``.to()`` and functional calls all see it): TorchRL's primer
    discovery walks submodules and would otherwise pick up a primer for the internal keys.
    :meth:`make_tensordict_primer` gives the right one.

    Args:
        input_size: size of the input features.
        hidden_size: ``H`` (128 by default).
        num_layers: stacked LSTM layers.
        concat_cell: write ``concat(H_t, C_t)`` (last layer) instead of ``H_t``: the paper's
            Figure 5 feature ("the Graph Aggregator concatenates C and H").
        squash_cell: with ``concat_cell``, write ``tanh(C_t)`` instead of ``C_t``. The cell state
            is unbounded (it can grow by up to 1 per step, and trained policies do grow some
            units to 20+ over a 200-step episode), so late in an episode the raw feature leaves
            the range seen early in training; ``tanh`` keeps it in ``(-1, 1)`` like ``H_t``.
        n_agents: optional number of UAVs, only used by :meth:`make_tensordict_primer` when called
            without argument (TorchRL's ``get_primers_from_module`` does that).
        step_mode: see above.

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> lstm = AgentLSTM(8, 16)
        >>> td = TensorDict({"agents": TensorDict({"embedding": torch.randn(4, 3, 8)},
        ...     batch_size=[4, 3]), "is_init": torch.ones(4, 1, dtype=torch.bool)}, batch_size=[4])
        >>> out = lstm(td)
        >>> out["agents", "memory"].shape, out["next", "agents", "recurrent_state_h"].shape
        (torch.Size([4, 3, 16]), torch.Size([4, 3, 1, 16]))
        >>> primer = lstm.make_tensordict_primer(n_agents=3)  # for TransformedEnv(env, primer)
    """

    def __init__(
        self,
        input_size: int,
        hidden_size: int = 128,
        num_layers: int = 1,
        *,
        in_key: NestedKey = ("agents", "embedding"),
        out_key: NestedKey = ("agents", "memory"),
        recurrent_state_keys: tuple[NestedKey, NestedKey] = (
            ("agents", "recurrent_state_h"),
            ("agents", "recurrent_state_c"),
        ),
        is_init_key: NestedKey = "is_init",
        concat_cell: bool = False,
        squash_cell: bool = False,
        n_agents: int | None = None,
        step_mode: bool = True,
        device: torch.device | str | None = None,
    ):
        super().__init__()
        self.lstm = nn.LSTM(input_size, hidden_size, num_layers, batch_first=True, device=device)
        # not registered (see class docs); shares self.lstm
        object.__setattr__(
            self,
            "_lstm_module",
            LSTMModule(
                lstm=self.lstm,
                in_keys=["x", "h", "c", "is_init"],
                out_keys=["y", ("next", "h"), ("next", "c")],
            ),
        )
        h_key, c_key = (_as_tuple(k) for k in recurrent_state_keys)
        self.in_keys = [unravel_key(in_key), h_key, c_key, unravel_key(is_init_key)]
        self.out_keys = [unravel_key(out_key), ("next", *h_key), ("next", *c_key)]
        self.hidden_size = hidden_size
        self.num_layers = num_layers
        self.concat_cell = concat_cell
        self.squash_cell = squash_cell
        self.n_agents = n_agents
        self.step_mode = step_mode

    @property
    def out_features(self) -> int:
        return self.hidden_size * (2 if self.concat_cell else 1)

    def make_tensordict_primer(self, n_agents: int | None = None) -> TensorDictPrimer:
        """The ``TensorDictPrimer`` the environment needs: zero ``(H, C)`` states of shape
        ``(n_agents, num_layers, H)`` per world, under the group of the state keys (``"agents"``,
        given the shape ``(n_agents,)``), with ``expand_specs=True`` so the env batch is prepended.
        """
        n_agents = self.n_agents if n_agents is None else n_agents
        if n_agents is None:
            raise ValueError(
                "AgentLSTM.make_tensordict_primer needs n_agents (pass it here, or build the "
                "module / value network with n_agents=...)"
            )
        spec = Composite()
        for key in self.in_keys[1:3]:
            # no device: the primer follows the env it is appended to (TorchRL moves it)
            leaf = Unbounded(shape=(n_agents, self.num_layers, self.hidden_size))
            if len(key) == 1:
                raise ValueError(
                    f"recurrent state key {key} must live in an agent group, e.g. ('agents', ...)"
                )
            group = key[:-1]
            if group not in spec.keys(True):
                spec[group] = Composite(shape=(n_agents,))
            spec[key] = leaf
        return TensorDictPrimer(spec, expand_specs=True)

    def _is_init(self, tensordict: TensorDictBase, batch: torch.Size) -> torch.Tensor:
        is_init = tensordict.get(self.in_keys[3], None)
        if is_init is None:
            raise KeyError(
                f"AgentLSTM needs {self.in_keys[3]!r} (add torchrl.envs.InitTracker to the env, "
                "or set it by hand: True where an episode starts)"
            )
        target = torch.Size((*batch, 1))
        if is_init.shape == target:
            return is_init
        if is_init.shape == torch.Size((*batch[:-1], 1)):
            return is_init.unsqueeze(-2).expand(target)
        raise ValueError(
            f"is_init must have shape {tuple(target)} or {(*batch[:-1], 1)}, "
            f"got {tuple(is_init.shape)}"
        )

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        x = tensordict.get(self.in_keys[0])
        batch = x.shape[:-1]  # [*B, N]
        sub = TensorDict({"x": x, "is_init": self._is_init(tensordict, batch)}, batch_size=batch)
        h = tensordict.get(self.in_keys[1], None)
        c = tensordict.get(self.in_keys[2], None)
        if (h is None) != (c is None):
            raise KeyError("AgentLSTM needs both recurrent states or neither")
        if h is not None:
            sub.set("h", h)
            sub.set("c", c)
        sequence = not self.step_mode and bool(_recurrent_mode()) and len(batch) >= 2
        if sequence:
            y, h1, c1 = self._unroll(x, h, c, sub.get("is_init"))
        else:
            with set_recurrent_mode(False):
                self._lstm_module(sub)
            y = sub.get("y")
            h1 = sub.get(("next", "h"))
            c1 = sub.get(("next", "c"))
        if self.concat_cell:
            cell = c1[..., -1, :]
            y = torch.cat([y, torch.tanh(cell) if self.squash_cell else cell], dim=-1)
        tensordict.set(self.out_keys[0], y)
        self._set_next(tensordict, self.out_keys[1], h1)
        self._set_next(tensordict, self.out_keys[2], c1)
        return tensordict

    def _unroll(self, x, h, c, is_init):
        """Sequence mode: ``x`` ``[*B, T, N, F]`` -> ``(y, h, c)`` at every step, each
        ``[*B, T, N, ...]``. The state starts from the stored one at ``t = 0`` (zeros when
        absent) and is zeroed wherever ``is_init`` is set, as in step mode; unlike TorchRL's
        recurrent mode, ``C_t`` (and ``H_t``) are returned for every step, which the
        ``concat_cell`` feature needs."""
        *lead, steps, n, _ = x.shape
        layers, hid = self.num_layers, self.hidden_size

        def seq_first(t):  # [*B, T, N, ...] -> [T, M, ...] with M = prod(B) * N
            t = t.movedim(len(lead), 0)
            return t.reshape(steps, -1, *t.shape[len(lead) + 2:])

        xs, resets = seq_first(x), seq_first(is_init).reshape(steps, -1)
        m = xs.shape[1]
        if h is None:
            state = [x.new_zeros(layers, m, hid), x.new_zeros(layers, m, hid)]
        else:  # stored [*B, T, N, L, H]: the first step's, as [L, M, H] (cuDNN needs it
            # contiguous: the transposed view of a state with L > 1 layers is not)
            state = [seq_first(s)[0].transpose(0, 1).contiguous() for s in (h, c)]
        ys, hs, cs = [], [], []
        for t in range(steps):
            keep = (~resets[t]).to(x.dtype)[None, :, None]
            out, (hn, cn) = self.lstm(xs[t].unsqueeze(1), (state[0] * keep, state[1] * keep))
            state = [hn, cn]
            ys.append(out[:, 0])
            hs.append(hn.transpose(0, 1))
            cs.append(cn.transpose(0, 1))

        def back(seq):  # list of T x [M, ...] -> [*B, T, N, ...]
            t = torch.stack(seq, 0).reshape(steps, *lead, n, *seq[0].shape[1:])
            return t.movedim(0, len(lead))

        return back(ys), back(hs), back(cs)

    @staticmethod
    def _set_next(tensordict: TensorDictBase, key: tuple[str, ...], value: torch.Tensor) -> None:
        # Create missing ("next", group, ...) levels with the batch size of the matching root
        # group ([*B, N] for "agents"), not the root's [*B], so they merge cleanly with the env's.
        parent = tensordict
        for depth in range(1, len(key)):
            sub = parent.get(key[depth - 1], None)
            if sub is None:
                like = tensordict.get(key[1:depth], None) if depth > 1 else None
                bs = like.batch_size if isinstance(like, TensorDictBase) else parent.batch_size
                sub = TensorDict(batch_size=bs, device=parent.device)
                parent.set(key[depth - 1], sub)
                sub = parent.get(key[depth - 1])
            parent = sub
        parent.set(key[-1], value)

    def extra_repr(self) -> str:
        return (
            f"hidden_size={self.hidden_size}, num_layers={self.num_layers}, "
            f"concat_cell={self.concat_cell}, squash_cell={self.squash_cell}, "
            f"step_mode={self.step_mode}, "
            f"in_keys={self.in_keys}, out_keys={self.out_keys}"
        )
