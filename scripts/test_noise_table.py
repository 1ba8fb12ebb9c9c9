"""The bookkeeping of scripts/test_noise.sh (test-time action noise, each UAV its own coin).

    python scripts/test_noise_table.py choose --work W --out O --eps 0 0.01 -- RUN ...
    python scripts/test_noise_table.py keep --work W --out O [--inject docs/results.md]

``choose`` reads every run's validation evaluations (``W/val/<run>/eps<eps>/summary.json``),
writes ``O/validation.csv`` (method, seed, eps, cells, repairs, healthy_100) and picks one eps
per method (the run folder's name without ``_s<seed>``) by the mean of its seeds' cells at the
last step, ties to the smaller eps: ``O/chosen.txt`` ("RUN EPS" per line). ``keep`` makes the
run folders from the test evaluations (``W/test/<run>/eps<eps>``): ``O/runs/<method>_eps<eps>
_s<seed>/`` at the chosen eps (none where it is 0) and ``O/greedy/<method>_s<seed>/``, each in
the layout ``scripts/keep_run.sh`` writes (training files from the kept run, the evaluation's as
``evaluation_*``), then the two tables (validation; test, greedy against noise, 95 % intervals
over seeds) -> ``O/test_noise.md`` and the ``<!-- test_noise:start/end -->`` markers.
"""

from __future__ import annotations

import argparse
import csv
import json
import re
import shutil
import sys
from pathlib import Path

import yaml

from ergn_rl.evaluation.outputs import inject, portable
from ergn_rl.evaluation.stats import mean_ci
from ergn_rl.report import _variant_label

TRAINING_FILES = ("config.yaml", "metrics.csv", "summary.json", "selection.csv")
EVAL_FILES = {"summary.json": "evaluation_summary.json",
              "coverage_curve.csv": "evaluation_coverage_curve.csv",
              "episodes.csv": "evaluation_episodes.csv"}


def method_seed(run: Path) -> tuple[str, int]:
    m = re.fullmatch(r"(.+)_s(\d+)", run.name)
    if not m:
        raise SystemExit(f"error: {run} is not named <method>_s<seed>")
    return m.group(1), int(m.group(2))


def summary(work: Path, split: str, run: Path, eps: str) -> dict | None:
    path = work / split / run.name / f"eps{eps}" / "summary.json"
    return json.loads(path.read_text()) if path.exists() else None


def choose(work: Path, out: Path, eps_list: list[str], runs: list[Path]) -> None:
    rows, by_method = [], {}
    for run in runs:
        method, seed = method_seed(run)
        by_method.setdefault(method, []).append(run)
        for eps in eps_list:
            s = summary(work, "val", run, eps)
            if s is None:
                raise SystemExit(f"error: no validation evaluation of {run} at eps {eps}")
            rows.append({"method": method, "seed": seed, "eps": eps,
                         "cells": s["coverage_final_mean"], "repairs": s["repaired_mean"],
                         "healthy_100": s["healthy_100_mean"]})
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "validation.csv", "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    lines = []
    for method, members in sorted(by_method.items()):
        means = {e: mean_ci([r["cells"] for r in rows if r["method"] == method
                             and r["eps"] == e])["mean"] for e in eps_list}
        best = min(eps_list, key=lambda e: (-means[e], float(e)))  # ties -> the smaller eps
        print(f"{method}: " + ", ".join(f"eps {e} {means[e]:.1f}" for e in eps_list)
              + f" -> eps {best}")
        lines += [f"{run} {best}" for run in members]
    (out / "chosen.txt").write_text("\n".join(lines) + "\n")


def keep_folder(run: Path, evaluation: Path, dst: Path, note: dict) -> None:
    """``run``'s training files (``metrics.csv``: its header and last row only, the full one
    stays in ``run``) and ``evaluation``'s files as ``evaluation_*``, plus ``noise.json``."""
    dst.mkdir(parents=True)
    for name in TRAINING_FILES:
        if (run / name).exists():
            shutil.copy(run / name, dst / name)
    lines = (run / "metrics.csv").read_text().splitlines()
    (dst / "metrics.csv").write_text(f"{lines[0]}\n{lines[-1]}\n")
    for src, name in EVAL_FILES.items():
        shutil.copy(evaluation / src, dst / name)
    (dst / "noise.json").write_text(json.dumps(note, indent=2) + "\n")


def _ci(values: list[float], scale: float = 1.0, digits: int = 1) -> str:
    s = mean_ci([v * scale for v in values])
    if s["n"] < 2:
        return f"{s['mean']:.{digits}f}"
    return (f"{s['mean']:.{digits}f} [{s['mean'] - s['ci95']:.{digits}f}, "
            f"{s['mean'] + s['ci95']:.{digits}f}]")


