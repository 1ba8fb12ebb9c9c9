"""Training world-steps/s, its split into collection and updates, and peak memory, for today's
code against another revision, side by side in one run (the machine is shared and noisy: read
the ratios).

    .venv/bin/python benchmarks/train_compare.py --baseline f44ce16              # N = 10 and 100
    .venv/bin/python benchmarks/train_compare.py --baseline f44ce16 --rounds 2 --only paper
    .venv/bin/python benchmarks/train_compare.py --smoke    # seconds: baseline HEAD, tiny run

The baseline's ``ergn_rl`` and ``conf`` are extracted (``git archive``) to a temporary folder
and imported from there (the same venv); each measurement is ``python -m ergn_rl.train`` in a
subprocess (one thread), so both revisions pay the same start-up, and the rows alternate old /
new. Each revision gets the loop's settings in its own field names (``train.*`` before the
grouped config, ``loop.*`` after). Steady state: the rows of ``metrics.csv`` after learning
starts. Peak memory: the subprocess's own maximum resident set. ``--smoke`` compares this tree
with ``HEAD`` on a tiny ERGN-LSTM run.
"""

from __future__ import annotations

import argparse
import csv
import io
import os
import subprocess
import sys
import tarfile
import tempfile
from contextlib import contextmanager
from pathlib import Path

from train_throughput import SMOKE_FRAMES, SMOKE_OVERRIDES, steady_state  # noqa: E402 - sibling

ROOT = Path(__file__).resolve().parents[1]
SETTINGS = {  # name -> (scenario overrides, world-steps)
    "paper": (["algo=ergn_lstm"], 24_000),
    "n100_l64": (["algo=ergn_lstm", "env.uavs=100", "env.size=64"], 16_000),
}
SMOKE_SETTINGS = {"smoke": (["algo=ergn_lstm", *SMOKE_OVERRIDES], SMOKE_FRAMES)}
# the same settings in each revision's field names (before and after the grouped config)
OLD = ["train.total_frames={f}", "train.checkpoint_every=0", "train.progress=lines"]
NEW = ["loop.total_frames={f}", "loop.checkpoint_every=0", "loop.progress=lines"]
RUNNER = ("import resource, runpy, sys; sys.argv = ['ergn_rl.train'] + sys.argv[1:]\n"
          "try:\n    runpy.run_module('ergn_rl.train', run_name='__main__')\n"
          "finally:\n    print('MAXRSS_KB', resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)")


def git(*args: str) -> bytes:
    return subprocess.run(["git", "-C", str(ROOT), *args], capture_output=True,
                          check=True).stdout


@contextmanager
def baseline_tree(rev: str):
    """``(folder, fields)``: ``ergn_rl`` and ``conf`` of git revision ``rev`` in a temporary
    folder (removed afterwards), and the loop's field names that revision takes."""
    grouped = b"\nloop:" in b"\n" + git("show", f"{rev}:conf/config.yaml")
    with tempfile.TemporaryDirectory(prefix="train_baseline_") as tmp:
        archive = git("archive", rev, "ergn_rl", "conf")
        tarfile.open(fileobj=io.BytesIO(archive)).extractall(tmp, filter="data")
        yield Path(tmp), NEW if grouped else OLD


def measure(tree: Path, fields: list[str], overrides: list[str], frames: int) -> dict:
    with tempfile.TemporaryDirectory() as run:
        # the base recipe: a tree older than its rename to base has it as its default
        base = ["recipe=base"] if (tree / "conf/recipe/base.yaml").exists() else []
        args = [*base, *overrides, *(f.format(f=frames) for f in fields), "eval.episodes=0",
                "logger=none", "threads=1", f"hydra.run.dir={run}"]
        proc = subprocess.run([sys.executable, "-c", RUNNER, *args], cwd=tree, text=True,
                              capture_output=True, env={**os.environ, "OMP_NUM_THREADS": "1"})
        if proc.returncode:
            raise RuntimeError(proc.stderr[-2000:])
        rss = int(proc.stdout.split("MAXRSS_KB")[-1].split()[0]) / 1e6
        with open(Path(run) / "metrics.csv") as fh:
            rows = list(csv.DictReader(fh))
    return {**steady_state(rows), "rss_gb": rss}


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baseline", help="git revision to compare against (required)")
    parser.add_argument("--rounds", type=int, default=1)
    parser.add_argument("--only", choices=sorted(SETTINGS))
    parser.add_argument("--after-only", action="store_true", help="measure today's code only")
    parser.add_argument("--smoke", action="store_true",
                        help="a seconds-long run: baseline HEAD, tiny ERGN-LSTM setting")
    args = parser.parse_args(argv)
    args.settings = SMOKE_SETTINGS if args.smoke else SETTINGS
    if args.smoke:
        args.baseline, args.only, args.rounds = "HEAD", None, 1
    elif not args.baseline:
        parser.error("--baseline is required")
    return args


def main(argv=None) -> None:
    args = parse_args(argv)
    with baseline_tree(args.baseline) as (old_tree, old_fields):
        trees = {"before": (old_tree, old_fields), "after": (ROOT, NEW)}
        print(f"baseline {args.baseline}; steady-state world-steps/s, share of the loop's time, "
              "peak resident memory")
        print("| setting | code | round | world-steps/s | collection | updates | peak RSS |")
        print("|---|---|---:|---:|---:|---:|---:|")
        for name, (overrides, frames) in args.settings.items():
            if args.only and name != args.only:
                continue
            for r in range(args.rounds):
                for label, (tree, fields) in trees.items():
                    if args.after_only and label == "before":
                        continue
                    m = measure(tree, fields, overrides, frames)
                    print(f"| {name} | {label} | {r + 1} | {m['fps']:.0f} | "
                          f"{100 * m['collect']:.0f}% | {100 * m['update']:.0f}% | "
                          f"{m['rss_gb']:.2f} GB |", flush=True)


if __name__ == "__main__":
    main()
