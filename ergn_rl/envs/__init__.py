"""The vectorised multi-UAV ground-exploration environment and its rendering.

``UAVExplorationEnv`` follows ``../shared/SCENARIO.md``; ``save_gif`` writes rendered frames.
This package imports nothing else from ``ergn_rl``.
"""

from .config import EnvConfig, observation_dim, validate_config
from .render import render_frame, save_gif
from .uav_env import UAVExplorationEnv

__all__ = [
    "UAVExplorationEnv",
    "save_gif",
    "render_frame",
    "EnvConfig",
    "validate_config",
    "observation_dim",
]
