"""Resident memory across a training run: the ``rss_mb`` column of its ``metrics.csv``.

Usage::

    .venv/bin/python -m ergn_rl.train algo=ergn_lstm threads=1 eval.episodes=0 hydra.run.dir=RUN
    .venv/bin/python benchmarks/soak.py RUN                 # the curve's table (+ RUN/rss.png)
    .venv/bin/python benchmarks/soak.py RUN --every 50000
    .venv/bin/python benchmarks/soak.py --smoke             # seconds: trains env=small first

Prints the resident memory at every ``--every`` world-steps, the rate of the rows around it, and
the spread after the replay buffer is full (``replay.buffer_size`` world-steps): a leak shows as
a slope there.
"""

from __future__ import annotations

import argparse
import csv
import tempfile
from pathlib import Path

import yaml


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("run", nargs="?", help="a run directory with metrics.csv and config.yaml")
    p.add_argument("--every", type=int, default=100_000, help="world-steps between table rows")
    p.add_argument("--smoke", action="store_true", help="train a tiny run, then read it")
    args = p.parse_args(argv)
    if not args.smoke and not args.run:
        p.error("give a run directory (or --smoke)")
    return args


def tiny_run(run_dir: Path) -> None:
    from ergn_rl.config import compose_config
    from ergn_rl.training.loop import train

    train(compose_config(["env=small", "algo=dqn", "loop.total_frames=2400",
                          "loop.frames_per_batch=400", "loop.init_random_frames=400",
                          "replay.buffer_size=1200", "replay.batch_size=32", "threads=1",
                          "eval.episodes=0", "loop.progress=off", "logger=none",
                          "loop.checkpoint_every=0"]), run_dir)


def curve(run: Path, every: int) -> tuple[list[dict], dict]:
    with open(run / "metrics.csv", newline="") as fh:
        rows = [r for r in csv.DictReader(fh) if r.get("rss_mb")]
    if not rows:
        raise SystemExit(f"soak: {run / 'metrics.csv'} has no rss_mb column")
    capacity = int(yaml.safe_load((run / "config.yaml").read_text())["replay"]["buffer_size"])
    picked, mark = [], 0
    for r in rows:
        if int(r["frames"]) >= mark:
            picked.append(r)
            mark = (int(r["frames"]) // every + 1) * every
    full = [float(r["rss_mb"]) for r in rows if int(r["frames"]) > capacity]
    spread = {"capacity": capacity, "rows": len(full),
              "min": min(full, default=float("nan")), "max": max(full, default=float("nan"))}
    return picked, spread


def plot(run: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    with open(run / "metrics.csv", newline="") as fh:
        rows = [r for r in csv.DictReader(fh) if r.get("rss_mb")]
    fig, ax = plt.subplots(figsize=(6, 3))
    ax.plot([int(r["frames"]) / 1e3 for r in rows], [float(r["rss_mb"]) for r in rows])
    ax.set_xlabel("world-steps (thousands)")
    ax.set_ylabel("resident memory (MB)")
    ax.set_ylim(bottom=0)
    fig.tight_layout()
    out = run / "rss.png"
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return out


def main(argv=None) -> None:
    args = parse_args(argv)
    tmp = tempfile.TemporaryDirectory() if args.smoke else None
    run = Path(tmp.name) / "run" if tmp else Path(args.run)
    if tmp:
        tiny_run(run)
        args.every = 800
    picked, spread = curve(run, args.every)
    print("| world-steps | resident memory | world-steps/s (whole run so far) |")
    print("|---:|---:|---:|")
    for r in picked:
        print(f"| {int(r['frames']):,} | {float(r['rss_mb']):,.0f} MB | {float(r['fps']):,.0f} |")
    print(f"after the buffer filled ({spread['capacity']:,} world-steps, {spread['rows']} rows): "
          f"{spread['min']:,.0f} to {spread['max']:,.0f} MB")
    print(f"plot: {plot(run)}")
    if tmp:
        tmp.cleanup()


if __name__ == "__main__":
    main()
