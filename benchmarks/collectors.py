"""Collection throughput: world-steps per second of the ``sync`` collector against the Ray
collector, side by side, on the same total number of worlds.

- ``sync``: ``torchrl.collectors.Collector`` in this process over one env of ``B`` worlds;
- ``ray``: :func:`ergn_rl.training.ray_collector.make_ray_collector`, ``W`` remote collectors
  (one CPU each) of ``B / W`` worlds each, on a local Ray instance.

Both act with the same DGN epsilon-greedy policy (paper widths) on the paper scenario (L = 30,
N = 10). ``sync`` runs once per ``--threads`` value (torch intra-op threads in this process);
each Ray worker has one thread (Ray sets ``OMP_NUM_THREADS`` to its one CPU). Start-up (Ray,
workers) is timed apart; throughput counts ``--batches`` batches after a warm-up batch, the best
and the median of ``--repeats`` runs (the machine may be shared).

    .venv/bin/python benchmarks/collectors.py                        # B = 32, W = 2, T = 25
    .venv/bin/python benchmarks/collectors.py --worlds 64 --workers 4 --steps 50 --threads 4
    .venv/bin/python benchmarks/collectors.py --smoke    # seconds: 2 worlds, 1 Ray worker
"""

from __future__ import annotations

import argparse
import functools
import statistics
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from ergn_rl.envs import make_env  # noqa: E402
from ergn_rl.policies import make_qvalue_actor, make_value_network  # noqa: E402

PAPER = {"size": 30, "uavs": 10}


def make_policy():
    from tensordict.nn import TensorDictSequential
    from torchrl.modules import EGreedyModule

    probe = make_env(PAPER, 1)
    spec = probe.full_action_spec_unbatched
    actor = make_qvalue_actor(make_value_network("dgn", probe.base_env.obs_dim), spec)
    egreedy = EGreedyModule(spec, eps_init=0.1, eps_end=0.1, annealing_num_steps=1,
                            action_key=("agents", "action"))
    return TensorDictSequential(actor, egreedy)


def rates(collector, batches: int, repeats: int) -> list[float]:
    """World-steps per second over ``batches`` batches, ``repeats`` times (one warm-up first)."""
    it = iter(collector)
    next(it)
    out = []
    for _ in range(repeats):
        t0, frames = time.perf_counter(), 0
        for _ in range(batches):
            frames += next(it).numel()
            if hasattr(collector, "remote_collectors"):
                collector.update_policy_weights_()  # as the loop does after each batch
        out.append(frames / (time.perf_counter() - t0))
    it.close()
    return out


def bench_sync(args, policy, threads: int) -> tuple[float, list[float]]:
    from torchrl.collectors import Collector

    torch.set_num_threads(threads)
    t0 = time.perf_counter()
    env = make_env(PAPER, args.worlds, seed=0)
    collector = Collector(env, policy, frames_per_batch=args.worlds * args.steps,
                          total_frames=10**12, auto_register_policy_transforms=False)
    start = time.perf_counter() - t0
    try:
        return start, rates(collector, args.batches, args.repeats)
    finally:
        collector.shutdown()


def bench_ray(args, policy) -> tuple[float, list[float]]:
    from ergn_rl.training.ray_collector import make_ray_collector, ray_shutdown

    t0 = time.perf_counter()
    factory = functools.partial(make_env, PAPER, args.worlds // args.workers)
    collector = make_ray_collector(factory, policy, frames_per_batch=args.worlds * args.steps,
                                   total_frames=10**12, workers=args.workers, address=None,
                                   seed=0)
    start = time.perf_counter() - t0
    try:
        return start, rates(collector, args.batches, args.repeats)
    finally:
        collector.shutdown()
        ray_shutdown()


#: ``--smoke``: both collectors, one batch of 2 worlds x 5 steps
SMOKE = dict(worlds=2, workers=1, steps=5, batches=1, repeats=1, threads=[1])


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--worlds", type=int, default=32, help="B: worlds in all")
    parser.add_argument("--workers", type=int, default=2, help="W: Ray remote collectors")
    parser.add_argument("--steps", type=int, default=25, help="T: steps per world per batch")
    parser.add_argument("--batches", type=int, default=4, help="timed batches per repeat")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--threads", type=int, nargs="+", default=[1, 2],
                        help="torch threads of the sync collector, one row each")
    parser.add_argument("--smoke", action="store_true",
                        help="a seconds-long run: 2 worlds, 1 Ray worker, one batch")
    args = parser.parse_args(argv)
    if args.smoke:
        vars(args).update(SMOKE)
    if args.worlds % args.workers:
        parser.error("--worlds must be a multiple of --workers")
    return args


def main(argv=None) -> None:
    args = parse_args(argv)
    torch.manual_seed(0)
    policy = make_policy()
    rows = [(f"sync 1 x {args.worlds}", f"{n} in-process", *bench_sync(args, policy, n))
            for n in args.threads]
    rows.append((f"ray  {args.workers} x {args.worlds // args.workers}", "1 per worker",
                 *bench_ray(args, policy)))
    print(f"paper scenario (L=30, N=10), DGN epsilon-greedy, {args.steps} steps per world per "
          f"batch, {args.batches} batches x {args.repeats} repeats")
    print(f"{'collector':<14}{'threads':<15}{'start s':>8}{'best w-steps/s':>16}{'median':>8}")
    for name, threads, start, runs in rows:
        print(f"{name:<14}{threads:<15}{start:>8.1f}{max(runs):>16.0f}"
              f"{statistics.median(runs):>8.0f}")


if __name__ == "__main__":
    main()