def keep(work: Path, out: Path, target: Path | None) -> None:
    chosen = [line.split() for line in (out / "chosen.txt").read_text().splitlines() if line]
    for sub in ("runs", "greedy"):
        shutil.rmtree(out / sub, ignore_errors=True)  # rebuilt from the evaluations
    tests, labels = {}, {}
    for run_text, eps in chosen:
        run = Path(run_text)
        method, seed = method_seed(run)
        noisy, greedy = summary(work, "test", run, eps), summary(work, "test", run, "0")
        if noisy is None or greedy is None:
            raise SystemExit(f"error: no test evaluation of {run} at eps {eps} (and 0)")
        note = {"policy": portable(run / "policy.pt"), "metrics": portable(run / "metrics.csv"),
                "chosen_on": "validation.csv"}
        keep_folder(run, work / "test" / run.name / "eps0", out / "greedy" / run.name,
                    {**note, "act_epsilon": 0.0})
        if eps != "0":  # a greedy choice is the greedy folder itself
            keep_folder(run, work / "test" / run.name / f"eps{eps}",
                        out / "runs" / f"{method}_eps{eps}_s{seed}",
                        {**note, "act_epsilon": float(eps)})
        labels[method] = _variant_label(yaml.safe_load((run / "config.yaml").read_text()))
        tests.setdefault((labels[method], eps), []).append((seed, greedy, noisy))
    best = {labels[method_seed(Path(r))[0]]: e for r, e in chosen}
    text = validation_table(out, labels, best) + "\n\n" + test_table(tests)
    (out / "test_noise.md").write_text("# Test-time action noise\n\n" + text + "\n")
    print(text)
    if target is not None:
        inject(text, target, name="test_noise")


def validation_table(out: Path, labels: dict[str, str], best: dict[str, str]) -> str:
    """Mean cells at the last step over each method's seeds, per eps (bold: the choice)."""
    with open(out / "validation.csv") as fh:
        rows = list(csv.DictReader(fh))
    eps_list = sorted({r["eps"] for r in rows}, key=float)
    lines = ["| method (validation: cells @ 200) | seeds | "
             + " | ".join(f"eps {e}" for e in eps_list) + " | chosen |",
             "|---|---|" + "---|" * (len(eps_list) + 1)]
    for method, label in sorted(labels.items(), key=lambda kv: kv[1]):
        cells = []
        for e in eps_list:
            mine = [float(r["cells"]) for r in rows if r["method"] == method and r["eps"] == e]
            text = f"{mean_ci(mine)['mean']:.1f}"
            cells.append(f"**{text}**" if e == best[label] else text)
        seeds = len({r["seed"] for r in rows if r["method"] == method})
        lines.append(f"| {label} | {seeds} | " + " | ".join(cells) + f" | {best[label]} |")
    return "\n".join(lines)


def test_table(tests: dict) -> str:
    head = ["method (test)", "seeds", "cells @ 200 [95% CI]", "Δ cells, paired [95% CI]",
            "cells @ 100", "repaired", "healthy @ 100", "full map: % of episodes"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for (label, eps), members in sorted(tests.items()):
        greedy = [g for _, g, _ in members]
        rows = [(label, greedy, None)]
        if eps != "0":
            noisy = [n for _, _, n in members]
            tag = label[:-1] + f", eps {eps}]" if label.endswith("]") else f"{label} [eps {eps}]"
            diff = [n["coverage_final_mean"] - g["coverage_final_mean"]
                    for _, g, n in members]
            rows.append((tag, noisy, diff))
        for name, evals, diff in rows:
            col = {k: [e[f"{k}_mean"] for e in evals]
                   for k in ("coverage_final", "coverage_100", "repaired", "healthy_100")}
            full = [e["full_fraction"] for e in evals]
            lines.append("| " + " | ".join([
                name, str(len(evals)), _ci(col["coverage_final"]),
                _ci(diff) if diff else "-", _ci(col["coverage_100"]), _ci(col["repaired"]),
                _ci(col["healthy_100"], digits=2), _ci(full, 100.0, 1)]) + " |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("step", choices=("choose", "keep"))
    parser.add_argument("--work", type=Path, required=True)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--eps", nargs="+", default=["0"])
    parser.add_argument("--inject", type=Path, default=None)
    argv = sys.argv[1:]
    cut = argv.index("--") if "--" in argv else len(argv)  # the runs follow "--"
    args = parser.parse_args(argv[:cut])
    if args.step == "choose":
        choose(args.work, args.out, args.eps, [Path(r) for r in argv[cut + 1:]])
    else:
        keep(args.work, args.out, args.inject)


if __name__ == "__main__":
    main()
