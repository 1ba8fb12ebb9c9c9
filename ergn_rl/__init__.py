"""ergn_rl: Error-Resilient Graph Networks for fault-tolerant multi-UAV exploration on TorchRL.

Layout (each its own place):

- ``ergn_rl.envs``      the vectorised UAV exploration world (TorchRL ``EnvBase``) and rendering
- ``ergn_rl.modules``   reusable TensorDictModules: encoder, rescue mask, attention, LSTM, Q head
- ``ergn_rl.policies``  the variant factory (dqn, dgn, ergn, ergn_lstm) and scripted baselines
- ``ergn_rl.training``  the DQN training loop pieces (collector, buffer, loss, checkpoints, logging)
- ``ergn_rl.train`` / ``ergn_rl.evaluate`` / ``ergn_rl.report``   thin Hydra entry points
"""

__version__ = "0.1.0"
