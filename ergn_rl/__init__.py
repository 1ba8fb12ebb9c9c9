"""ergn_rl: Error-Resilient Graph Networks for fault-tolerant multi-UAV exploration on TorchRL.

Layout, bottom to top (imports point down only):

- ``ergn_rl.envs``        the vectorised UAV world (TorchRL ``EnvBase``), ``make_env``, the keys
- ``ergn_rl.modules``     reusable TensorDictModules: encoder, rescue mask, attention, LSTM, Q head
- ``ergn_rl.policies``    the variant factory, scripted baselines, checkpoints, ``load_policy``
- ``ergn_rl.config``      the Hydra configs' location, the one table of field rules, CLI errors
- ``ergn_rl.evaluation``  one greedy rollout, metrics of its trajectory, statistics, plots
- ``ergn_rl.training``    reward shaping, the DQN pieces from TorchRL, the training loop
- ``ergn_rl.train`` / ``evaluate`` / ``select`` / ``report`` / ``export``   thin entry points

    >>> from ergn_rl import load_policy
    >>> policy, env = load_policy("run_dir/checkpoints/best.pt", batch_size=[16], uavs=20)
"""

from ergn_rl.policies.loader import load_policy

__version__ = "0.2.0"
__all__ = ["load_policy", "__version__"]
