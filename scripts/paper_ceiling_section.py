"""The markdown section of issue 25 ("Can the paper's own method reach the paper's numbers?"),
from a search folder and the kept confirmation runs:

    python scripts/paper_ceiling_section.py SWEEP RUNS OUT.md

SWEEP: the search (``trials.csv``, ``best.yaml``, ``importance.csv`` of ``python -m
ergn_rl.search``); RUNS: the confirmation runs kept by ``scripts/keep_run.sh``
(``c_<algo>_paper_tuned_s<seed>/evaluation_summary.json``), which may not exist yet. Writes the
trial table, the best choices, the importance, the cost and the 4 x 5 confirmation beside the
paper's figures; parts whose inputs are missing say so.
"""

from __future__ import annotations

import csv
import json
import re
import sys
from pathlib import Path

import yaml

from ergn_rl.evaluation.stats import mean_ci

PAPER_CELLS = {"dqn": 300, "dgn": 500, "ergn": 550, "ergn_lstm": 600}
VARIANTS = tuple(PAPER_CELLS)


def read_csv(path: Path) -> list[dict]:
    if not path.is_file():
        return []
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def trial_table(rows: list[dict]) -> list[str]:
    """The trials, best first; each parameter one column."""
    if not rows:
        return ["(no trials yet: run `python -m ergn_rl.search space=paper_open`)"]
    fixed = {"number", "state", "value", "dir", "seed", "train_seconds", "wall_seconds",
             "retry_of"}
    params = [k for k in rows[0] if k not in fixed]
    done = sorted((r for r in rows if r["state"] == "COMPLETE"),
                  key=lambda r: -float(r["value"]))
    head = ["trials/", "cells (validation)", "train min", *(f"`{p}`" for p in params)]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in done:
        minutes = float(r["train_seconds"]) / 60 if r["train_seconds"] else float("nan")
        cells = [r["dir"], f"{float(r['value']):.1f}", f"{minutes:.0f}",
                 *(short(r[p]) for p in params)]
        lines.append("| " + " | ".join(cells) + " |")
    other = len(rows) - len(done)
    if other:
        lines.append(f"\n{other} trial(s) did not complete (interrupted and retried, or failed): "
                     "`trials.csv` lists them.")
    return lines


def short(text: str) -> str:
    try:
        x = float(text)
    except ValueError:
        return text
    return f"{int(x)}" if x.is_integer() and abs(x) >= 1 else f"{x:.3g}"


def best_lines(sweep: Path) -> list[str]:
    path = sweep / "best.yaml"
    if not path.is_file():
        return ["(no completed trial yet)"]
    best = yaml.safe_load(path.read_text())
    return [f"Trial {best['dir']} scored **{best['value']:.1f} cells** ({best['objective']}):",
            "", "```", *best["overrides"], "```"]


def importance_lines(sweep: Path) -> list[str]:
    rows = read_csv(sweep / "importance.csv")
    if not rows:
        return ["(too few completed trials for Optuna's importance)"]
    lines = ["| choice | importance |", "|---|---|"]
    lines += [f"| `{r['param']}` | {float(r['importance']):.2f} |" for r in rows]
    return lines


def cost_line(rows: list[dict]) -> str:
    seconds = sum(float(r["train_seconds"]) for r in rows if r.get("train_seconds"))
    done = sum(r["state"] == "COMPLETE" for r in rows)
    return (f"The search cost {seconds / 3600:.1f} hours of training ({done} completed trials, "
            f"one thread each).")


def confirmation(runs: Path) -> dict[str, list[float]]:
    """Per variant, the per-seed test means of the kept confirmation runs."""
    out: dict[str, list[float]] = {v: [] for v in VARIANTS}
    for path in sorted(runs.glob("*/evaluation_summary.json")):
        m = re.fullmatch(r"c_(\w+?)_paper_tuned_s(\d+)", path.parent.name)
        if m and m.group(1) in out:
            out[m.group(1)].append(json.loads(path.read_text())["coverage_final_mean"])
    return out


def confirmation_lines(runs: Path) -> list[str]:
    cells = confirmation(runs)
    if not any(cells.values()):
        return ["(no confirmation runs yet: they train from `recipe=paper_tuned`)"]
    lines = ["| variant | seeds | cells @ last step (test) | per seed | paper | reaches it? |",
             "|---|---|---|---|---|---|"]
    for v in VARIANTS:
        if not cells[v]:
            continue
        s = mean_ci(cells[v])
        ci = f" ± {s['ci95']:.1f}" if s["n"] > 1 else ""
        reach = "yes" if s["mean"] >= PAPER_CELLS[v] else \
            f"no ({s['mean'] - PAPER_CELLS[v]:+.0f})"
        lines.append(f"| {v} | {s['n']} | {s['mean']:.1f}{ci} | "
                     + ", ".join(f"{c:.0f}" for c in cells[v])
                     + f" | ~{PAPER_CELLS[v]} | {reach} |")
    return lines


def section(sweep: Path, runs: Path) -> str:
    rows = read_csv(sweep / "trials.csv")
    parts = [
        "### The search", "", *trial_table(rows), "", cost_line(rows), "",
        "![score against each choice](results/paper_ceiling/slice.png)",
        "![importance](results/paper_ceiling/importance.png)", "",
        "### The best choices", "", *best_lines(sweep), "",
        "### Which choices mattered (Optuna's importance)", "", *importance_lines(sweep), "",
        "### The confirmation: `recipe=paper_tuned`, 5 new seeds, test episodes", "",
        *confirmation_lines(runs), "",
    ]
    return "\n".join(parts) + "\n"


def inject(text: str, doc: Path) -> bool:
    """Put ``text`` between ``<!-- paper_ceiling:start -->`` and ``:end -->`` of ``doc``
    (False, and ``doc`` untouched, without those markers)."""
    old = doc.read_text() if doc.is_file() else ""
    start, end = "<!-- paper_ceiling:start -->\n", "<!-- paper_ceiling:end -->"
    if start not in old or end not in old:
        return False
    head, rest = old.split(start, 1)
    doc.write_text(head + start + text + end + rest.split(end, 1)[1])
    return True


def main(argv: list[str]) -> None:
    if len(argv) not in (3, 4):
        sys.exit("usage: python scripts/paper_ceiling_section.py SWEEP RUNS OUT.md [DOC.md]")
    sweep, runs, out = (Path(a) for a in argv[:3])
    out.parent.mkdir(parents=True, exist_ok=True)
    text = section(sweep, runs)
    out.write_text(text)
    print(f"wrote {out}")
    if len(argv) == 4:
        done = inject(text, Path(argv[3]))
        print(f"{'injected into' if done else 'no paper_ceiling markers in'} {argv[3]}")


if __name__ == "__main__":
    main(sys.argv[1:])
