"""Factories that turn the config into TorchRL objects. Each one is small and importable, so a
worker process (``MultiSyncCollector``) or another project can rebuild the same pieces."""

from __future__ import annotations

import functools
from pathlib import Path

import torch
from omegaconf import DictConfig, OmegaConf
from tensordict import TensorDictBase
from tensordict.nn import TensorDictSequential
from torchrl.collectors import Collector, MultiSyncCollector
from torchrl.data import LazyMemmapStorage, LazyTensorStorage, TensorDictReplayBuffer
from torchrl.data.replay_buffers import RandomSampler, SliceSampler
from torchrl.envs import Compose, InitTracker, RewardSum, TransformedEnv
from torchrl.modules import EGreedyModule, set_recurrent_mode
from torchrl.objectives import DQNLoss, HardUpdate, SoftUpdate

from ergn_rl.envs import UAVExplorationEnv, validate_config
from ergn_rl.modules import AgentLSTM
from ergn_rl.policies import make_qvalue_actor, make_value_network, value_net_primers
from ergn_rl.policies.factory import RECURRENT_STATE_C, RECURRENT_STATE_H
from ergn_rl.training.agent_done import AgentDone
from ergn_rl.training.n_step import STEPS_KEY

ACTION_KEY = ("agents", "action")
EPISODE_RETURN_KEY = ("agents", "episode_reward")
TRAJ_KEY = ("collector", "traj_ids")


def env_kwargs(env_cfg: DictConfig | dict) -> dict:
    """The scenario fields of ``env`` (everything but ``batch``) as plain Python values."""
    fields = OmegaConf.to_container(env_cfg, resolve=True) if isinstance(env_cfg, DictConfig) \
        else dict(env_cfg)
    fields.pop("batch", None)
    return fields


def make_env(scenario: dict, batch: int, device: str | torch.device = "cpu",
             seed: int | None = None, primers: tuple = ()) -> TransformedEnv:
    """The vectorised world plus the transforms training needs.

    ``InitTracker`` writes ``"is_init"`` (the LSTM resets on it), ``RewardSum`` accumulates the
    per-agent episode return at ``("agents", "episode_reward")``, and ``primers`` (from
    :func:`ergn_rl.policies.value_net_primers`) put zero recurrent states in every reset.
    """
    base = UAVExplorationEnv(**scenario, batch_size=[batch], device=device, seed=seed)
    transforms = [InitTracker(),
                  RewardSum(in_keys=[("agents", "reward")], out_keys=[EPISODE_RETURN_KEY])]
    transforms += [p.clone() for p in primers]
    return TransformedEnv(base, Compose(*transforms))


def make_value_net_from_cfg(algo: DictConfig, obs_dim: int, device) -> torch.nn.Module:
    return make_value_network(
        algo.name, obs_dim, hidden=algo.hidden, gat_layers=algo.gat_layers, heads=algo.heads,
        q_hidden=tuple(algo.q_hidden), lstm_hidden=algo.lstm_hidden,
        lstm_layers=algo.lstm_layers, lstm_position=algo.lstm_position,
        lstm_cell=algo.get("lstm_cell", "raw"), dueling=bool(algo.get("dueling", False)),
        device=device)


def make_policy_from_checkpoint(ckpt: dict, scenario: dict, device="cpu") -> tuple:
    """``(greedy actor in eval mode, primers)`` from a loaded checkpoint, for ``scenario``
    (the env kwargs it will run on). Raises ``ValueError`` naming the fields when the scenario's
    observation size differs from the trained network's."""
    from ergn_rl.training.checkpoint import config_of

    trained = config_of(ckpt)
    probe = make_env(scenario, 1, device)
    obs_dim = probe.base_env.obs_dim
    trained_dim = UAVExplorationEnv.observation_dim(**env_kwargs(trained.env))
    if obs_dim != trained_dim:
        raise ValueError(
            f"invalid config: env.size={scenario['size']} / env.view_radius="
            f"{scenario['view_radius']} give obs_dim {obs_dim}, but the checkpoint was trained "
            f"with obs_dim {trained_dim} (size {trained.env.size}, position_bits "
            f"{trained.env.get('position_bits')}): the binary position code has "
            "env.position_bits bits per coordinate (null: ceil(log2 size)), so only maps whose "
            "coordinates fit the trained code, with the same view_radius, can reuse it; train "
            "with env.position_bits=6 to run one policy on maps up to 64 x 64")
    value_net = make_value_net_from_cfg(trained.algo, obs_dim, device)
    value_net.load_state_dict(ckpt["value_net"])
    policy = make_qvalue_actor(value_net, probe.full_action_spec_unbatched.to(device))
    return policy.eval(), tuple(value_net_primers(value_net, probe.base_env.n_agents))


