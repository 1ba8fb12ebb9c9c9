"""Throughput of the UAV exploration environment: agent-steps per second with random actions.

Three ways of stepping B worlds of N UAVs (the class defaults of docs/environment.md, N = 10):

- ``torchrl step``: ``env.step_and_maybe_reset`` with actions drawn beforehand (what a collector
  does each step, finished worlds restarted by the ``"_reset"`` mechanism);
- ``torchrl rand_step``: ``env.rand_step`` then ``env.step_mdp`` (actions from the spec);
- ``raw``: ``env._raw_step`` on flat tensors, no TorchRL wrapper (and a full reset every
  ``max_steps`` steps), to show the wrapper's overhead.

Each row runs a few short repeats and reports the best and the median (the machine is shared:
the median shows interference, the best is the figure to compare).

    .venv/bin/python benchmarks/env_throughput.py                 # B = 1, 64, 1024, 8192
    .venv/bin/python benchmarks/env_throughput.py --batch 1024 --threads 1 --seconds 2
    .venv/bin/python benchmarks/env_throughput.py --batch 1024 --profile   # top ops of a step
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from ergn_rl.envs import UAVExplorationEnv  # noqa: E402


def _steps_for(batch: int, seconds: float, per_step_guess: float) -> int:
    return max(20, int(seconds / max(per_step_guess, 1e-6)))


def bench_torchrl_step(env, steps, gen):
    td = env.reset()
    acts = torch.randint(0, 5, (64, *env.batch_size, env.n_agents), generator=gen)
    t0 = time.perf_counter()
    for i in range(steps):
        td["agents", "action"] = acts[i % 64]
        _, td = env.step_and_maybe_reset(td)
    return time.perf_counter() - t0


def bench_rand_step(env, steps, gen):
    td = env.reset()
    t0 = time.perf_counter()
    for _ in range(steps):
        td = env.step_mdp(env.rand_step(td))
    return time.perf_counter() - t0


def bench_raw(env, steps, gen):
    env.reset()
    w, n = env._W, env.n_agents
    acts = torch.randint(0, 5, (64, w * n), generator=gen)
    horizon = env.config.max_steps
    t0 = time.perf_counter()
    for i in range(steps):
        env._raw_step(acts[i % 64])
        if (i + 1) % horizon == 0:
            env._reset_worlds(None, None, None)
    return time.perf_counter() - t0


MODES = {"torchrl step": bench_torchrl_step, "torchrl rand_step": bench_rand_step,
         "raw": bench_raw}


def profile(batch, gen, steps=20, sense_radius=5, beacon_radius=0):
    """Self CPU time per step of the ops of the raw step, largest first."""
    from torch.profiler import ProfilerActivity
    from torch.profiler import profile as torch_profile

    env = UAVExplorationEnv(batch_size=[batch], seed=0, sense_radius=sense_radius,
                            beacon_radius=beacon_radius)
    env.reset()
    acts = torch.randint(0, 5, (steps, batch * env.n_agents), generator=gen)
    for i in range(5):
        env._raw_step(acts[i])
    with torch_profile(activities=[ProfilerActivity.CPU], record_shapes=True) as prof:
        for i in range(steps):
            env._raw_step(acts[i])
    rows = sorted(prof.key_averages(group_by_input_shape=True),
                  key=lambda e: -e.self_cpu_time_total)
    total = sum(e.self_cpu_time_total for e in rows) / steps
    print(f"B={batch}: {total / 1e3:.3f} ms of op time per raw step (profiler on)")
    for e in rows[:25]:
        print(f"{e.self_cpu_time_total / steps:9.1f} us {e.count // steps:3d}x {e.key:20s} "
              f"{str(e.input_shapes)[:70]}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--batch", type=int, nargs="*", default=[1, 64, 1024, 8192])
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--seconds", type=float, default=1.0, help="per repeat")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--modes", nargs="*", default=list(MODES))
    ap.add_argument("--sense-radius", type=int, default=5,
                    help="0 disables the frontier features (and their bookkeeping)")
    ap.add_argument("--beacon-radius", type=int, default=0,
                    help="> 0 adds the 6 beacon features (conf/env/paper.yaml: 15)")
    ap.add_argument("--profile", action="store_true",
                    help="print the most expensive ops of the raw step (first --batch)")
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    gen = torch.Generator().manual_seed(0)
    obs_dim = UAVExplorationEnv.observation_dim(beacon_radius=args.beacon_radius)
    print(f"torch {torch.__version__}, threads {torch.get_num_threads()}, defaults "
          f"(L=30, N=10, obs_dim={obs_dim}), "
          f"sense_radius={args.sense_radius}, beacon_radius={args.beacon_radius}")
    if args.profile:
        profile(args.batch[0], gen, sense_radius=args.sense_radius,
                beacon_radius=args.beacon_radius)
        return
    print(f"{'B':>6} {'mode':18} {'ms/step best':>12} {'agent-steps/s best':>19} "
          f"{'median':>10}")
    for b in args.batch:
        env = UAVExplorationEnv(batch_size=[b] if b > 1 else [], seed=0,
                                sense_radius=args.sense_radius, beacon_radius=args.beacon_radius)
        for mode in args.modes:
            fn = MODES[mode]
            dt = fn(env, 10, gen) / 10  # warm-up and a guess of the step time
            steps = _steps_for(b, args.seconds, dt)
            rates, times = [], []
            for _ in range(args.repeats):
                t = fn(env, steps, gen) / steps
                times.append(t)
                rates.append(b * env.n_agents / t)
            print(f"{b:>6} {mode:18} {min(times) * 1e3:12.3f} {max(rates):19,.0f} "
                  f"{statistics.median(rates):10,.0f}", flush=True)


if __name__ == "__main__":
    main()
