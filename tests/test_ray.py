"""Collection on a local Ray instance (``ergn_rl.training.ray_collector``): batches, the driver's
postproc, weight sync, loopback-only servers, and no Ray process left after SIGTERM."""

from __future__ import annotations

import functools
import ipaddress
import os
import select
import signal
import socket
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
import torch

ray = pytest.importorskip("ray")
psutil = pytest.importorskip("psutil")  # ray ships one (ray/thirdparty_files) if none is installed

from tensordict.nn import TensorDictSequential  # noqa: E402
from torchrl.modules import EGreedyModule  # noqa: E402

from ergn_rl.envs import make_env  # noqa: E402
from ergn_rl.policies import make_qvalue_actor, make_value_network  # noqa: E402
from ergn_rl.training.ray_collector import (  # noqa: E402
    make_ray_collector,
    ray_init,
    ray_shutdown,
    unique_traj_ids,
)

ROOT = Path(__file__).resolve().parents[1]
# one local Ray instance at a time: every Ray test runs on the same xdist worker
# (`make test` runs pytest with --dist loadgroup)
pytestmark = pytest.mark.xdist_group("ray")
SCENARIO = {"size": 8, "uavs": 3}
WORKERS, WORLDS, T = 2, 2, 10  # frames_per_batch = WORKERS * WORLDS * T


def tiny_policy():
    """``(explore_policy, value_net, egreedy)``: DGN + QValueActor + epsilon-greedy (eps 0)."""
    probe = make_env(SCENARIO, 1)
    spec = probe.full_action_spec_unbatched
    value_net = make_value_network("dgn", probe.base_env.obs_dim, hidden=16, q_hidden=(16,))
    egreedy = EGreedyModule(spec, eps_init=0.0, eps_end=0.0, annealing_num_steps=1,
                            action_key=("agents", "action"))
    return TensorDictSequential(make_qvalue_actor(value_net, spec), egreedy), value_net, egreedy


class MarkBatch:
    """A postproc that records the process it runs in and writes its ``value`` to ``"mark"``."""

    def __init__(self) -> None:
        self.value, self.pids = 0.0, set()

    def __call__(self, td):
        self.pids.add(os.getpid())
        td.set("mark", torch.full(td.shape, self.value))
        return td


def take(collector, n: int = 1) -> list:
    it = iter(collector)
    try:
        return [next(it) for _ in range(n)]
    finally:
        it.close()


def ray_pids(root: int) -> dict[int, float]:
    """``{pid: create_time}`` of ``root`` and its descendants (the driver and its instance)."""
    procs = [psutil.Process(root), *psutil.Process(root).children(recursive=True)]
    return {p.pid: p.create_time() for p in procs}


def listening(pid: int) -> list:
    """The local addresses ``pid`` accepts connections or datagrams on (TCP listening sockets,
    unconnected UDP sockets)."""
    proc = psutil.Process(pid)
    conns = getattr(proc, "net_connections", proc.connections)(kind="inet")
    return [c.laddr for c in conns if c.status == psutil.CONN_LISTEN
            or (c.type == socket.SOCK_DGRAM and not c.raddr)]


def is_loopback(ip: str) -> bool:
    addr = ipaddress.ip_address(ip.split("%")[0])
    mapped = getattr(addr, "ipv4_mapped", None)
    return (mapped or addr).is_loopback


def test_unique_traj_ids():
    from tensordict import TensorDict

    ids = torch.tensor([[[0, 0, 1], [2, -1, 3]], [[0, 1, 1], [2, 2, 3]]])
    td = unique_traj_ids(TensorDict({"collector": {"traj_ids": ids}}, [2, 2, 3]))
    out = td["collector", "traj_ids"]
    assert out[0].tolist() == [[0, 0, 2], [4, -1, 6]] and out[1].tolist() == [[1, 3, 3], [5, 5, 7]]