def make_exploration(actor, action_spec, train: DictConfig, device) -> tuple:
    """``actor`` followed by epsilon-greedy; returns ``(explore_policy, egreedy)``.
    Epsilon is set by the loop from the frame count (:func:`epsilon_at`)."""
    if train.explore_policy == "frontier":
        from ergn_rl.policies.scripted import FrontierExplorer
        from ergn_rl.training.exploration import GuidedEGreedy

        egreedy = GuidedEGreedy(FrontierExplorer(), float(train.eps_init),
                                uniform=float(train.explore_uniform), action_key=ACTION_KEY,
                                device=device)
    else:
        egreedy = EGreedyModule(action_spec, eps_init=float(train.eps_init),
                                eps_end=float(train.eps_end),
                                annealing_num_steps=max(int(train.eps_frames), 1),
                                action_key=ACTION_KEY, device=device)
    return TensorDictSequential(actor, egreedy), egreedy


def epsilon_at(frames: int, train: DictConfig) -> float:
    """1.0 while filling the buffer, then linear from ``eps_init`` to ``eps_end`` over
    ``eps_frames`` world-steps (paper eq. 20-21, per frame rather than per episode)."""
    if frames < train.init_random_frames:
        return 1.0
    if train.eps_frames == 0:
        return float(train.eps_end)
    return _ramp(frames, train.eps_init, train.eps_end, int(train.eps_frames), train)


def anneal_at(frames: int, start: float, end: float | None, train: DictConfig) -> float:
    """``start`` until learning begins (``init_random_frames``), then linear to ``end`` at
    ``total_frames``; ``end=None`` keeps ``start`` throughout. Schedules ``train.lr`` ->
    ``train.lr_end`` and ``train.rescuer_bonus`` -> ``train.rescuer_bonus_end`` by the frame
    count alone, so a resumed run continues them exactly."""
    if end is None:
        return float(start)
    span = max(int(train.total_frames) - int(train.init_random_frames), 1)
    return _ramp(frames, start, end, span, train)


def _ramp(frames: int, start: float, end: float, span: int, train: DictConfig) -> float:
    """Linear from ``start`` at ``init_random_frames`` to ``end`` ``span`` frames later, held
    at either end (the shape of every frame-count schedule above)."""
    progress = min(max((frames - train.init_random_frames) / span, 0.0), 1.0)
    return float(start + (end - start) * progress)


def make_loss(actor, train: DictConfig) -> tuple[DQNLoss, SoftUpdate | HardUpdate]:
    """``DQNLoss`` wired to the agents' keys, plus its target-network updater."""
    loss = DQNLoss(actor, loss_function=train.loss, delay_value=True,
                   double_dqn=bool(train.double_dqn), action_space="categorical")
    loss.set_keys(action=ACTION_KEY, action_value=("agents", "action_value"),
                  value=("agents", "chosen_action_value"),
                  reward=("agents", "train_reward"), done=("agents", "done"),
                  terminated=("agents", "terminated"))
    loss.make_value_estimator(gamma=float(train.gamma))
    if int(train.get("n_step", 1)) > 1:  # the TD target discounts by gamma ** m per transition
        loss.value_estimator.set_keys(steps_to_next_obs=STEPS_KEY)
    if train.target_update == "soft":
        updater = SoftUpdate(loss, tau=float(train.tau))
    else:
        updater = HardUpdate(loss, value_network_update_interval=int(train.hard_update_interval))
    return loss, updater


def is_recurrent(value_net) -> bool:
    return any(isinstance(m, AgentLSTM) for m in value_net.modules())


def sequence_len(train: DictConfig, value_net) -> int:
    """Steps per training sequence: ``train.seq_len`` for a recurrent net, else 1."""
    return int(train.seq_len) if is_recurrent(value_net) else 1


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


