"""Frames/s of the full training loop (collection + updates) per variant, at the defaults.

    .venv/bin/python benchmarks/train_throughput.py [--frames 24000] [--threads 2] [algo ...]
    .venv/bin/python benchmarks/train_throughput.py --smoke    # seconds: ERGN-LSTM, tiny run
    .venv/bin/python benchmarks/train_throughput.py --threads 1 ergn_lstm "mappo algo.body=ergn"

A variant is an ``algo=`` name, optionally followed by its own overrides in the same argument.

Runs ``ergn_rl.training.loop.train`` in-process for each variant with the default config except
``loop.total_frames`` (and no end-of-training evaluation), then measures the steady state, i.e.
the rows of ``metrics.csv`` after the replay warm-up (``loop.init_random_frames``), and
extrapolates to the paper's 800,000 world-steps (4,000 episodes of 200 steps).
``benchmarks/train_compare.py`` compares two revisions side by side.
"""

from __future__ import annotations

import argparse
import csv
import tempfile
from pathlib import Path

import torch

from ergn_rl.config import compose_config as compose
from ergn_rl.training.loop import train

PAPER_FRAMES = 800_000
#: ``--smoke`` (and ``train_compare.py --smoke``): a tiny scenario, network and budget
SMOKE_FRAMES = 600
SMOKE_OVERRIDES = ["env=small", "loop.frames_per_batch=200", "loop.init_random_frames=200",
                   "loop.updates_per_batch=2", "replay.buffer_size=1000", "replay.batch_size=16",
                   "explore.eps_frames=400", "algo.hidden=16", "algo.q_hidden=[16]",
                   "algo.lstm_hidden=8"]


def steady_state(rows: list[dict]) -> dict:
    """World-steps/s and the loop's time shares over the ``metrics.csv`` rows after learning
    starts."""
    warm = next(r for r in rows if int(r["updates"]) > 0)
    last = rows[-1]
    frames = int(last["frames"]) - int(warm["frames"])
    total = float(last["elapsed_s"]) - float(warm["elapsed_s"])
    collect = float(last["collect_s"]) - float(warm["collect_s"])
    update = float(last["update_s"]) - float(warm["update_s"])
    return {"fps": frames / total, "collect_fps": frames / collect, "collect": collect / total,
            "update": update / total, "other": max(0.0, 1 - (collect + update) / total),
            "paper_minutes": PAPER_FRAMES * total / frames / 60}


def measure(variant: str, frames: int, extra: list[str]) -> dict:
    """Train ``variant`` ("ALGO [OVERRIDE ...]") for ``frames`` world-steps; its steady state."""
    algo, *own = variant.split()
    with tempfile.TemporaryDirectory() as tmp:
        cfg = compose([f"algo={algo}", f"loop.total_frames={frames}", "eval.episodes=0",
                       "logger=none", "loop.checkpoint_every=0", "loop.progress=off", *extra,
                       *own])
        train(cfg, tmp)
        with open(Path(tmp) / "metrics.csv") as fh:
            return {"algo": variant, **steady_state(list(csv.DictReader(fh)))}


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("algos", nargs="*", default=["dqn", "dgn", "ergn", "ergn_lstm"],
                        help='variants: an algo= name, optionally with overrides, e.g. '
                             '"mappo algo.body=ergn"')
    parser.add_argument("--frames", type=int, default=24_000)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--override", action="append", default=[],
                        help="extra Hydra overrides, e.g. --override replay.batch_size=64")
    parser.add_argument("--smoke", action="store_true",
                        help="a seconds-long run: ERGN-LSTM, tiny scenario, network and budget")
    args = parser.parse_args(argv)
    if args.smoke:
        args.algos, args.frames, args.threads = ["ergn_lstm"], SMOKE_FRAMES, 1
        args.override = [*SMOKE_OVERRIDES, *args.override]
    return args


def main(argv=None) -> None:
    args = parse_args(argv)
    torch.set_num_threads(args.threads)
    print(f"torch {torch.__version__}, {args.threads} threads, {args.frames} frames per variant, "
          f"overrides: {args.override or 'none'}")
    print("| variant | frames/s (loop) | frames/s (collection only) | collection | updates | "
          "logging/other | 800k frames (min) |")
    print("|---|---|---|---|---|---|---|")
    for algo in args.algos:
        r = measure(algo, args.frames, [f"threads={args.threads}", *args.override])
        print(f"| {r['algo']} | {r['fps']:.0f} | {r['collect_fps']:.0f} | "
              f"{100 * r['collect']:.0f}% | {100 * r['update']:.0f}% | "
              f"{100 * r['other']:.0f}% | {r['paper_minutes']:.1f} |", flush=True)


if __name__ == "__main__":
    main()
