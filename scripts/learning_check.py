"""The learning check of an inexact switch (docs/benchmarks.md, "Speed switches"): do the
switch's seeds land inside the 95 % interval of the same recipe's seeds?

    python scripts/learning_check.py REFERENCE_GLOB CANDIDATE_GLOB [--out FILE.md]
        [--inject PAGE.md --name MARKERS]

Each GLOB matches run folders that hold an evaluation summary (``evaluation_summary.json`` in
a kept run, ``evaluation/summary.json`` in a run as trained), all evaluated under one protocol.
For cells at the last step, repairs and healthy UAVs at step 100 it prints the reference seeds'
mean with its Student-t 95 % interval, each candidate seed's value, the candidates' mean, and
the Welch difference of the two groups. The switch passes when the candidates' mean lands
inside the reference's interval on all three metrics. Requiring every candidate *seed* inside
is no test: the interval is that of a mean (about +-1.2 seed standard deviations with 5 seeds),
so a fifth of the seeds of an identical recipe land outside it, and the reference's own seeds
fail that reading (its column is shown for information).
"""

from __future__ import annotations

import argparse
import glob
import json
import sys
from pathlib import Path

from ergn_rl.evaluation.outputs import inject
from ergn_rl.evaluation.stats import diff_ci, mean_ci

METRICS = (("coverage_final", "cells @ 200"), ("repaired", "repaired"),
           ("healthy_100", "healthy @ 100"))


def summaries(pattern: str) -> list[dict]:
    """The evaluation summaries of the run folders matching ``pattern``, in name order."""
    out = []
    for run in sorted(Path(p) for p in glob.glob(pattern)):
        path = next((p for p in (run / "evaluation_summary.json",
                                 run / "evaluation" / "summary.json") if p.exists()), None)
        if path is not None:
            out.append(json.loads(path.read_text()) | {"run": run.name})
    return out


def check(reference: list[dict], candidate: list[dict]) -> tuple[str, bool]:
    """Markdown table and whether the candidates' mean lands inside on every metric."""
    lines = ["| metric | reference: mean [95% CI] | candidate seeds | candidate mean | "
             "mean inside | seeds inside | Welch difference |", "|---|---|---|---|---|---|---|"]
    passed = True
    for key, label in METRICS:
        ref = mean_ci([r[f"{key}_mean"] for r in reference])
        lo, hi = ref["mean"] - ref["ci95"], ref["mean"] + ref["ci95"]
        values = [c[f"{key}_mean"] for c in candidate]
        inside = [lo <= v <= hi for v in values]
        mean = sum(values) / len(values)
        passed &= lo <= mean <= hi
        d = diff_ci(values, [r[f"{key}_mean"] for r in reference])
        welch = f"{d['diff']:+.1f}" + (f" ± {d['ci95']:.1f}" if d["ci95"] == d["ci95"] else "")
        lines.append(f"| {label} | {ref['mean']:.1f} [{lo:.1f}, {hi:.1f}] | "
                     f"{', '.join(f'{v:.1f}' for v in values)} | {mean:.1f} | "
                     f"{'yes' if lo <= mean <= hi else 'no'} | {sum(inside)} of {len(values)} | "
                     f"{welch} |")
    return "\n".join(lines), passed


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("reference")
    parser.add_argument("candidate")
    parser.add_argument("--out", type=Path, default=None, help="also write the table here")
    parser.add_argument("--inject", type=Path, default=None,
                        help="also write it between the <!-- NAME:start/end --> markers here")
    parser.add_argument("--name", default="speed_check", help="the markers' NAME")
    args = parser.parse_args(argv)
    reference, candidate = summaries(args.reference), summaries(args.candidate)
    if len(reference) < 2 or not candidate:
        parser.error(f"need two or more evaluated reference runs and one or more candidates; "
                     f"found {len(reference)} matching {args.reference!r} and "
                     f"{len(candidate)} matching {args.candidate!r}")
    table, passed = check(reference, candidate)
    verdict = (f"{'PASS' if passed else 'FAIL'}: {len(candidate)} candidate seeds against "
               f"{len(reference)} reference seeds")
    print(f"{table}\n\n{verdict}")
    if args.out:
        args.out.write_text(f"{table}\n\n{verdict}\n")
    if args.inject:
        inject(f"{table}\n\n{verdict}", args.inject, name=args.name)
    return 0 if passed else 1


if __name__ == "__main__":
    sys.exit(main())
