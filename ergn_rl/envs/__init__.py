"""The vectorised multi-UAV ground-exploration environment and its rendering.

``UAVExplorationEnv`` implements the rules of ``docs/environment.md``; ``make_env`` adds the
transforms every pipeline uses; ``keys`` names every tensordict entry; ``save_gif`` writes
rendered frames. This package imports nothing else from ``ergn_rl``.
"""

from .config import EnvConfig, observation_dim, observation_layout, validate_config
from .factory import make_env, scenario_fields
from .keys import NUM_ACTIONS, Action
from .render import render_frame, save_gif
from .uav_env import UAVExplorationEnv

__all__ = [
    "UAVExplorationEnv",
    "make_env",
    "scenario_fields",
    "Action",
    "NUM_ACTIONS",
    "save_gif",
    "render_frame",
    "EnvConfig",
    "validate_config",
    "observation_dim",
    "observation_layout",
]
