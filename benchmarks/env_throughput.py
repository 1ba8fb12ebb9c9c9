"""Throughput of the UAV exploration environment: agent-steps per second with random actions.

Three ways of stepping B worlds of N UAVs (the class defaults of docs/environment.md, N = 10):

- ``torchrl step``: ``env.step_and_maybe_reset`` with actions drawn beforehand (what a collector
  does each step, finished worlds restarted by the ``"_reset"`` mechanism);
- ``torchrl rand_step``: ``env.rand_step`` then ``env.step_mdp`` (actions from the spec);
- ``raw``: ``env._raw_step`` on flat tensors, no TorchRL wrapper (and a full reset every
  ``max_steps`` steps), to show the wrapper's overhead.

Each row runs a few short repeats and reports the best and the median (the machine is shared:
the median shows interference, the best is the figure to compare). ``--baseline REV`` also
builds the environment of git revision ``REV`` (``ergn_rl/envs`` extracted to a temporary
folder) and times it in turns with this tree's, repeat by repeat, so that both see the same
load; the last column is this tree's best rate over the baseline's. ``--faults`` times, in the
same turns, the env with all three fault processes on (``--fault-rate``, ``--loss-prob``,
``--link-drop``; rows ``faults on``) beside the same env without them (rows ``defaults``); the
ratio column is then the faulty env's rate over the defaults' (target: at least 0.8).

    .venv/bin/python benchmarks/env_throughput.py                 # B = 1, 64, 1024, 8192
    .venv/bin/python benchmarks/env_throughput.py --batch 1024 --threads 1 --seconds 2
    .venv/bin/python benchmarks/env_throughput.py --batch 1024 --threads 1 --baseline HEAD~3
    .venv/bin/python benchmarks/env_throughput.py --batch 1024 --profile   # top ops of a step
    .venv/bin/python benchmarks/env_throughput.py --batch 1024 --threads 1 --faults
    .venv/bin/python benchmarks/env_throughput.py --smoke   # seconds: tiny runs of the above

``--smoke`` runs each documented command (``docs/benchmarks.md``) at tiny sizes, the baseline
being ``HEAD``: every mode, the observation switches and the profile.
"""

from __future__ import annotations

import argparse
import atexit
import functools
import importlib.util
import io
import shutil
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from ergn_rl.envs import UAVExplorationEnv  # noqa: E402


@functools.cache
def baseline_env_class(rev: str):
    """``UAVExplorationEnv`` of git revision ``rev``, imported from a temporary copy of its
    ``ergn_rl/envs`` (the package imports nothing else from ``ergn_rl``), removed at exit."""
    tar = subprocess.run(["git", "-C", str(ROOT), "archive", rev, "ergn_rl/envs"],
                         capture_output=True, check=True).stdout
    tmp = Path(tempfile.mkdtemp(prefix="env_baseline_"))
    atexit.register(shutil.rmtree, tmp, ignore_errors=True)
    tarfile.open(fileobj=io.BytesIO(tar)).extractall(tmp, filter="data")
    pkg = tmp / "ergn_rl" / "envs"
    name = "_baseline_envs_" + "".join(c if c.isalnum() else "_" for c in rev)
    spec = importlib.util.spec_from_file_location(name, pkg / "__init__.py",
                                                  submodule_search_locations=[str(pkg)])
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module.UAVExplorationEnv


CLOCK = {"wall": time.perf_counter, "cpu": time.process_time}
clock = time.perf_counter  # set by --clock


def _steps_for(batch: int, seconds: float, per_step_guess: float) -> int:
    return max(20, int(seconds / max(per_step_guess, 1e-6)))


def bench_torchrl_step(env, steps, gen):
    td = env.reset()
    acts = torch.randint(0, 5, (64, *env.batch_size, env.n_agents), generator=gen)
    t0 = clock()
    for i in range(steps):
        td["agents", "action"] = acts[i % 64]
        _, td = env.step_and_maybe_reset(td)
    return clock() - t0


def bench_rand_step(env, steps, gen):
    td = env.reset()
    t0 = clock()
    for _ in range(steps):
        td = env.step_mdp(env.rand_step(td))
    return clock() - t0


def bench_raw(env, steps, gen):
    env.reset()
    w, n = env._W, env.n_agents
    acts = torch.randint(0, 5, (64, w * n), generator=gen)
    horizon = env.config.max_steps
    t0 = clock()
    for i in range(steps):
        env._raw_step(acts[i % 64])
        if (i + 1) % horizon == 0:
            env._reset_worlds(None, None, None)
    return clock() - t0


MODES = {"torchrl step": bench_torchrl_step, "torchrl rand_step": bench_rand_step,
         "raw": bench_raw}


def profile(batch, gen, env_kwargs, steps=20):
    """Self CPU time per step of the ops of the raw step, largest first."""
    from torch.profiler import ProfilerActivity
    from torch.profiler import profile as torch_profile

    env = UAVExplorationEnv(batch_size=[batch], seed=0, **env_kwargs)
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


def time_rows(envs: dict, mode: str, batch: int, args, gen) -> dict:
    """``{label: (step times)}`` of ``mode`` for each env, the envs timed in turns per repeat."""
    fn = MODES[mode]
    steps = None
    for env in envs.values():
        dt = fn(env, 10, gen) / 10  # warm-up and a guess of the step time
        steps = steps or _steps_for(batch, args.seconds, dt)
    times: dict = {label: [] for label in envs}
    for _ in range(args.repeats):
        for label, env in envs.items():
            times[label].append(fn(env, steps, gen) / steps)
    return times