def test_local_collection():
    """One local instance, 2 workers: batches, the driver's postproc, weight sync (epsilon
    included), loopback-only servers; then shutdown stops Ray. (One test, so that pytest-xdist
    cannot start a second instance for a part of it.)"""
    policy, value_net, egreedy = tiny_policy()
    postproc = MarkBatch()
    factory = functools.partial(make_env, SCENARIO, WORLDS)
    collector = make_ray_collector(factory, policy, frames_per_batch=WORKERS * WORLDS * T,
                                   total_frames=10**9, workers=WORKERS, address=None,
                                   postproc=postproc, seed=0)
    try:
        assert ray_init(None) is False  # already running: a no-op
        with pytest.raises(ValueError, match="collector.workers=99"):  # more than the CPUs
            make_ray_collector(factory, policy, frames_per_batch=99 * WORLDS, total_frames=1,
                               workers=99, address=None)
        check_batch(take(collector)[0])
        check_postproc(collector, postproc)
        check_weights(collector, value_net, egreedy)
        check_loopback_only(os.getpid())
    finally:
        collector.shutdown()
    assert not ray.is_initialized()  # make_ray_collector started Ray, so shutdown stopped it
    ray_shutdown()  # a second call is harmless


def check_batch(batch) -> None:
    assert batch.batch_size == (WORKERS, WORLDS, T)
    n = SCENARIO["uavs"]
    assert batch["agents", "action"].shape == (WORKERS, WORLDS, T, n)
    assert batch["agents", "action_value"].shape == (WORKERS, WORLDS, T, n, 5)
    assert batch["agents", "chosen_action_value"].shape == (WORKERS, WORLDS, T, n, 1)
    assert batch["next", "agents", "reward"].shape == (WORKERS, WORLDS, T, n, 1)
    assert batch["next", "agents", "episode_reward"].shape == (WORKERS, WORLDS, T, n, 1)
    assert batch["next", "done"].shape == (WORKERS, WORLDS, T, 1)
    ids = batch["collector", "traj_ids"]
    assert not set(ids[0].unique().tolist()) & set(ids[1].unique().tolist())
    obs = batch["agents", "observation"]
    assert not torch.equal(obs[0], obs[1])  # the workers were seeded apart


def check_postproc(collector, postproc: MarkBatch) -> None:
    for value in (3.0, 7.0):  # changed between batches, as the loop does
        postproc.value = value
        (batch,) = take(collector)
        assert (batch["mark"] == value).all()
    assert postproc.pids == {os.getpid()}


def check_weights(collector, value_net, egreedy) -> None:
    """The workers' Q-values are the driver's network's, before and after it changes; epsilon
    set in the driver reaches them too."""

    def q_values(batch):
        acting = batch["agents", "action_value"].reshape(-1, SCENARIO["uavs"], 5)
        flat = batch.reshape(-1).select(*value_net.in_keys).clone()
        with torch.no_grad():
            return acting, value_net(flat)["agents", "action_value"]

    torch.testing.assert_close(*q_values(take(collector)[0]))
    with torch.no_grad():
        for p in value_net.parameters():
            p.add_(0.25 * torch.randn_like(p))
    collector.update_policy_weights_()
    after = take(collector)[0]
    torch.testing.assert_close(*q_values(after))

    def greedy_share(batch):
        acts = batch["agents", "action"]
        return (batch["agents", "action_value"].argmax(-1) == acts).float().mean().item()

    assert greedy_share(after) == 1.0
    egreedy.eps.fill_(1.0)  # a buffer of EGreedyModule: it travels with the weights
    collector.update_policy_weights_()
    assert greedy_share(take(collector)[0]) < 0.6
    egreedy.eps.fill_(0.0)
    collector.update_policy_weights_()
    assert greedy_share(take(collector)[0]) == 1.0


