"""Cost of the scripted guides against the environment step they guide.

For each ``(N, L)`` it rolls one episode of B worlds with the frontier explorer's actions,
``--repeats`` times with the same seed (the same trajectory each time), and takes per step the
least time of the repeats (the machine is shared: the minimum filters other jobs' bursts):

- ``env step``: ``env.step`` + ``step_mdp`` (``UAVExplorationEnv``, scenario defaults otherwise);
- ``frontier (new)``: :class:`~ergn_rl.policies.frontier.FrontierExplorer` on every UAV;
- ``new, masked``: the same with ``("agents", "guide_mask")`` set for each UAV with probability
  ``eps * (1 - uniform)`` = 0.035 (what :class:`~ergn_rl.training.exploration.GuidedEGreedy`
  asks for at the epsilon floor 0.05, uniform share 0.3);
- ``frontier (reference)``: the original ``O(B N L^2)`` explorer, on ``--ref-steps`` evenly
  spaced states of the trajectory (in chunks of worlds where its ``[W, N, L^2]`` tensors would
  not fit in memory); its decisions are checked equal to the new one's there;
- ``local_frontier``: :class:`~ergn_rl.policies.local_frontier.LocalFrontierExplorer` on the
  first ``--local-steps`` steps of its own trajectory (its memory carried from step to step),
  one run, against the env steps of that run.

Times are means over the steps of those per-step minima, in ms per call.

    .venv/bin/python benchmarks/guide.py                       # (10, 30), (100, 64), (1000, 64)
    .venv/bin/python benchmarks/guide.py --sizes 100x64 --repeats 3
    .venv/bin/python benchmarks/guide.py --smoke      # seconds: every column, tiny episodes
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import torch
from torchrl.envs.utils import step_mdp

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from ergn_rl.envs import UAVExplorationEnv  # noqa: E402
from ergn_rl.policies.frontier import FrontierExplorer, ReferenceFrontierExplorer  # noqa: E402
from ergn_rl.policies.grid import ACTION, GUIDE_MASK, POSITION, STATUS  # noqa: E402
from ergn_rl.policies.local_frontier import LocalFrontierExplorer  # noqa: E402

MASK_P = 0.05 * (1 - 0.3)
REF_ELEMENTS = 2 ** 24  # the reference runs on chunks of worlds of about this many N*L^2


def timed(fn, *args):
    t0 = time.perf_counter()
    out = fn(*args)
    return out, time.perf_counter() - t0


def episode(env, policy, masked, seed: int, steps: int | None = None):
    """One episode from ``seed``: per step the times of env step, policy and (if given) the
    masked guide, and the states (the reference's inputs and the policy's action)."""
    env.set_seed(seed)
    gen = torch.Generator().manual_seed(seed)
    td, times, states = env.reset(), [], []
    for _ in range(steps or env.config.max_steps):
        row = []
        if masked is not None:
            sub = td.select(*masked.in_keys).clone(False)
            sub.set(GUIDE_MASK, torch.rand(sub.get(("agents", "status")).shape,
                                           generator=gen) < MASK_P)
            row.append(timed(masked, sub)[1])
        td, dt = timed(policy, td)
        row.insert(0, dt)
        states.append(td.select(POSITION, STATUS, "explored", ACTION).clone())
        td, dt = timed(lambda x: step_mdp(env.step(x)), td)
        times.append([dt, *row])
    return torch.tensor(times), states


def least(runs):
    """Per-step minimum over the repeats, then the mean over steps (ms)."""
    return (torch.stack(runs).min(0).values.mean(0) * 1e3).tolist()


def reference_time(states, steps: int) -> float:
    """Mean ms per call of the reference on ``steps`` states, checking its decisions."""
    ref, picks = ReferenceFrontierExplorer(), torch.linspace(0, len(states) - 1, steps).long()
    out = []
    for i in picks.tolist():
        td = states[i]
        worlds, n = td.get(("agents", "status")).shape
        size = td.get("explored").shape[-1]
        chunk = max(1, REF_ELEMENTS // (n * size * size))
        t0 = time.perf_counter()
        action = torch.cat([ref(td[w:w + chunk].clone()).get(ACTION)
                            for w in range(0, worlds, chunk)])
        out.append(time.perf_counter() - t0)
        if not torch.equal(action, td.get(ACTION)):
            raise AssertionError(f"reference and new frontier explorers differ at step {i}")
    return statistics.mean(out) * 1e3


def bench(n: int, size: int, args) -> dict:
    env = UAVExplorationEnv(size=size, uavs=n, batch_size=[args.batch], seed=args.seed,
                            max_steps=args.max_steps)
    new, masked = FrontierExplorer(), FrontierExplorer()
    runs = [episode(env, new, masked, args.seed) for _ in range(args.repeats)]
    env_ms, new_ms, masked_ms = least([times for times, _ in runs])
    local = LocalFrontierExplorer.from_env(env)
    local_env_ms, local_ms = least([episode(env, local, None, args.seed, args.local_steps)[0]])
    ref_ms = reference_time(runs[0][1], args.ref_steps)
    return {"N": n, "L": size, "env": env_ms, "ref": ref_ms, "new": new_ms, "masked": masked_ms,
            "local": local_ms, "local_env": local_env_ms}


#: ``--smoke``: every column on two small scenarios, 2 worlds, 12-step episodes
SMOKE = ["--sizes", "10x30", "20x16", "--batch", "2", "--repeats", "1", "--local-steps", "4",
         "--ref-steps", "2", "--max-steps", "12"]


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--sizes", nargs="+", default=["10x30", "100x64", "1000x64"],
                        help="N x L pairs")
    parser.add_argument("--batch", type=int, default=32, help="worlds")
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--local-steps", type=int, default=50)
    parser.add_argument("--ref-steps", type=int, default=5)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--max-steps", type=int, default=200, help="episode length")
    parser.add_argument("--smoke", action="store_true",
                        help="a seconds-long run of every column at tiny sizes")
    args = parser.parse_args(argv)
    return parse_args(SMOKE) if args.smoke else args


def main(argv=None) -> None:
    args = parse_args(argv)
    torch.set_num_threads(args.threads)
    print(f"B = {args.batch} worlds, {args.threads} thread(s), {args.repeats} repeats; "
          "ms per call (x env step)")
    print("| N | L | env step | frontier (reference) | frontier (new) | new, masked 3.5 % "
          "| local_frontier |")
    print("|---:|---:|---:|---:|---:|---:|---:|")
    for pair in args.sizes:
        n, size = (int(v) for v in pair.lower().split("x"))
        r = bench(n, size, args)
        ratio = {k: r[k] / r["env"] for k in ("ref", "new", "masked")}
        print(f"| {n} | {size} | {r['env']:.2f} | {r['ref']:.1f} ({ratio['ref']:.0f}x) | "
              f"{r['new']:.2f} ({ratio['new']:.2f}x) | {r['masked']:.2f} "
              f"({ratio['masked']:.2f}x) | {r['local']:.2f} "
              f"({r['local'] / r['local_env']:.2f}x) |", flush=True)


if __name__ == "__main__":
    main()
