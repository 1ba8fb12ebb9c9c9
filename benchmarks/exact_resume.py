"""The cost of exact resume: size and time of ``last.pt`` with and without the loop's state.

Usage::

    .venv/bin/python benchmarks/exact_resume.py                      # paper scale, ERGN-LSTM
    .venv/bin/python benchmarks/exact_resume.py --variants dqn ergn_lstm --threads 1 2
    .venv/bin/python benchmarks/exact_resume.py --smoke              # seconds: env=small

A training run is built as ``python -m ergn_rl.train`` builds it (``Experiment``, ``recipe=base``,
the paper's scenario, ``replay.buffer_size`` world-steps); one real collector batch is
stored and the buffer is filled to capacity with copies of it (the dump's cost depends on the
bytes, not on their values). Then ``checkpoint("last.pt", exact=...)`` is timed both ways, the
bytes on disk are counted, and the exact checkpoint is loaded back the way ``resume=`` does
(``Experiment`` + ``build_data``: the replay buffer, the worlds, the RNGs).
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path

from ergn_rl.config import compose_config
from ergn_rl.policies.checkpoint import load_checkpoint
from ergn_rl.training.experiment import Experiment

SMOKE = ["env=small", "replay.buffer_size=2000", "loop.frames_per_batch=400",
         "algo.hidden=32", "algo.q_hidden=[32]", "algo.lstm_hidden=16"]


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--variants", nargs="+", default=["ergn_lstm"],
                   choices=["dqn", "dgn", "ergn", "ergn_lstm"])
    p.add_argument("--threads", nargs="+", type=int, default=[1])
    p.add_argument("--dir", default=None, help="where to write (default: a temporary folder)")
    p.add_argument("--smoke", action="store_true", help="a seconds-long run on env=small")
    return p.parse_args(argv)


def filled_experiment(variant: str, threads: int, run_dir: Path, extra: list[str]) -> Experiment:
    """A run's pieces with a full replay buffer (one real batch, repeated)."""
    cfg = compose_config([f"algo={variant}", "recipe=base", f"threads={threads}", "device=cpu",
                          "logger=none", "loop.progress=off", *extra])
    exp = Experiment(cfg, run_dir)
    exp.build_data()
    exp.open_outputs()
    batch = next(iter(exp.collector))
    exp.collect(batch)
    rows = exp.buffer[: len(exp.buffer)].clone()
    while len(exp.buffer) < exp.buffer._storage.max_size:
        exp.buffer.extend(rows)
    return exp


def disk_bytes(path: Path) -> int:
    return sum(p.stat().st_size for p in path.rglob("*") if p.is_file())


def measure(variant: str, threads: int, root: Path, extra: list[str]) -> dict:
    run = root / f"{variant}_t{threads}"
    exp = filled_experiment(variant, threads, run, extra)
    ckpt = run / "checkpoints"
    t0 = time.perf_counter()
    exp.checkpoint("weights.pt", exact=False)
    weights_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    exp.checkpoint("last.pt", exact=True)
    exact_s = time.perf_counter() - t0
    exact_bytes = disk_bytes(ckpt) - (ckpt / "weights.pt").stat().st_size
    exp.collector.shutdown()
    t0 = time.perf_counter()
    cfg = exp.cfg.copy()
    cfg.resume = str(ckpt / "last.pt")
    resumed = Experiment(cfg, run, load_checkpoint(ckpt / "last.pt"))
    resumed.build_data()
    load_s = time.perf_counter() - t0
    assert len(resumed.buffer) == len(exp.buffer)
    resumed.collector.shutdown()
    return {"variant": variant, "threads": threads, "world_steps": len(exp.buffer),
            "weights_MB": (ckpt / "weights.pt").stat().st_size / 1e6, "weights_s": weights_s,
            "exact_MB": exact_bytes / 1e6, "exact_s": exact_s, "resume_s": load_s}


def main(argv=None) -> None:
    args = parse_args(argv)
    extra = SMOKE if args.smoke else []
    root = Path(args.dir or tempfile.mkdtemp(prefix="exact_resume_"))
    print("| variant | threads | buffer (world-steps) | last.pt, weights only | time "
          "| last.pt + loop state + replay | time | resume (load + rebuild) |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|")
    try:
        for variant in args.variants:
            for threads in args.threads:
                r = measure(variant, threads, root, extra)
                print(f"| {r['variant']} | {r['threads']} | {r['world_steps']:,} "
                      f"| {r['weights_MB']:.1f} MB | {r['weights_s']:.2f} s "
                      f"| {r['exact_MB']:.0f} MB | {r['exact_s']:.2f} s | {r['resume_s']:.2f} s |")
    finally:
        if args.dir is None:
            shutil.rmtree(root, ignore_errors=True)


if __name__ == "__main__":
    main()
