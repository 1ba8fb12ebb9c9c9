"""The replay buffer of world-steps: what a transition stores, how big the buffer may be, and
the recurrent variant's sequence training (slices, burn-in).

| function                | what it does                                                    |
|-------------------------|-----------------------------------------------------------------|
| transition_keys         | the keys one transition stores (what the net reads, now and next) |
| buffer_capacity         | ``replay.buffer_size`` or ``replay.buffer_gb``, checked against memory |
| make_replay_buffer      | ``TensorDictReplayBuffer`` (uniform, prioritized or slices)        |
| refresh_recurrent_state | R2D2's burn-in on a sampled ``[n, burn_in + T]`` run               |
"""

from __future__ import annotations

import shutil
from pathlib import Path

import torch
from omegaconf import DictConfig
from tensordict import TensorDictBase
from torchrl.data import LazyMemmapStorage, LazyTensorStorage, TensorDictReplayBuffer
from torchrl.data.replay_buffers import RandomSampler, SliceSampler
from torchrl.modules import set_recurrent_mode

from ergn_rl.envs.keys import (
    ACTION,
    AGENT_DONE,
    AGENT_TERMINATED,
    RECURRENT_STATE_C,
    RECURRENT_STATE_H,
    TRAIN_REWARD,
    TRAJ_IDS,
)
from ergn_rl.modules import AgentLSTM


def transition_keys(value_net, sequences: bool = False, keep_next_state: bool = False) -> list:
    """The keys one stored transition needs: what the value net reads, now and next, plus the
    action, reward and flags (and the trajectory ids when training on sequences). Everything
    else (the explored map, positions...) stays out, and so does the next LSTM state of single
    transitions: ``DQNLoss`` recomputes it from the stored one (a third of ERGN-LSTM's bytes;
    ``keep_next_state=True`` keeps it, for ``FusedDQNLoss(next_recurrent_state="stored")``)."""
    inputs = [k if isinstance(k, tuple) else (k,) for k in value_net.in_keys]
    recurrent = {RECURRENT_STATE_H, RECURRENT_STATE_C}
    nxt = [("next", *k) for k in inputs if sequences or keep_next_state or k not in recurrent]
    extra = [ACTION, ("next", *TRAIN_REWARD), ("next", *AGENT_DONE),
             ("next", *AGENT_TERMINATED)]
    return list(dict.fromkeys(inputs + nxt + extra + ([TRAJ_IDS] if sequences else [])))


def bytes_per_step(transition: TensorDictBase) -> int:
    """Bytes one stored world-step takes (``transition``: one world-step, batch ``[]``)."""
    return int(sum(t.numel() * t.element_size()
                   for t in transition.values(include_nested=True, leaves_only=True)))


def _available_bytes(storage: str, where: Path | None) -> int:
    if storage == "memmap":
        return shutil.disk_usage(where or "/tmp").free
    try:  # Linux: what the kernel could give without swapping
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return 1 << 62  # unknown on this platform: do not refuse