def env_kwargs_of(args) -> dict:
    kw = dict(sense_radius=args.sense_radius, beacon_radius=args.beacon_radius)
    if args.max_steps:
        kw["max_steps"] = args.max_steps
    if args.no_frontier_sensors:
        kw["frontier_sensors"] = False
    if args.no_near_offsets:
        kw["near_offsets"] = False
    return kw


def fault_kwargs_of(args) -> dict:
    """The fault processes of ``--faults`` (empty without it)."""
    if not args.faults:
        return {}
    return dict(fault_rate=args.fault_rate, loss_prob=args.loss_prob, link_drop=args.link_drop)


def env_makers(args, kw: dict, faults: dict) -> dict:
    """``{row label: env constructor}`` in timing order (the ratio column is relative to the
    first): the baseline revision's env, this tree's (``defaults`` with ``--faults``), and with
    ``--faults`` this tree's with the fault processes on."""
    makers = {}
    if args.baseline:
        makers[f"baseline {args.baseline}"] = functools.partial(
            baseline_env_class(args.baseline), **kw)
    makers["defaults" if faults else "this tree"] = functools.partial(UAVExplorationEnv, **kw)
    if faults:
        makers["faults on"] = functools.partial(UAVExplorationEnv, **kw, **faults)
    return makers


#: ``--smoke``: the commands of docs/benchmarks.md at tiny sizes (episodes of 10 steps, so that
#: the 20 timed steps restart every world), each with these arguments
SMOKE_COMMON = ["--threads", "1", "--seconds", "0", "--repeats", "1", "--max-steps", "10"]
SMOKE = [
    ["--batch", "1", "8", "--clock", "cpu", "--baseline", "HEAD"],
    ["--batch", "8", "--clock", "cpu", "--baseline", "HEAD", "--sense-radius", "15",
     "--beacon-radius", "15", "--modes", "torchrl step", "raw"],
    ["--batch", "8", "--clock", "cpu", "--no-frontier-sensors", "--no-near-offsets",
     "--modes", "torchrl step", "raw"],
    ["--batch", "8", "--profile"],
    ["--batch", "8", "--clock", "cpu", "--faults", "--modes", "torchrl step", "raw"],
    ["--batch", "8", "--faults", "--profile"],
]


def parse_args(argv=None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--batch", type=int, nargs="*", default=[1, 64, 1024, 8192])
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--seconds", type=float, default=1.0, help="per repeat")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--modes", nargs="*", default=list(MODES))
    ap.add_argument("--sense-radius", type=int, default=5,
                    help="0 makes the frontier features 0 (and skips their bookkeeping)")
    ap.add_argument("--beacon-radius", type=int, default=0,
                    help="> 0 adds the 6 beacon features (conf/env/paper.yaml: 15)")
    ap.add_argument("--no-frontier-sensors", action="store_true",
                    help="env.frontier_sensors=false: no frontier features, no summed-area table")
    ap.add_argument("--no-near-offsets", action="store_true",
                    help="env.near_offsets=false: neighbour counts by direction only")
    ap.add_argument("--baseline", metavar="REV",
                    help="also time the env of this git revision, in turns with this tree's")
    ap.add_argument("--clock", choices=list(CLOCK), default="wall",
                    help="cpu: this process's CPU time (less sensitive to other jobs on a "
                         "shared machine with --threads 1)")
    ap.add_argument("--profile", action="store_true",
                    help="print the most expensive ops of the raw step (first --batch)")
    ap.add_argument("--max-steps", type=int, help="episode length (default: the class's, 200)")
    ap.add_argument("--faults", action="store_true",
                    help="also time the env with the three fault processes on (rows 'faults "
                         "on', beside 'defaults'; --profile: profile that env)")
    ap.add_argument("--fault-rate", type=float, default=0.01, help="with --faults")
    ap.add_argument("--loss-prob", type=float, default=0.5, help="with --faults")
    ap.add_argument("--link-drop", type=float, default=0.25, help="with --faults")
    ap.add_argument("--smoke", action="store_true",
                    help="a seconds-long run of every documented command at tiny sizes")
    return ap.parse_args(argv)


def main(argv=None):
    args = parse_args(argv)
    if args.smoke:
        for command in SMOKE:
            main(command + SMOKE_COMMON)
        return
    global clock
    clock = CLOCK[args.clock]
    torch.set_num_threads(args.threads)
    gen = torch.Generator().manual_seed(0)
    kw = env_kwargs_of(args)
    faults = fault_kwargs_of(args)
    print(f"torch {torch.__version__}, threads {torch.get_num_threads()}, {args.clock} clock, "
          "L=30, N=10, "
          f"obs_dim={UAVExplorationEnv.observation_dim(**kw)}, "
          + ", ".join(f"{k}={v}" for k, v in {**kw, **faults}.items()))
    if args.profile:
        profile(args.batch[0], gen, {**kw, **faults})
        return
    envs_of = env_makers(args, kw, faults)
    ratios = len(envs_of) > 1
    print(f"{'B':>6} {'mode':18} {'env':18} {'ms/step best':>12} {'agent-steps/s best':>19} "
          f"{'median':>10}" + (f" {'ratio':>6}" if ratios else ""))
    for b in args.batch:
        envs = {label: make(batch_size=[b] if b > 1 else [], seed=0)
                for label, make in envs_of.items()}
        n = next(iter(envs.values())).n_agents
        for mode in args.modes:
            times = time_rows(envs, mode, b, args, gen)
            best = {label: min(t) for label, t in times.items()}
            for label, t in times.items():
                ratio = f" {best[next(iter(best))] / best[label]:6.2f}" if ratios else ""
                print(f"{b:>6} {mode:18} {label:18} {best[label] * 1e3:12.3f} "
                      f"{b * n / best[label]:19,.0f} "
                      f"{statistics.median(b * n / x for x in t):10,.0f}{ratio}", flush=True)


if __name__ == "__main__":
    main()
