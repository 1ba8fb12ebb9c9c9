"""QMIX (Rashid et al. 2018) and VDN (Sunehag et al. 2018): TorchRL's ``QMixerLoss`` with a
``QMixer`` / ``VDNMixer`` over the per-UAV Q networks (``algo.body``, parameters shared).

Everything else is the DQN path (:mod:`.dqn`): the recipe's exploration, replay, n-step
returns, target updates and optimiser, so a row differs from the value-based rows in the
method alone. What changes:

| piece       | QMIX / VDN                                                                |
|-------------|---------------------------------------------------------------------------|
| loss        | ``QMixerLoss``: ``(Q_tot(s, a) - y)^2``, ``y = R + gamma^m Q_tot'(s', a')``,      |
|             | ``a'_i = argmax Q_i'`` (target networks)                                      |
| mixer       | ``qmix``: ``QMixer`` (monotonic hypernetwork mixer) reading the global state   |
|             | (:mod:`.state`); ``vdn``: ``VDNMixer``, ``Q_tot = sum_i Q_i``                     |
| team reward | ``R = sum_i train_reward_i`` (the recipe's per-UAV training rewards, n-step)  |
|             | under ``("next", "team_reward")`` ``[*B, 1]``; the world's done flags        |
| stored      | also the global state's inputs (map, positions, energies, health)         |

TorchRL's ``QMixerLoss`` bootstraps with the target network's own greedy actions (no double
Q-learning: ``td.double_dqn`` does not apply) and has no large-margin term: ``td.margin_coef``
(``recipe=guide_margin``) is a term of the DQN family's loss and is not used here, so QMIX / VDN
train on the recipe's observation, exploration and reward alone (no guide actions are stored).
"""

from __future__ import annotations

from tensordict import TensorDictBase
from tensordict.nn import TensorDictModule, TensorDictSequential
from torchrl.modules import QMixer, VDNMixer
from torchrl.objectives.multiagent import QMixerLoss

from ergn_rl.envs.keys import ACTION, ACTION_VALUE, CHOSEN_ACTION_VALUE, TRAIN_REWARD
from ergn_rl.training import builders as B
from ergn_rl.training.algorithms.dqn import DQN
from ergn_rl.training.algorithms.state import STATE, GlobalState, state_dim
from ergn_rl.training.n_step import STEPS_KEY

TEAM_REWARD = "team_reward"
GLOBAL_VALUE = "chosen_action_value"
TEAM_STEPS = "steps_to_next_obs"


def make_mixer(name: str, probe, embed_dim: int, device) -> TensorDictModule:
    """``qmix``: global state -> ``QMixer``; ``vdn``: ``VDNMixer``; reads the per-UAV
    ``("agents", "chosen_action_value")`` ``[*B, N, 1]``, writes ``"chosen_action_value"``
    ``[*B, 1]``."""
    n = probe.n_agents
    if name == "vdn":
        return TensorDictModule(VDNMixer(n_agents=n, device=device),
                                in_keys=[CHOSEN_ACTION_VALUE], out_keys=[GLOBAL_VALUE])
    size = probe.config.size
    mixer = QMixer(state_shape=(state_dim(size, n),), mixing_embed_dim=int(embed_dim),
                   n_agents=n, device=device)
    return TensorDictSequential(
        GlobalState(size, probe.config.energy_norm),
        TensorDictModule(mixer, in_keys=[CHOSEN_ACTION_VALUE, STATE], out_keys=[GLOBAL_VALUE]))


class QMix(DQN):
    """The DQN path with ``QMixerLoss`` (see the module's table)."""

    margin_term = False

    def __init__(self, cfg, probe, device, run_dir) -> None:
        super().__init__(cfg, probe, device, run_dir)
        mixer_keys = [k if isinstance(k, tuple) else (k,) for k in self.mixer.in_keys
                      if k != CHOSEN_ACTION_VALUE]
        extra = [*mixer_keys, *[("next", *k) for k in mixer_keys], ("next", "done"),
                 ("next", "terminated")]
        self.keys = list(dict.fromkeys(self.keys + extra))

    def make_loss(self, probe, fast_kernels: bool) -> tuple:
        td = self.cfg.td
        self.mixer = make_mixer(self.cfg.algo.name, probe,
                                self.cfg.algo.get("mixing_embed_dim", 32), self.device)
        loss = QMixerLoss(self.actor, self.mixer, loss_function=td.loss, delay_value=True,
                          action_space="categorical")
        loss.set_keys(action=ACTION, action_value=ACTION_VALUE, local_value=CHOSEN_ACTION_VALUE,
                      global_value=GLOBAL_VALUE, reward=TEAM_REWARD, done="done",
                      terminated="terminated")
        loss.make_value_estimator(gamma=float(td.gamma))
        if int(td.n_step) > 1:  # the bootstrap is discounted by gamma ** m
            loss.value_estimator.set_keys(steps_to_next_obs=TEAM_STEPS)
        return loss, B.make_target_updater(loss, td)

    def transitions(self, batch: TensorDictBase) -> TensorDictBase:
        """DQN's (n-step) transitions plus the team reward (and the team's step count)."""
        out = super().transitions(batch)
        out.set(("next", TEAM_REWARD), out.get(("next", *TRAIN_REWARD)).sum(-2))
        if int(self.cfg.td.n_step) > 1:  # the same for every UAV of a world
            out.set(TEAM_STEPS, out.get(STEPS_KEY)[..., 0, :])
        return out


__all__ = ["QMix", "make_mixer", "TEAM_REWARD"]