def check_loopback_only(driver: int) -> dict[int, float]:
    """No process of the driver's Ray instance listens on a non-loopback address; returns the
    instance's ``{pid: create_time}``."""
    pids = ray_pids(driver)
    names = [psutil.Process(p).name() for p in pids]
    assert "raylet" in names and "gcs_server" in names, names
    assert sum(n.startswith("ray::") for n in names) >= WORKERS, names
    addresses = [a for pid in pids for a in listening(pid)]
    assert len(addresses) >= 4  # GCS, raylet, driver, workers
    assert [a for a in addresses if not is_loopback(a.ip)] == []
    return pids


DRIVER = textwrap.dedent("""
    import functools, signal, sys
    sys.path.insert(0, {root!r})
    from tests.test_ray import SCENARIO, WORKERS, WORLDS, T, tiny_policy
    from ergn_rl.envs import make_env
    from ergn_rl.training.ray_collector import make_ray_collector

    stop = []
    if {graceful!r}:  # the loop's GracefulStop: a flag, checked after each batch
        signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
    policy = tiny_policy()[0]
    collector = make_ray_collector(functools.partial(make_env, SCENARIO, WORLDS), policy,
                                   frames_per_batch=WORKERS * WORLDS * T, total_frames=10**9,
                                   workers=WORKERS, address=None)
    for i, batch in enumerate(collector):
        if i == 0:
            print("READY", flush=True)
        if stop:
            break
        collector.update_policy_weights_()
    collector.shutdown()
    print("STOPPED", flush=True)
""")


def wait_for_line(proc, text: str, timeout: float, err: Path) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        ready, _, _ = select.select([proc.stdout], [], [], 1.0)
        if ready:
            line = proc.stdout.readline()
            if text in line:
                return
            if not line and proc.poll() is not None:
                break
    proc.kill()
    raise AssertionError(f"no {text!r} from the driver:\n{err.read_text()[-3000:]}")


def alive(pids: dict[int, float]) -> list[int]:
    left = []
    for pid, created in pids.items():
        try:
            proc = psutil.Process(pid)
            if proc.create_time() == created and proc.status() != psutil.STATUS_ZOMBIE:
                left.append(pid)
        except psutil.NoSuchProcess:
            pass
    return left


@pytest.mark.parametrize("graceful", [True, False], ids=["flag_handler", "no_handler"])
def test_sigterm_leaves_no_ray_process(tmp_path, graceful):
    """While a driver collects, its instance listens on loopback only. SIGTERM mid-run: the
    driver's flag handler (kept by ``ray_init``) ends the loop, or with no handler of its own
    Ray's ``sys.exit`` one ends the driver; either way no Ray process is left."""
    script = tmp_path / "driver.py"
    script.write_text(DRIVER.format(root=str(ROOT), graceful=graceful))
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    err = tmp_path / "stderr.txt"
    with err.open("w") as err_file:
        proc = subprocess.Popen([sys.executable, str(script)], cwd=tmp_path, env=env, text=True,
                                stdout=subprocess.PIPE, stderr=err_file)
    try:
        wait_for_line(proc, "READY", timeout=300, err=err)  # Ray starts slowly on a busy machine
        pids = check_loopback_only(proc.pid)
        proc.send_signal(signal.SIGTERM)
        out = proc.communicate(timeout=60)[0]
    finally:
        if proc.poll() is None:
            proc.kill()
    if graceful:
        assert proc.returncode == 0 and "STOPPED" in out, err.read_text()[-3000:]
    else:  # Ray's handler, re-armed by ray_init: sys.exit(15), then atexit's ray.shutdown
        assert proc.returncode == signal.SIGTERM, err.read_text()[-3000:]
    deadline = time.monotonic() + 60  # a busy machine (CI beside training runs) needed > 20 s
    while alive(pids) and time.monotonic() < deadline:
        time.sleep(0.2)
    left = {p: psutil.Process(p).name() for p in alive(pids)}
    assert not left, f"Ray processes left after SIGTERM: {left}"
