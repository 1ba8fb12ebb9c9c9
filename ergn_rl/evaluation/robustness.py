"""Robustness maps: policies evaluated on a grid of fault conditions they were not trained on
(``scripts/robustness.sh``; the fault processes of ``docs/environment.md``).

    python -m ergn_rl.evaluation.robustness docs/results/robustness \
        --out docs/results/robustness --inject docs/results.md
    python -m ergn_rl.evaluation.robustness DIR --plan --policy RUN/policy.pt --scripted frontier
    python -m ergn_rl.evaluation.command PLAN    # a plan's evaluations, in one process

One evaluation (``python -m ergn_rl.evaluate``'s ``summary.json``) per method, run and condition:

| path under DIR                               | meaning                                      |
|----------------------------------------------|----------------------------------------------|
| ``evals/METHOD/RUN/CONDITION/summary.json``  | one policy on one condition                  |
| METHOD                                       | ``dgn-base``, ``ergn_lstm-guide_margin`` (the |
|                                              | recipe after ``-``), ``frontier``             |
| RUN                                          | the run folder (``p7_dgn_base_s0``), or       |
|                                              | ``eval`` for a scripted baseline              |
| CONDITION                                    | ``f0.01_l0.25_q0.5``: ``fault_rate``,         |
|                                              | ``link_drop``, ``loss_prob``                  |

Aggregates (:func:`aggregate`), per method and condition: the mean over runs of each run's mean
with the Student-t 95 % CI across runs; a method with one run (a scripted baseline) shows its
mean with its per-episode CI. A metric of a process that is off (``breakdowns`` at
``fault_rate`` 0, ``lost`` at ``loss_prob`` 0) is 0. Degradation (:func:`degradation`): the
drop in cells at the last step from the no-fault condition to each single-fault extreme (the
largest value of one parameter, the others 0); paired over runs for several runs, Welch over
episodes for one.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
from pathlib import Path

import yaml

from ergn_rl.config.recipes import recipe_of
from ergn_rl.evaluation.outputs import inject
from ergn_rl.evaluation.stats import mean_ci, t_critical
from ergn_rl.policies.factory import policy_label

#: the fault parameters, in condition-name order, with their letter and the default grid
PARAMS = (("fault_rate", "f", (0.0, 0.005, 0.01, 0.02)), ("link_drop", "l", (0.0, 0.25, 0.5)),
          ("loss_prob", "q", (0.0, 0.5)))
#: (summary key, column label) of the aggregated metrics
METRICS = (("coverage_final", "cells @ 200"), ("repaired", "repaired"), ("lost", "lost"),
           ("breakdowns", "breakdowns"), ("healthy_100", "healthy @ 100"))
#: a metric that is absent, and 0, while its process is off
OFF_IS_ZERO = {"breakdowns": "fault_rate", "lost": "loss_prob"}
ORDER = ("random", "dqn", "dgn", "ergn", "ergn_lstm", "dqn-base", "dgn-base", "ergn-base",
         "ergn_lstm-base", "dqn-guide_margin", "dgn-guide_margin", "ergn-guide_margin",
         "ergn_lstm-guide_margin", "ergn_lstm-guide_margin_faults", "qmix-guide_margin",
         "vdn-guide_margin", "ippo-guide_margin", "mappo-guide_margin",
         "mappo_ergn-guide_margin", "local_frontier", "frontier")
NAN = float("nan")


def condition_name(condition: dict) -> str:
    """``{"fault_rate": 0.01, "link_drop": 0.25, "loss_prob": 0}`` -> ``f0.01_l0.25_q0``."""
    return "_".join(f"{letter}{float(condition.get(name, 0)):g}" for name, letter, _ in PARAMS)


def parse_condition(name: str) -> dict:
    """The inverse of :func:`condition_name`."""
    parts = name.split("_")
    return {p: float(part[len(letter):]) for (p, letter, _), part in zip(PARAMS, parts)}


def grid(values: dict | None = None) -> list[dict]:
    """Every condition of the grid (``values``: parameter -> its values; default the
    :data:`PARAMS` grid), ``fault_rate`` varying fastest."""
    values = {name: tuple(float(v) for v in (values or {}).get(name, default))
              for name, _, default in PARAMS}
    out = [{}]
    for name, _, _ in PARAMS:
        out = [{**c, name: v} for v in values[name] for c in out]
    return [{name: c[name] for name, _, _ in PARAMS} for c in out]


def method_label(method: str) -> str:
    """``ergn_lstm-guide_margin`` -> ``ergn_lstm [guide_margin]`` (the report's labels)."""
    algo, _, recipe = method.partition("-")
    return f"{algo} [{recipe}]" if recipe else algo


def policy_method(policy: Path) -> tuple[str, str]:
    """``(METHOD, RUN)`` of a kept policy (``RUN/policy.pt``) or a checkpoint
    (``RUN/checkpoints/X.pt``), from the run's ``config.yaml``."""
    run = policy.parent.parent if policy.parent.name == "checkpoints" else policy.parent
    cfg = yaml.safe_load((run / "config.yaml").read_text())
    recipe = recipe_of(cfg.get("recipe_name"))
    algo = policy_label(cfg["algo"])  # mappo_ergn: MAPPO over the ERGN body
    return (algo if recipe is None else f"{algo}-{recipe}"), run.name


def plan(root: Path, policies: list[Path], scripted: list[str], conditions: list[dict]
         ) -> list[str]:
    """One line per evaluation still missing under ``root/evals``: its folder, then the
    ``ergn_rl.evaluate`` arguments of its policy and condition (space-separated)."""
    sources = [(*policy_method(p), f"checkpoint={p}") for p in policies]
    sources += [(name, "eval", f"algo={name}") for name in scripted]
    lines = []
    for method, run, source in sources:
        for c in conditions:
            out = root / "evals" / method / run / condition_name(c)
            if not (out / "summary.json").exists():
                lines.append(" ".join([str(out), source,
                                       *(f"env.{k}={v:g}" for k, v in c.items())]))
    return lines


def load_evaluations(root: Path) -> dict[str, dict[str, dict[str, dict]]]:
    """``{method: {run: {condition: summary}}}`` of every ``evals/*/*/*/summary.json``."""
    out: dict = {}
    for path in sorted((root / "evals").glob("*/*/*/summary.json")):
        cond, run, method = path.parent.name, path.parent.parent.name, path.parents[2].name
        out.setdefault(method, {}).setdefault(run, {})[cond] = json.loads(path.read_text())
    return out


def _value(summary: dict, metric: str, cond: str, stat: str = "mean") -> float:
    """A summary's ``metric_stat``; 0 for a fault count whose process is off."""
    key = f"{metric}_{stat}"
    if key in summary:
        return float(summary[key])
    process = OFF_IS_ZERO.get(metric, "")
    return 0.0 if process and parse_condition(cond)[process] == 0 else NAN


def cell(runs: dict[str, dict], metric: str, cond: str) -> dict:
    """``{"mean", "ci95", "runs"}`` of one method's ``metric`` on ``cond``: across runs (t CI),
    or one run's mean with its per-episode CI."""
    summaries = [r[cond] for r in runs.values() if cond in r]
    values = [v for v in (_value(s, metric, cond) for s in summaries) if v == v]
    if len(values) == 1:
        return {"mean": values[0], "ci95": _value(summaries[0], metric, cond, "ci95"), "runs": 1}
    s = mean_ci(values)
    return {"mean": s["mean"], "ci95": s["ci95"], "runs": s["n"]}


def methods_in_order(evals: dict) -> list[str]:
    """The methods, in :data:`ORDER` (others after, by name)."""
    return sorted(evals, key=lambda m: (ORDER.index(m) if m in ORDER else len(ORDER), m))


def conditions_of(evals: dict) -> list[str]:
    """Every condition evaluated for any method, in grid order (``fault_rate`` fastest)."""
    names = {c for runs in evals.values() for r in runs.values() for c in r}
    order = [p for p, _, _ in PARAMS][::-1]
    return sorted(names, key=lambda n: tuple(parse_condition(n)[p] for p in order))


def aggregate(evals: dict) -> list[dict]:
    """One row per method and condition: the parameters and, per :data:`METRICS` entry,
    ``KEY_mean``, ``KEY_ci95``; ``runs``: how many runs had the condition."""
    rows = []
    for method in methods_in_order(evals):
        for cond in conditions_of(evals):
            runs = evals[method]
            n = sum(cond in r for r in runs.values())
            if not n:
                continue
            row = {"method": method_label(method), "condition": cond, **parse_condition(cond),
                   "runs": n}
            for key, _ in METRICS:
                c = cell(runs, key, cond)
                row[f"{key}_mean"], row[f"{key}_ci95"] = c["mean"], c["ci95"]
            rows.append(row)
    return rows


def welch(a: dict, b: dict, metric: str) -> float:
    """Welch's 95 % half-width of ``mean(a) - mean(b)`` from two summaries' std and
    episodes (NaN with fewer than two episodes on a side)."""
    na, nb = a.get("episodes", 0), b.get("episodes", 0)
    if na < 2 or nb < 2:
        return NAN
    va, vb = a[f"{metric}_std"] ** 2 / na, b[f"{metric}_std"] ** 2 / nb
    denom = va ** 2 / (na - 1) + vb ** 2 / (nb - 1)
    df = (va + vb) ** 2 / denom if denom else float(na + nb - 2)
    return t_critical(max(1, math.floor(df))) * math.sqrt(va + vb)


def extremes(evals: dict) -> dict[str, str]:
    """Each fault parameter -> the condition of its largest evaluated value, the others 0."""
    conds = conditions_of(evals)
    out = {}
    for name, _, _ in PARAMS:
        single = [c for c in conds if all(v == 0 for p, v in parse_condition(c).items()
                                          if p != name) and parse_condition(c)[name] > 0]
        if single:
            out[name] = max(single, key=lambda c: parse_condition(c)[name])
    return out


def degradation(evals: dict, metric: str = "coverage_final") -> list[dict]:
    """Per method and fault parameter: ``{"method", "fault", "value", "base", "extreme",
    "drop", "drop_ci95", "drop_pct", "runs"}``, the drop of ``metric`` from the no-fault
    condition to the parameter's single-fault extreme (:func:`extremes`); positive: it lost."""
    base = condition_name({})
    rows = []
    for method in methods_in_order(evals):
        runs = evals[method]
        for fault, cond in extremes(evals).items():
            pairs = [(r[base][f"{metric}_mean"], r[cond][f"{metric}_mean"], r)
                     for r in runs.values() if base in r and cond in r]
            if not pairs:
                continue
            drops = mean_ci([b - e for b, e, _ in pairs])
            ci = drops["ci95"] if len(pairs) > 1 else welch(pairs[0][2][base],
                                                           pairs[0][2][cond], metric)
            b0 = mean_ci([b for b, _, _ in pairs])["mean"]
            rows.append({"method": method_label(method), "fault": fault,
                         "value": parse_condition(cond)[fault], "base": b0,
                         "extreme": mean_ci([e for _, e, _ in pairs])["mean"],
                         "drop": drops["mean"], "drop_ci95": ci,
                         "drop_pct": 100 * drops["mean"] / b0 if b0 else NAN,
                         "runs": len(pairs)})
    return rows


def _pm(mean: float, ci: float, digits: int = 1) -> str:
    if mean != mean:
        return "-"
    return f"{mean:.{digits}f}" + (f" ± {ci:.{digits}f}" if ci == ci else "")


def _condition_text(cond: str) -> str:
    return ", ".join(f"{k} {v:g}" for k, v in parse_condition(cond).items())


def full_table(rows: list[dict]) -> str:
    """Markdown: one line per method and condition, every :data:`METRICS` column."""
    head = ["method", "fault_rate", "link_drop", "loss_prob", "runs"] + [m[1] for m in METRICS]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        cells = [_pm(r[f"{k}_mean"], r[f"{k}_ci95"]) for k, _ in METRICS]
        lines.append(f"| {r['method']} | {r['fault_rate']:g} | {r['link_drop']:g} | "
                     f"{r['loss_prob']:g} | {r['runs']} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def cells_table(rows: list[dict], key: str = "coverage_final") -> str:
    """Markdown: one line per condition, one column per method, ``key`` mean ± CI."""
    methods = list(dict.fromkeys(r["method"] for r in rows))
    conds = list(dict.fromkeys(r["condition"] for r in rows))
    by = {(r["method"], r["condition"]): r for r in rows}
    lines = ["| fault_rate | link_drop | loss_prob | " + " | ".join(methods) + " |",
             "|" + "---|" * (3 + len(methods))]
    for cond in conds:
        c = parse_condition(cond)
        vals = [_pm(by[m, cond][f"{key}_mean"], by[m, cond][f"{key}_ci95"], 0)
                if (m, cond) in by else "-" for m in methods]
        lines.append(f"| {c['fault_rate']:g} | {c['link_drop']:g} | {c['loss_prob']:g} | "
                     + " | ".join(vals) + " |")
    return "\n".join(lines)


#: the smallest drop is named among the methods whose no-fault cells reach this share of the
#: best method's (random, and a policy that hovers in a cluster, would win by exploring nothing)
EXPLORES = 0.5


def degradation_table(rows: list[dict]) -> str:
    """Markdown: per method, its no-fault cells and the drop (± 95 % CI, % of the no-fault
    cells) under each single-fault extreme; then the method that drops least under each, among
    those that explore at least :data:`EXPLORES` of the best no-fault cells."""
    faults = list(dict.fromkeys((r["fault"], r["value"]) for r in rows))
    by = {(r["method"], r["fault"]): r for r in rows}
    methods = list(dict.fromkeys(r["method"] for r in rows))
    lines = ["| method | runs | cells, no fault | " + " | ".join(
        f"drop at {f} {v:g}" for f, v in faults) + " |", "|" + "---|" * (3 + len(faults))]
    for m in methods:
        first = next(r for r in rows if r["method"] == m)
        drops = [f"{_pm(by[m, f]['drop'], by[m, f]['drop_ci95'])} ({by[m, f]['drop_pct']:.0f} %)"
                 if (m, f) in by else "-" for f, _ in faults]
        lines.append(f"| {m} | {first['runs']} | {first['base']:.1f} | " + " | ".join(drops)
                     + " |")
    least, best = [], max(r["base"] for r in rows)
    for f, v in faults:
        cand = [r for r in rows if r["fault"] == f and r["base"] >= EXPLORES * best]
        if cand:
            cells = min(cand, key=lambda r: r["drop"])
            share = min(cand, key=lambda r: r["drop_pct"])
            least.append(f"{f} {v:g}: {cells['method']} ({_pm(cells['drop'], cells['drop_ci95'])}"
                         f" cells), relative: {share['method']} ({share['drop_pct']:.0f} %)")
    if least:
        lines += ["", f"Smallest drop (among the methods that explore at least "
                  f"{EXPLORES:.0%} of the best no-fault cells; the others explore too little "
                  f"to lose much): " + "; ".join(least) + "."]
    return "\n".join(lines)


def write_rows(rows: list[dict], path: Path) -> None:
    """CSV of ``rows`` (the first row's keys as the header)."""
    with open(path, "w", newline="") as fh:
        if rows:
            w = csv.DictWriter(fh, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows({k: f"{v:.4g}" if isinstance(v, float) else v for k, v in r.items()}
                        for r in rows)


def robustness_markdown(rows: list[dict], drops: list[dict], figures: str) -> str:
    """The section's tables and figure links (``figures``: the folder of the figures, as the
    markdown file links it)."""
    prefix = f"{figures}/" if figures not in ("", ".") else ""
    return (f"Explored cells at step 200 (mean over seeds ± 95 % CI; a scripted baseline: "
            f"over episodes):\n\n{cells_table(rows)}\n\nDrop in cells at step 200 from the "
            f"no-fault condition to each single-fault extreme (the others 0; paired over seeds, "
            f"Welch over episodes for a scripted baseline; positive: fewer cells):\n\n"
            f"{degradation_table(drops) if drops else '-'}\n\n"
            f"![robustness heatmaps]({prefix}heatmap.png)\n"
            f"![cells against each fault]({prefix}lines.png)"
            + (f"\n\nEvery metric (repairs, lost UAVs, breakdowns, healthy UAVs at step 100) per "
               f"method and condition: [robustness.md]({prefix}robustness.md)." if prefix else ""))


def make_robustness(root: Path, out: Path) -> tuple[Path, list[dict], list[dict]]:
    """Write ``robustness.csv``, ``degradation.csv``, ``robustness.md``, ``heatmap.png`` and
    ``lines.png`` into ``out``; return ``(md path, rows, degradation rows)``."""
    from ergn_rl.evaluation.plots import plot_fault_lines, plot_heatmaps

    evals = load_evaluations(root)
    if not evals:
        raise FileNotFoundError(f"no evaluations under {root}/evals/*/*/*/summary.json")
    out.mkdir(parents=True, exist_ok=True)
    rows, drops = aggregate(evals), degradation(evals)
    write_rows(rows, out / "robustness.csv")
    write_rows(drops, out / "degradation.csv")
    plot_heatmaps(rows, out / "heatmap.png")
    plot_fault_lines(rows, out / "lines.png")
    (out / "robustness.md").write_text(
        f"# Robustness to faults beyond the battery\n\n{robustness_markdown(rows, drops, '')}"
        f"\n\n## Every metric\n\n{full_table(rows)}\n")
    return out / "robustness.md", rows, drops


def _words(text: str) -> list[str]:
    """``"0, 0.5 1"`` -> ``["0", "0.5", "1"]`` (commas or blanks)."""
    return text.replace(",", " ").split()


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m ergn_rl.evaluation.robustness",
                                     description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("dir", type=Path, help="the robustness folder (its evals/ tree)")
    parser.add_argument("--out", type=Path, default=None, help="output folder (default DIR)")
    parser.add_argument("--inject", type=Path, action="append", default=[],
                        help="write the tables between this markdown file's "
                             "<!-- robustness:start/end --> markers (repeatable)")
    parser.add_argument("--plan", action="store_true",
                        help="print the evaluations still missing instead (one per line: "
                             "folder, then ergn_rl.evaluate arguments)")
    parser.add_argument("--policy", type=Path, action="append", default=[],
                        help="with --plan: a policy .pt (repeatable)")
    parser.add_argument("--scripted", default="", help="with --plan: scripted baselines")
    for name, _, default in PARAMS:
        parser.add_argument(f"--{name.replace('_', '-')}s", dest=name,
                            default=" ".join(f"{v:g}" for v in default),
                            help=f"with --plan: the {name} values (default %(default)s)")
    return parser


def main(argv: list[str] | None = None) -> None:
    parser = _parser()
    args = parser.parse_args(argv)
    if args.plan:
        conds = grid({name: tuple(map(float, _words(getattr(args, name))))
                      for name, _, _ in PARAMS})
        lines = plan(args.dir, args.policy, _words(args.scripted), conds)
        if lines:
            print("\n".join(lines))
        return
    out = args.out or args.dir
    try:
        path, rows, drops = make_robustness(args.dir, out)
    except FileNotFoundError as err:
        parser.error(str(err))
    for target in args.inject:
        figures = Path(os.path.relpath(out.resolve(), target.resolve().parent)).as_posix()
        inject(robustness_markdown(rows, drops, figures), target, name="robustness")
    print(f"robustness written to {path}")


if __name__ == "__main__":
    main()