def make_replay_buffer(train: DictConfig, scratch_dir: Path | None = None, seq_len: int = 1,
                       burn_in: int = 0):
    """``TensorDictReplayBuffer`` over world-steps (each row holds all N agents).

    With ``seq_len > 1`` a ``SliceSampler`` draws ``batch_size / seq_len`` runs of
    ``burn_in + seq_len`` consecutive steps of one episode (cut where
    ``("collector", "traj_ids")`` changes, so a run never spans two episodes or two collector
    batches); the loop reshapes the sample to ``[batch_size / seq_len, burn_in + seq_len]``
    (see :func:`refresh_recurrent_state`). Stored flags are left as they are (``init_key=None``).
    """
    if train.storage == "memmap":
        storage = LazyMemmapStorage(train.buffer_size,
                                    scratch_dir=str(scratch_dir) if scratch_dir else None)
    else:
        storage = LazyTensorStorage(train.buffer_size)
    batch_size = int(train.batch_size)
    if seq_len > 1:
        sampler = SliceSampler(slice_len=seq_len + burn_in, traj_key=TRAJ_KEY,
                               strict_length=True, init_key=None, truncated_key=None)
        batch_size = batch_size // seq_len * (seq_len + burn_in)
    elif train.sampler == "prioritized":
        from torchrl.data import PrioritizedSampler

        sampler = PrioritizedSampler(train.buffer_size, alpha=0.6, beta=0.4)
    else:
        sampler = RandomSampler()
    return TensorDictReplayBuffer(storage=storage, sampler=sampler, batch_size=batch_size)


def transition_keys(value_net, sequences: bool = False) -> list:
    """The keys one stored transition needs: what the value net reads, now and next, plus the
    action, reward and flags (and the trajectory ids when training on sequences). Everything
    else (the explored map, positions...) stays out."""
    inputs = [k if isinstance(k, tuple) else (k,) for k in value_net.in_keys]
    nxt = [("next", *k) for k in inputs]
    extra = [ACTION_KEY, ("next", "agents", "train_reward"), ("next", "agents", "done"),
             ("next", "agents", "terminated")]
    return list(dict.fromkeys(inputs + nxt + extra + ([TRAJ_KEY] if sequences else [])))


def make_postproc(train: DictConfig, env: DictConfig) -> AgentDone:
    """Per-agent done flags and the TD-target reward (see :class:`AgentDone`); the scenario's
    numbers come from its validated config (``rescue_d2``: the environment's own threshold)."""
    scenario = validate_config(**env_kwargs(env))
    return AgentDone(train.reward_scale, team=train.team_reward, rescue_bonus=train.rescue_bonus,
                     global_weight=train.global_weight, cells=scenario.n_cells,
                     global_scale=scenario.global_scale, partner_bonus=train.partner_bonus,
                     rescuer_bonus=train.rescuer_bonus, strand_penalty=train.strand_penalty,
                     stranded_bonus=train.get("stranded_bonus", 0.0),
                     rescue_d2=scenario.rescue_d2, energy_cost=scenario.energy_cost)


def make_collector(cfg: DictConfig, env, explore_policy, frames: int, primers: tuple, device,
                   postproc: AgentDone):
    """``Collector`` (one env in this process) or ``MultiSyncCollector`` (worker processes).
    Both run ``postproc`` in this process, so the loop can change its bonuses between batches."""
    common = dict(frames_per_batch=int(cfg.train.frames_per_batch), total_frames=frames,
                  postproc=postproc, auto_register_policy_transforms=False)
    if cfg.collector.kind == "sync":
        return Collector(env, explore_policy, device=device, **common)
    factory = functools.partial(make_env, env_kwargs(cfg.env), int(cfg.env.batch), "cpu",
                                None, tuple(primers))
    collector = MultiSyncCollector([factory] * int(cfg.collector.workers), explore_policy,
                                   device="cpu", **common)
    collector.set_seed(int(cfg.seed))
    return collector


__all__ = ["make_env", "make_value_net_from_cfg", "make_policy_from_checkpoint", "make_exploration",
           "epsilon_at", "anneal_at",
           "make_loss", "make_postproc", "make_replay_buffer", "transition_keys",
           "is_recurrent", "sequence_len", "use_sequence_training", "refresh_recurrent_state",
           "make_collector", "env_kwargs", "value_net_primers", "make_qvalue_actor"]
