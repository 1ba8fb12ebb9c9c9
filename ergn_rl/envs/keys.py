"""The tensordict key names and the action enum, in one place: every other module of ergn_rl
imports them from here (``from ergn_rl.envs.keys import OBSERVATION, Action``).

| name                  | key                                   | shape, dtype               |
|-----------------------|---------------------------------------|----------------------------|
| ``OBSERVATION``         | ``("agents", "observation")``           | [*B, N, obs_dim] float32   |
| ``ADJACENCY``           | ``("agents", "adjacency")``             | [*B, N, N] bool            |
| ``STATUS``              | ``("agents", "status")``                | [*B, N] bool (healthy)     |
| ``ENERGY``              | ``("agents", "energy")``                | [*B, N] int64              |
| ``POSITION``            | ``("agents", "position")``              | [*B, N, 2] int64 (x, y)    |
| ``LOST``                | ``("agents", "lost")``                  | [*B, N] bool (loss_prob)   |
| ``LINK_UP``             | ``("agents", "link_up")``               | [*B, N, N] bool (link_drop)|
| ``BREAKDOWN_DRAW``      | ``("agents", "breakdown_draw")``        | [*B, N] bool (fault_rate)  |
| ``LOSS_DRAW``           | ``("agents", "loss_draw")``             | [*B, N] bool (loss_prob)   |
| ``ACTION``              | ``("agents", "action")``                | [*B, N] int64              |
| ``REWARD``              | ``("agents", "reward")``                | [*B, N, 1] float32         |
| ``ACTION_VALUE``        | ``("agents", "action_value")``          | [*B, N, 5] float32         |
| ``CHOSEN_ACTION_VALUE`` | ``("agents", "chosen_action_value")``   | [*B, N, 1] float32         |
| ``TRAIN_REWARD``        | ``("agents", "train_reward")``          | [*B, N, 1] (TD target)     |
| ``AGENT_DONE``          | ``("agents", "done")``                  | [*B, N, 1] bool            |
| ``AGENT_TERMINATED``    | ``("agents", "terminated")``            | [*B, N, 1] bool            |
| ``EPISODE_RETURN``      | ``("agents", "episode_reward")``        | [*B, N, 1] (RewardSum)     |
| ``RECURRENT_STATE_H/C`` | ``("agents", "recurrent_state_h/c")``   | [*B, N, layers, H]         |
| ``IS_INIT``             | ``"is_init"``                           | [*B, 1] bool (InitTracker) |
| ``TRAJ_IDS``            | ``("collector", "traj_ids")``           | [*B] int64                 |
"""

from __future__ import annotations

from enum import IntEnum

GROUP = "agents"
OBSERVATION = (GROUP, "observation")
ADJACENCY = (GROUP, "adjacency")
STATUS = (GROUP, "status")
ENERGY = (GROUP, "energy")
POSITION = (GROUP, "position")
LOST = (GROUP, "lost")  # the fault processes' keys: only when the process is on
LINK_UP = (GROUP, "link_up")
BREAKDOWN_DRAW = (GROUP, "breakdown_draw")
LOSS_DRAW = (GROUP, "loss_draw")
ACTION = (GROUP, "action")
REWARD = (GROUP, "reward")
ACTION_VALUE = (GROUP, "action_value")
CHOSEN_ACTION_VALUE = (GROUP, "chosen_action_value")
TRAIN_REWARD = (GROUP, "train_reward")
AGENT_DONE = (GROUP, "done")
AGENT_TERMINATED = (GROUP, "terminated")
EPISODE_RETURN = (GROUP, "episode_reward")
RECURRENT_STATE_H = (GROUP, "recurrent_state_h")
RECURRENT_STATE_C = (GROUP, "recurrent_state_c")
IS_INIT = "is_init"
TRAJ_IDS = ("collector", "traj_ids")


class Action(IntEnum):
    """The five moves, in the environment's order (north is ``y + 1``)."""

    FORWARD = 0   # y + 1
    BACKWARD = 1  # y - 1
    LEFT = 2      # x - 1
    RIGHT = 3     # x + 1
    HOVER = 4


NUM_ACTIONS = len(Action)
