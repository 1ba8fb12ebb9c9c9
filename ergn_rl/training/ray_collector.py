"""Collection on Ray: ``workers`` remote TorchRL collectors, each stepping its own vectorised
environment, gathered into one batch in this process (the driver) per iteration.

TorchRL's :class:`~torchrl.collectors.distributed.RayCollector` (what
``Collector(..., backend="ray")`` builds) with three changes:

- policy weights (epsilon included: it is a buffer of ``EGreedyModule``) travel through Ray's
  object store (``ray.put``), not through the default ``RayWeightSyncScheme``, which opens an
  unauthenticated ``torch.distributed`` TCPStore on every interface of the driver;
- ``("collector", "traj_ids")`` are made unique across workers (``id * workers + worker``), as
  ``SliceSampler`` needs;
- worker ``i`` seeds torch with ``seed + i`` before it builds its environment, so workers do
  not draw the same worlds and the same exploration noise.

``postproc`` runs in the driver, on the stacked batch, so its fields may change between batches.

Example:
    >>> import functools
    >>> from ergn_rl.envs import make_env
    >>> from ergn_rl.training.ray_collector import make_ray_collector
    >>> factory = functools.partial(make_env, {"size": 8, "uavs": 3}, 2)  # not a lambda
    >>> collector = make_ray_collector(factory, explore_policy, frames_per_batch=40,
    ...                                total_frames=400, workers=2, address=None,
    ...                                postproc=postproc)  # starts Ray on 127.0.0.1
    >>> for batch in collector:                 # [workers, env batch, T]
    ...     ...                                 # learn; change postproc's fields at will
    ...     collector.update_policy_weights_()  # the driver's weights to every worker
    >>> collector.shutdown()                    # and Ray, since make_ray_collector started it
"""

from __future__ import annotations

import contextlib
import copy
import functools
import logging
import os
import signal
import sys
import threading
import warnings
from collections.abc import Callable

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.collectors import Collector
from torchrl.collectors.distributed import RayCollector
from torchrl.collectors.weight_update import WeightUpdaterBase

log = logging.getLogger("ergn_rl")

TRAJ_KEY = ("collector", "traj_ids")
# read by ray when it picks this node's address: "0" makes it 127.0.0.1 (services.py)
_LOCAL_ONLY_ENV = "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"
_shutdown_lock = threading.Lock()


def _ray():
    import ray

    return ray


@contextlib.contextmanager
def _loopback_only():
    """While Ray starts: this node's address is 127.0.0.1, so every Ray server (GCS, raylet,
    workers, agents) listens on loopback only. ``_node_ip_address="127.0.0.1"`` alone is not
    enough: ray 2.61 swaps a loopback address for the machine's routable one."""
    from ray._private import ray_constants

    saved_env, saved_flag = os.environ.get(_LOCAL_ONLY_ENV), ray_constants.ENABLE_RAY_CLUSTER
    os.environ[_LOCAL_ONLY_ENV] = "0"
    ray_constants.ENABLE_RAY_CLUSTER = False
    try:
        yield
    finally:
        ray_constants.ENABLE_RAY_CLUSTER = saved_flag
        if saved_env is None:
            os.environ.pop(_LOCAL_ONLY_ENV, None)
        else:
            os.environ[_LOCAL_ONLY_ENV] = saved_env


