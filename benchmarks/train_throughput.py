"""Frames/s of the full training loop (collection + updates) per variant, at the defaults.

    .venv/bin/python benchmarks/train_throughput.py [--frames 24000] [--threads 2] [algo ...]

Runs ``ergn_rl.training.loop.train`` in-process for each variant with the default config except
``train.total_frames`` (and no end-of-training evaluation), then measures the steady state, i.e.
the rows of ``metrics.csv`` after the replay warm-up (``train.init_random_frames``), and
extrapolates to the paper's 800,000 world-steps (4,000 episodes of 200 steps).
"""

from __future__ import annotations

import argparse
import csv
import tempfile
from pathlib import Path

import torch

from ergn_rl.training.config import compose_config as compose
from ergn_rl.training.loop import train

PAPER_FRAMES = 800_000


def measure(algo: str, frames: int, extra: list[str]) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        cfg = compose([f"algo={algo}", f"train.total_frames={frames}", "eval.episodes=0",
                       "logger=none", "train.checkpoint_every=0", "train.progress=off", *extra])
        train(cfg, tmp)
        with open(Path(tmp) / "metrics.csv") as fh:
            rows = list(csv.DictReader(fh))
    warm = next(r for r in rows if int(r["updates"]) > 0)
    last = rows[-1]
    d_frames = int(last["frames"]) - int(warm["frames"])
    d_collect = float(last["collect_s"]) - float(warm["collect_s"])
    d_update = float(last["update_s"]) - float(warm["update_s"])
    d_total = float(last["elapsed_s"]) - float(warm["elapsed_s"])
    per_frame = d_total / d_frames
    return {"algo": algo, "fps": d_frames / d_total,
            "collect_fps": d_frames / d_collect, "collect_share": d_collect / d_total,
            "update_share": d_update / d_total,
            "other_share": max(0.0, 1 - (d_collect + d_update) / d_total),
            "paper_minutes": PAPER_FRAMES * per_frame / 60}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("algos", nargs="*", default=["dqn", "dgn", "ergn", "ergn_lstm"])
    parser.add_argument("--frames", type=int, default=24_000)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--override", action="append", default=[],
                        help="extra Hydra overrides, e.g. --override train.batch_size=64")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    print(f"torch {torch.__version__}, {args.threads} threads, {args.frames} frames per variant, "
          f"overrides: {args.override or 'none'}")
    print("| variant | frames/s (loop) | frames/s (collection only) | collection | updates | "
          "logging/other | 800k frames (min) |")
    print("|---|---|---|---|---|---|---|")
    for algo in args.algos:
        r = measure(algo, args.frames, [f"threads={args.threads}", *args.override])
        print(f"| {r['algo']} | {r['fps']:.0f} | {r['collect_fps']:.0f} | "
              f"{100 * r['collect_share']:.0f}% | {100 * r['update_share']:.0f}% | "
              f"{100 * r['other_share']:.0f}% | {r['paper_minutes']:.1f} |", flush=True)


if __name__ == "__main__":
    main()
