"""Scripted baselines that bracket the learned policies: ``random`` from below, ``frontier``
(a full view of the map) from above, and ``local_frontier`` (the same idea with only what each
UAV could know under the communication model) in between. All are TensorDictModules over the
environment's keys, so ``python -m ergn_rl.evaluate algo=frontier`` runs them through the same
evaluation as a checkpoint, and users can compare their own agents against them.

| policy           | class                        | reads                                     |
|------------------|------------------------------|-------------------------------------------|
| ``random``       | :class:`RandomPolicy`        | ``("agents", "status")``                  |
| ``frontier``     | :class:`FrontierExplorer`    | position, status, ``"explored"``          |
| ``local_frontier`` | :class:`LocalFrontierExplorer` | position, status, adjacency, ``"is_init"`` |

Each writes ``("agents", "action")`` long ``[*B, N]``.
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase

from ergn_rl.policies.frontier import FrontierExplorer, ReferenceFrontierExplorer
from ergn_rl.policies.grid import ACTION, STATUS, move_towards
from ergn_rl.policies.local_frontier import LocalFrontierExplorer

__all__ = ["SCRIPTED", "FrontierExplorer", "LocalFrontierExplorer", "RandomPolicy",
           "ReferenceFrontierExplorer", "make_scripted_policy", "move_towards"]


class RandomPolicy(TensorDictModuleBase):
    """Uniformly random actions (seeded), shaped like ``("agents", "status")``."""

    in_keys = [STATUS]
    out_keys = [ACTION]

    def __init__(self, seed: int = 0, n_actions: int = 5) -> None:
        super().__init__()
        self.n_actions = n_actions
        self.generator = torch.Generator().manual_seed(seed)

    def forward(self, td: TensorDictBase) -> TensorDictBase:
        status = td.get(STATUS)
        action = torch.randint(self.n_actions, status.shape, generator=self.generator)
        td.set(ACTION, action.to(status.device))
        return td


SCRIPTED = {"random": RandomPolicy, "frontier": FrontierExplorer,
            "local_frontier": LocalFrontierExplorer}


def make_scripted_policy(name: str, env=None, seed: int = 0) -> TensorDictModuleBase:
    """``"random"``, ``"frontier"`` or ``"local_frontier"`` -> a TensorDictModule writing
    ``("agents", "action")``. ``env`` (a :class:`~ergn_rl.envs.UAVExplorationEnv`, or a
    TransformedEnv around one) gives ``local_frontier`` its comm range and explore radius."""
    if name not in SCRIPTED:
        raise ValueError(f"invalid config: algo={name!r}; scripted policies: {', '.join(SCRIPTED)}")
    if name == "random":
        return RandomPolicy(seed)
    if name == "local_frontier":
        return LocalFrontierExplorer.from_env(env)
    return FrontierExplorer()