@contextlib.contextmanager
def _keep_sigterm_handler():
    """``ray.init`` sets a Python SIGTERM handler (``sys.exit``), then its C++ core installs a
    crash handler over it that aborts the process. Afterwards: the caller's Python handler if it
    had one (the training loop's graceful stop), else Ray's ``sys.exit`` one, so that SIGTERM
    runs ``finally`` blocks and ``atexit`` (``ray.shutdown``)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.getsignal(signal.SIGTERM)
    try:
        yield
    finally:
        handler = old if callable(old) else signal.getsignal(signal.SIGTERM)
        if callable(handler):
            signal.signal(signal.SIGTERM, handler)


def ray_init(address: str | None, num_cpus: int | None = None) -> bool:
    """Start or join Ray; a no-op (returning ``False``) when Ray is already initialised.

    ``address=None`` starts a private instance in this process: this machine's CPUs (or
    ``num_cpus``), every server on 127.0.0.1, no dashboard, no usage stats, Ray's own logging at
    WARNING and worker output left in Ray's session logs (``/tmp/ray/session_latest/logs``).
    ``"auto"`` or ``"host:port"`` joins a running cluster (``ray start``). Returns ``True`` when
    this call started or joined Ray.
    """
    ray = _ray()
    if ray.is_initialized():
        return False
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    common = dict(include_dashboard=False, logging_level=logging.WARNING, log_to_driver=False)
    with _keep_sigterm_handler():
        if address is None:
            with _loopback_only():
                ray.init(address="local", num_cpus=num_cpus, _node_ip_address="127.0.0.1",
                         **common)
        else:
            if num_cpus is not None:
                raise ValueError("num_cpus is for a local instance (address=None); a cluster's "
                                 "CPUs are set by `ray start --num-cpus` on each node")
            common.pop("include_dashboard")  # the cluster's own setting
            ray.init(address=address, **common)
    return True


def ray_shutdown() -> None:
    """Disconnect from Ray; a local instance stops with every process it started (GCS, raylet,
    workers). Idempotent; a call made while another runs (from a signal handler) returns."""
    ray = sys.modules.get("ray")
    if ray is None or not _shutdown_lock.acquire(blocking=False):
        return
    try:
        if ray.is_initialized():
            ray.shutdown()
    finally:
        _shutdown_lock.release()


with warnings.catch_warnings():  # TorchRL 0.14 marks WeightUpdaterBase subclasses deprecated
    warnings.simplefilter("ignore", DeprecationWarning)

    class ObjectStoreWeights(WeightUpdaterBase):
        """Pushes the driver policy's weights (parameters and buffers) to every remote
        collector through one ``ray.put``, and waits until each has loaded them."""

        def __init__(self, policy: torch.nn.Module, device: str | torch.device = "cpu") -> None:
            self._policy = policy
            self._device = torch.device(device)

        def all_worker_ids(self) -> list[int]:
            return list(range(len(self.collector.remote_collectors)))

        def _get_server_weights(self):
            return _ray().put(TensorDict.from_module(self._policy).data.to(self._device))

        def _maybe_map_weights(self, server_weights):
            if isinstance(server_weights, torch.nn.Module):
                server_weights = TensorDict.from_module(server_weights).data
            if isinstance(server_weights, TensorDictBase):
                server_weights = _ray().put(server_weights.to(self._device))
            return server_weights

        def _sync_weights_with_worker(self, *, worker_id=None, server_weights=None):
            self._pending.append(
                self.collector.remote_collectors[worker_id].update_policy_weights_.remote(
                    server_weights))

        def push_weights(self, policy_or_weights=None, worker_ids=None) -> None:
            self._pending = []
            super().push_weights(policy_or_weights=policy_or_weights, worker_ids=worker_ids)
            _ray().get(self._pending)
            self._pending = []


class ErgnRayCollector(RayCollector):
    """``RayCollector`` in sync mode yielding ``[workers, env batch, T]`` with unique trajectory
    ids; ``shutdown()`` also stops Ray when :func:`make_ray_collector` started it."""

    owns_ray: bool = False

    def _sync_iterator(self):
        for batch in super()._sync_iterator():
            yield unique_traj_ids(batch)

    def shutdown(self, timeout: float | None = None, shutdown_ray: bool = False) -> None:
        super().shutdown(timeout=timeout, shutdown_ray=False)
        if shutdown_ray or self.owns_ray:
            ray_shutdown()


def unique_traj_ids(batch: TensorDictBase) -> TensorDictBase:
    """``[W, ...]`` batch: worker ``w``'s trajectory ``i`` becomes ``i * W + w`` (each worker
    numbers its own from 0; ``-1``, no trajectory, stays)."""
    if TRAJ_KEY not in batch.keys(include_nested=True):
        return batch
    ids = batch.get(TRAJ_KEY)
    workers = ids.shape[0]
    worker = torch.arange(workers, device=ids.device).view(-1, *([1] * (ids.dim() - 1)))
    batch.set(TRAJ_KEY, torch.where(ids >= 0, ids * workers + worker, ids))
    return batch


def _seeded_env(env_factory: Callable, seed: int):
    """Runs in a worker: seed torch's generator there (exploration, envs seeded from it), then
    build the environment."""
    torch.manual_seed(seed)
    return env_factory()


def _on_device(module: torch.nn.Module, device: torch.device) -> bool:
    tensors = [*module.parameters(), *module.buffers()]
    return all(t.device == device for t in tensors)


def _check_cpus(workers: int, local: bool) -> None:
    cpus = _ray().cluster_resources().get("CPU", 0)
    if cpus >= workers:
        return
    message = (f"collector.workers={workers} remote collectors need one CPU each, but Ray has "
               f"{cpus:g}")
    if local:
        raise ValueError(f"invalid config: {message}; lower collector.workers")
    log.warning("%s: the others wait until nodes join", message)


def make_ray_collector(env_factory: Callable, policy: torch.nn.Module, *, frames_per_batch: int,
                       total_frames: int, workers: int, address: str | None,
                       postproc: Callable | None = None, device: str | torch.device = "cpu",
                       seed: int | None = None) -> ErgnRayCollector:
    """``workers`` remote collectors (one CPU each), each with ``env_factory()`` (an importable
    callable: a ``functools.partial``, not a lambda) and a copy of ``policy`` on ``device``.

    Each batch stacks ``frames_per_batch / workers`` world-steps from every worker:
    ``[workers, env batch, T]``, as ``MultiSyncCollector`` does. ``postproc`` runs here, in the
    driver. Call ``collector.update_policy_weights_()`` after each batch to send this process's
    ``policy`` weights (epsilon included) to all workers. ``address``: see :func:`ray_init`
    (Ray is started or joined here if it is not running). ``seed``: worker ``i`` gets
    ``seed + i`` (``None``: drawn from torch's generator here).
    """
    if workers < 1:
        raise ValueError(f"invalid config: collector.workers={workers} must be >= 1")
    started = ray_init(address)
    try:
        _check_cpus(workers, local=address is None)
        collector = _build(env_factory, policy, int(frames_per_batch), int(total_frames),
                           workers, postproc, torch.device(device), seed)
    except BaseException:
        if started:
            ray_shutdown()
        raise
    collector.owns_ray = started
    return collector


def _build(env_factory, policy, frames_per_batch, total_frames, workers, postproc, device,
           seed) -> ErgnRayCollector:
    base = int(torch.randint(0, 2**31 - workers, ()).item()) if seed is None else int(seed)
    factories = [functools.partial(_seeded_env, env_factory, base + i) for i in range(workers)]
    shipped = policy if _on_device(policy, device) else copy.deepcopy(policy).to(device)
    collector = ErgnRayCollector(
        factories, shipped, frames_per_batch=frames_per_batch, total_frames=total_frames,
        device=device, postproc=postproc, sync=True, collector_class=Collector,
        collector_kwargs={"auto_register_policy_transforms": False},
        remote_configs={"num_cpus": 1},
        weight_updater=functools.partial(ObjectStoreWeights, policy, device))
    collector.set_seed(base)
    return collector

__all__ = ["ray_init", "ray_shutdown", "make_ray_collector", "ErgnRayCollector",
           "ObjectStoreWeights", "unique_traj_ids"]
