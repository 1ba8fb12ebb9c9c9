"""Where the time of one training iteration goes: collect ``loop.frames_per_batch`` world-steps,
then ``loop.updates_per_batch`` DQN updates, split into the loop's parts.

Usage::

    .venv/bin/python benchmarks/profile_iteration.py                      # ERGN-LSTM, 1 thread
    .venv/bin/python benchmarks/profile_iteration.py --threads 1 2 --recipes base guide_margin
    .venv/bin/python benchmarks/profile_iteration.py --smoke              # seconds: env=small

The run is built as ``python -m ergn_rl.train`` builds it (``Experiment``: the paper's scenario,
the recipe's exploration, postproc, n-step returns and replay buffer), and learns for
``--warmup`` iterations first. Then each measured iteration is timed part by part, with
wrappers around the pieces the collector calls and the update's steps timed in turn (the same
calls as ``Experiment.collect`` / ``gradient_step``):

==============  ==============================================================================
part            what is timed
==============  ==============================================================================
env             ``UAVExplorationEnv._step`` and ``_reset`` (the rules, the observation)
env wrapper     the rest of ``step_and_maybe_reset``: transforms, ``step_mdp``, checks
policy          the ``QValueActor`` forward (the value network on every UAV)
guide           the scripted frontier guide inside ``GuidedEGreedy``
explore draws   the rest of the epsilon-greedy module (its random draws and ``where``s)
collector       the rest of the collector's rollout (carrier copies, the batch's stacking)
postproc        the per-agent done flags and the shaped reward (the collector's ``postproc``)
n-step          ``n_step_returns`` on the batch
replay write    ``buffer.extend``
sample          ``buffer.sample`` (and the move to the device)
loss            the loss module's forward
backward        ``loss.backward``
optimiser       ``zero_grad``, gradient clipping, ``Adam.step``
target update   the soft (or hard) target update
==============  ==============================================================================

Each part is the median over the measured iterations of its seconds per iteration; the
epsilon of the measured iterations is set by ``--epsilon`` (the guide decides for
``eps * (1 - guide_uniform)`` of the UAVs).
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from collections import defaultdict

import torch

from ergn_rl.config import compose_config
from ergn_rl.training.experiment import Experiment, episode_metrics
from ergn_rl.training.loop_state import base_env
from ergn_rl.training.n_step import n_step_returns

PARTS = ("env", "env wrapper", "policy", "guide", "explore draws", "collector", "postproc",
         "n-step", "replay write", "sample", "loss", "backward", "optimiser", "target update")
#: the parts timed by wrappers while the collector runs (the rest of its time is "collector")
WRAPPED = ("env", "env wrapper", "policy", "guide", "explore draws", "postproc")
SMOKE = ["env=small", "replay.buffer_size=4000", "loop.frames_per_batch=400",
         "loop.updates_per_batch=4", "loop.init_random_frames=400", "replay.batch_size=32",
         "algo.hidden=32", "algo.q_hidden=[32]", "algo.lstm_hidden=16"]


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--variant", default="ergn_lstm", choices=["dqn", "dgn", "ergn", "ergn_lstm"])
    p.add_argument("--recipes", nargs="+", default=["base"])
    p.add_argument("--threads", nargs="+", type=int, default=[1])
    p.add_argument("--epsilon", type=float, default=0.05, help="epsilon while measured")
    p.add_argument("--warmup", type=int, default=6, help="iterations before measuring")
    p.add_argument("--iterations", type=int, default=5, help="iterations measured")
    p.add_argument("--overrides", nargs="*", default=[], help="more config overrides")
    p.add_argument("--smoke", action="store_true", help="a seconds-long run on env=small")
    args = p.parse_args(argv)
    if args.smoke:
        args.overrides, args.warmup, args.iterations = [*SMOKE, *args.overrides], 2, 1
    return args


class Clock:
    """Seconds per part, accumulated by the wrappers of :meth:`wrap`."""

    def __init__(self) -> None:
        self.s = defaultdict(float)

    def wrap(self, obj, attr: str, part: str, inner: str | None = None) -> None:
        """Time ``obj.attr(...)`` as ``part``; with ``inner``, less what ``inner`` took meanwhile
        (so that nested parts are not counted twice)."""
        fn = getattr(obj, attr)

        def timed(*a, **k):
            before = self.s[inner] if inner else 0.0
            t0 = time.perf_counter()
            try:
                return fn(*a, **k)
            finally:
                self.s[part] += time.perf_counter() - t0 - ((self.s[inner] - before)
                                                            if inner else 0.0)

        setattr(obj, attr, timed)


def instrument(exp: Experiment, clock: Clock) -> None:
    env = exp.collector.env
    clock.wrap(base_env(env), "_step", "env")
    clock.wrap(base_env(env), "_reset", "env")
    clock.wrap(env, "step_and_maybe_reset", "env wrapper", inner="env")
    clock.wrap(exp.actor, "forward", "policy")
    guide = getattr(exp.egreedy, "guide", None)
    if guide is not None:
        clock.wrap(guide, "forward", "guide")
    clock.wrap(exp.egreedy, "forward", "explore draws", inner="guide")
    clock.wrap(exp.collector, "postproc", "postproc")


def iteration(exp: Experiment, batches, clock: Clock) -> None:
    """One collector batch and its updates, as the loop runs them, part by part."""
    before = sum(clock.s[p] for p in WRAPPED)
    t0 = time.perf_counter()
    batch = next(batches)
    clock.s["collector"] += time.perf_counter() - t0 - (sum(clock.s[p] for p in WRAPPED)
                                                        - before)
    exp.counters.frames += batch.numel()
    episode_metrics(batch)
    t0 = time.perf_counter()
    moved = n_step_returns(batch.select(*exp.keys), int(exp.cfg.td.n_step),
                           float(exp.cfg.td.gamma))
    clock.s["n-step"] += time.perf_counter() - t0
    t0 = time.perf_counter()
    exp.buffer.extend(moved.reshape(-1).to("cpu"))
    clock.s["replay write"] += time.perf_counter() - t0
    for _ in range(int(exp.cfg.loop.updates_per_batch)):
        update(exp, clock)


def update(exp: Experiment, clock: Clock) -> None:
    """``Experiment.gradient_step`` (single transitions), step by step."""
    marks = [time.perf_counter()]
    sample = exp.buffer.sample().to(exp.device)
    marks.append(time.perf_counter())
    loss = exp.loss_module(sample)["loss"]
    marks.append(time.perf_counter())
    exp.optimizer.zero_grad(set_to_none=True)
    loss.backward()
    marks.append(time.perf_counter())
    if exp.cfg.optim.max_grad_norm is not None:
        torch.nn.utils.clip_grad_norm_(exp.loss_module.parameters(),
                                       float(exp.cfg.optim.max_grad_norm))
    exp.optimizer.step()
    marks.append(time.perf_counter())
    exp.target_updater.step()
    marks.append(time.perf_counter())
    for part, a, b in zip(("sample", "loss", "backward", "optimiser", "target update"),
                          marks, marks[1:]):
        clock.s[part] += b - a


def profile(args, recipe: str, threads: int) -> dict:
    cfg = compose_config([f"algo={args.variant}", f"recipe={recipe}", f"threads={threads}",
                          "device=cpu", "logger=none", "loop.progress=off", "eval.episodes=0",
                          "loop.checkpoint_every=0", *args.overrides])
    with tempfile.TemporaryDirectory() as run_dir:
        exp = Experiment(cfg, run_dir)
        exp.build_data()
        batches = iter(exp.collector)
        for _ in range(args.warmup):  # the loop as it is: fill the buffer, start learning
            exp._mark = time.perf_counter()
            exp.collect(next(batches))
            exp.update()
        if exp.seq_len > 1:
            raise SystemExit("profile_iteration: sequence training (replay.seq_len > 1) is "
                             "not profiled")
        exp.egreedy.eps.fill_(args.epsilon)
        clock = Clock()
        instrument(exp, clock)
        per_iter = []
        for _ in range(args.iterations):
            clock.s.clear()
            t0 = time.perf_counter()
            iteration(exp, batches, clock)
            per_iter.append({**clock.s, "total": time.perf_counter() - t0})
        exp.collector.shutdown()
    return {k: statistics.median(it.get(k, 0.0) for it in per_iter) for k in (*PARTS, "total")}


def main(argv=None) -> None:
    args = parse_args(argv)
    rows = {(r, t): profile(args, r, t) for r in args.recipes for t in args.threads}
    cols = list(rows)
    print(f"{args.variant}, epsilon {args.epsilon}: ms per iteration (median of "
          f"{args.iterations}), share of the iteration")
    print("| part | " + " | ".join(f"{r}, {t} thread{'s' * (t > 1)}" for r, t in cols) + " |")
    print("|---|" + "---:|" * len(cols))
    for part in (*PARTS, "total"):
        cells = [f"{rows[c][part] * 1e3:.1f} ({rows[c][part] / rows[c]['total']:.0%})"
                 for c in cols]
        print(f"| {part} | " + " | ".join(cells) + " |")
    unaccounted = {c: rows[c]["total"] - sum(rows[c][p] for p in PARTS) for c in cols}
    print("unaccounted ms: " + ", ".join(f"{v * 1e3:.1f}" for v in unaccounted.values()))


if __name__ == "__main__":
    main()