def buffer_capacity(replay: DictConfig, step_bytes: int, where: Path | None = None) -> int:
    """World-steps the buffer holds: ``replay.buffer_gb`` worth when set, else
    ``replay.buffer_size``. A request beyond the free memory (RAM for ``storage=tensor``, disk
    for ``memmap``) is refused with the sizes, before training starts."""
    if replay.buffer_gb is not None:
        capacity = max(int(float(replay.buffer_gb) * 1e9 // step_bytes), 1)
        field, value = "replay.buffer_gb", replay.buffer_gb
    else:
        capacity, field, value = int(replay.buffer_size), "replay.buffer_size", replay.buffer_size
    need, free = capacity * step_bytes, _available_bytes(replay.storage, where)
    if need > free:
        raise ValueError(
            f"invalid config: {field}={value!r} needs {need / 1e9:.1f} GB "
            f"({capacity:,} world-steps x {step_bytes:,} bytes) but only {free / 1e9:.1f} GB "
            f"{'of disk' if replay.storage == 'memmap' else 'of memory'} is free; allowed: "
            f"at most {free // step_bytes:,} world-steps (set replay.buffer_size or "
            "replay.buffer_gb lower, or replay.storage=memmap)")
    return capacity


def make_replay_buffer(replay: DictConfig, capacity: int, scratch_dir: Path | None = None,
                       seq_len: int = 1, burn_in: int = 0) -> TensorDictReplayBuffer:
    """``TensorDictReplayBuffer`` over world-steps (each row holds all N agents).

    With ``seq_len > 1`` a ``SliceSampler`` draws ``batch_size / seq_len`` runs of
    ``burn_in + seq_len`` consecutive steps of one episode (cut where
    ``("collector", "traj_ids")`` changes, so a run never spans two episodes or two collector
    batches); the loop reshapes the sample to ``[batch_size / seq_len, burn_in + seq_len]``
    (see :func:`refresh_recurrent_state`). Stored flags are left as they are (``init_key=None``).
    """
    if replay.storage == "memmap":  # the scratch files of an earlier process are not reused
        if scratch_dir is not None:
            shutil.rmtree(scratch_dir, ignore_errors=True)
        storage = LazyMemmapStorage(capacity, scratch_dir=str(scratch_dir) if scratch_dir else None)
    else:
        storage = LazyTensorStorage(capacity)
    batch_size = int(replay.batch_size)
    if seq_len > 1:
        sampler = SliceSampler(slice_len=seq_len + burn_in, traj_key=TRAJ_IDS,
                               strict_length=True, init_key=None, truncated_key=None)
        batch_size = batch_size // seq_len * (seq_len + burn_in)
    elif replay.sampler == "prioritized":
        from torchrl.data import PrioritizedSampler

        sampler = PrioritizedSampler(capacity, alpha=0.6, beta=0.4)
    else:
        sampler = RandomSampler()
    return TensorDictReplayBuffer(storage=storage, sampler=sampler, batch_size=batch_size)


def is_recurrent(value_net) -> bool:
    return any(isinstance(m, AgentLSTM) for m in value_net.modules())


def sequence_len(replay: DictConfig, value_net) -> int:
    """Steps per training sequence: ``replay.seq_len`` for a recurrent net, else 1."""
    return int(replay.seq_len) if is_recurrent(value_net) else 1


def use_sequence_training(value_net) -> None:
    """Let every ``AgentLSTM`` of ``value_net`` read ``[*B, T, N]`` inputs as sequences when
    TorchRL's recurrent mode is on (as it is in every loss forward). Acting is unchanged: the
    collector runs outside recurrent mode, so each call is still one step."""
    for m in value_net.modules():
        if isinstance(m, AgentLSTM):
            m.step_mode = False


def refresh_recurrent_state(value_net, sample: TensorDictBase, burn_in: int) -> TensorDictBase:
    """R2D2's burn-in: ``sample`` holds runs ``[n, burn_in + T]``; the first ``burn_in`` steps
    are unrolled with the current weights (no gradient) from the stored state, and the returned
    ``[n, T]`` runs start from the state reached (and, under ``"next"``, the state after their
    first step), instead of the stale one stored when the data was collected."""
    if burn_in == 0:
        return sample
    head = sample[:, : burn_in + 1].clone()
    with torch.no_grad(), set_recurrent_mode(True):
        head = value_net(head)
    rest = sample[:, burn_in:].clone()
    for key in (RECURRENT_STATE_H, RECURRENT_STATE_C):
        reached = head.get(("next", *key))  # [n, burn_in + 1, N, layers, H]: after each step
        now, nxt = rest.get(key).clone(), rest.get(("next", *key)).clone()
        now[:, 0] = reached[:, burn_in - 1]
        nxt[:, 0] = reached[:, burn_in]
        rest.set(key, now)
        rest.set(("next", *key), nxt)
    return rest
