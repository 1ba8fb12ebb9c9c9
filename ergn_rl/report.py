"""Turn a sweep's outputs into a results table and the paper's figures.

    python -m ergn_rl.report multirun/2026-12-12_16-00-00 [--out docs/results]
    python -m ergn_rl.report docs/results/runs docs/results/ablation/runs \
        --against recipe=base --name attribution --out docs/results/ablation

With ``--ranking`` it ranks every method with two or more evaluated runs by the IQM of its
cells over runs, with stratified-bootstrap intervals and the probability of improvement between
every pair (rliable; ``ergn_rl/evaluation/ranking.py``), and writes the evaluations in
marl-eval's JSON layout (``marl_eval.json``, ``ergn_rl/evaluation/marl_eval.py``)::

    python -m ergn_rl.report docs/results/runs docs/results/evaluations --ranking \
        --out docs/results/ranking --inject docs/results.md

With ``--against recipe=NAME`` (or ``algo=NAME``) it writes a comparison table instead: every
group of runs beside the same variant's ``recipe=NAME`` runs (or the same recipe's ``algo=NAME``
runs), with Welch 95% intervals on the differences (``ergn_rl/evaluation/compare.py``).

A *training run* is any folder under DIR holding ``metrics.csv`` and ``config.yaml`` (written by
``ergn_rl.train``); its evaluation is ``evaluation/summary.json`` when present (from
``ergn_rl.evaluate ... out_dir=RUN/evaluation``), else the end-of-training ``eval/summary.json``.
An *evaluation-only* folder (a ``summary.json`` with no ``metrics.csv``, e.g. a scripted
baseline) becomes a row of its own. Across seeds each cell shows the mean of the per-seed means
and its Student-t 95% CI.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import defaultdict
from pathlib import Path

import yaml

from ergn_rl.config.recipes import recipe_of
from ergn_rl.evaluation.aggregate import REPS
from ergn_rl.evaluation.compare import compare_groups, comparison_table, parse_against, split_label
from ergn_rl.evaluation.marl_eval import marl_eval_json
from ergn_rl.evaluation.outputs import inject, portable
from ergn_rl.evaluation.plots import (
    plot_bars,
    plot_coverage_curves,
    plot_differences,
    plot_ranking,
    plot_training_curves,
    read_csv,
)
from ergn_rl.evaluation.ranking import improvement_table, rank_methods, ranking_table
from ergn_rl.evaluation.stats import mean_ci
from ergn_rl.policies.factory import policy_label

ORDER = ("random", "dqn", "dgn", "ergn", "ergn_lstm", "qmix", "vdn", "ippo", "mappo", "mappo_ergn",
         "local_frontier", "frontier")
PAPER = {"dqn": ("~300", "<10", "~-100"), "dgn": ("~500", "10-50", "~-60"),
         "ergn": ("~550", "10-50", "~-50"), "ergn_lstm": ("~600", ">50", "~-40")}
COLUMNS = (("coverage_final", "cells @ last step"), ("coverage_100", "cells @ 100"),
           ("repaired", "repaired"), ("faults", "faults"), ("healthy_100", "healthy @ 100"),
           ("episode_return", "return / UAV"))
NAN = float("nan")


def order_key(label: str) -> tuple:
    """Rows in :data:`ORDER` of their variant (``dgn [base]`` beside ``dgn [guide_margin]``),
    then by label; generalisation rows (``ergn_lstm@uavs20``) and unknown ones last."""
    algo = split_label(label)[0]
    return (ORDER.index(algo) if algo in ORDER else 99, label)


def find_runs(root: Path | list[Path]) -> tuple[dict, dict]:
    """``(training, eval_only)``: variant -> list of run records, from one folder or several.
    A variant's seed found again in a later folder replaces the earlier run (a study rerun
    under a newer protocol: ``docs/results/ablation/runs`` then ``best_recipe/runs``)."""
    roots = root if isinstance(root, list) else [root]
    training, eval_only = defaultdict(list), defaultdict(list)
    found = {m: i for i, r in enumerate(roots) for m in r.rglob("metrics.csv")}
    for metrics in sorted(found):
        run = metrics.parent
        cfg = yaml.safe_load((run / "config.yaml").read_text())
        # a run folder as trained, or as kept by scripts/keep_run.sh (flat evaluation_* files)
        summary_path = next((p for p in (run / "evaluation" / "summary.json",
                                         run / "evaluation_summary.json",
                                         run / "eval" / "summary.json") if p.exists()), None)
        curve = None
        if summary_path:
            curve = (run / "evaluation_coverage_curve.csv" if summary_path.parent == run
                     else summary_path.parent / "coverage_curve.csv")
        train_summary = run / "summary.json"
        final_path = next((p for p in (run / "evaluation_final" / "summary.json",
                                       run / "evaluation_final_summary.json") if p.exists()),
                          run / "evaluation_final" / "summary.json")
        episodes = next((p for p in (run / "evaluation" / "episodes.csv",
                                     run / "evaluation_episodes.csv") if p.exists()), None)
        evaluation = json.loads(summary_path.read_text()) if summary_path else None
        eps = (evaluation or {}).get("act_epsilon", 0.0)  # evaluated under action noise
        label = _variant_label(cfg, eps)
        if not _keep_latest(training[label], cfg["seed"], found[metrics], run):
            continue
        training[label].append({"root": found[metrics], "episodes": episodes,
            "final_eval": json.loads(final_path.read_text()) if final_path.exists() else None,
            "dir": run, "seed": cfg["seed"], "metrics": read_csv(metrics),
            "eval": evaluation,
            "curve": curve,
            "train": json.loads(train_summary.read_text()) if train_summary.exists() else {}})
    for summary in sorted(p for r in roots for p in r.rglob("summary.json")):
        run = summary.parent
        if (run / "metrics.csv").exists() or (run.parent / "metrics.csv").exists():
            continue
        data = json.loads(summary.read_text())
        if "label" in data:
            episodes = run / "episodes.csv"
            eval_only[data["label"]].append({"dir": run, "eval": data,
                                             "episodes": episodes if episodes.exists() else None,
                                             "curve": run / "coverage_curve.csv"})
    return training, eval_only


def _keep_latest(records: list[dict], seed: int, root: int, run: Path) -> bool:
    """Whether the run of ``seed`` from folder number ``root`` belongs in ``records``: a run of
    the same seed from a later folder wins (the earlier one is removed, or this one skipped)."""
    for old in [r for r in records if r["seed"] == seed and r["root"] != root]:
        if old["root"] > root:
            print(f"report: {old['dir']} replaces {run} (seed {seed})", file=sys.stderr)
            return False
        print(f"report: {run} replaces {old['dir']} (seed {seed})", file=sys.stderr)
        records.remove(old)
    return True


def _cell(evals: list[dict], key: str, scale: float = 1.0) -> str:
    """Several runs: mean of their means ± t-CI across runs. One run: its mean ± its own
    per-episode CI (as in its summary)."""
    values = [e.get(f"{key}_mean", NAN) * scale for e in evals]
    values = [v for v in values if v == v]  # NaN: no such metric (older summaries) or no data
    if not values:
        return "-"
    if len(values) == 1:
        ci = evals[0].get(f"{key}_ci95", float("nan")) * scale
        return f"{values[0]:.1f}" + (f" ± {ci:.1f}" if ci == ci else "")
    s = mean_ci(values)
    return f"{s['mean']:.1f} ± {s['ci95']:.1f}"


def _variant_label(cfg: dict, act_epsilon: float = 0.0) -> str:
    """``dgn [guide_margin]``: the variant and its recipe by today's name (``dgn [base]`` for a
    run that recorded ``default``; ``dgn`` for a run older than recipes); a PPO or QMIX run on a
    non-MLP body is named for both (``mappo_ergn``); a run evaluated with ``act_epsilon`` names
    it too (``dgn [guide_margin, eps 0.01]``)."""
    recipe = recipe_of(cfg.get("recipe_name"))
    name = policy_label(cfg["algo"])
    tags = [] if recipe is None else [recipe]
    tags += [f"eps {act_epsilon:g}"] if act_epsilon else []
    return f"{name} [{', '.join(tags)}]" if tags else name


def build_table(training: dict, eval_only: dict) -> tuple[str, list[dict]]:
    header = ["variant", "seeds"] + [c[1] for c in COLUMNS] + \
        ["full map: % of episodes", "full map: step", "train min", "paper cells",
         "paper repaired", "paper reward"]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    rows = []
    groups = {**{k: ("train", v) for k, v in training.items()},
              **{k: ("eval", v) for k, v in eval_only.items() if k not in training}}
    for name in sorted(groups, key=order_key):
        kind, runs = groups[name]
        evals = [r["eval"] for r in runs if r.get("eval")]
        cells = [_cell(evals, key) for key, _ in COLUMNS]
        full = [f"{mean_ci([100 * e['full_fraction'] for e in evals])['mean']:.0f} %",
                _cell(evals, "full_step")]
        seconds = [r["train"]["train_seconds"] / 60 for r in runs
                   if r.get("train", {}).get("train_seconds")]
        minutes = _cell([{"t_mean": m} for m in seconds], "t") if kind == "train" else "-"
        paper = PAPER.get(split_label(name)[0], ("-", "-", "-"))
        n = len(evals) if kind == "train" else "eval"
        lines.append("| " + " | ".join([name, str(n), *cells, *full, minutes, *paper]) + " |")
        rows.append({"variant": name, "runs": len(evals),
                     **{f"{k}_mean": mean_ci([e.get(f'{k}_mean', NAN) for e in evals])["mean"]
                        for k, _ in COLUMNS},
                     **{f"{k}_ci95": mean_ci([e.get(f'{k}_mean', NAN) for e in evals])["ci95"]
                        for k, _ in COLUMNS}})
    return "\n".join(lines), rows


def build_seed_table(training: dict, names: list[str] | None = None) -> str:
    """Per-seed cells at the last step / repairs of each run's evaluated checkpoint, with the
    last checkpoint's cells beside it when ``evaluation_final/`` exists; one row per group of
    ``names`` in that order (default: every group, in the main table's order)."""
    if names is None:
        names = sorted(training, key=order_key)
    runs = {k: sorted((r for r in training[k] if r.get("eval")), key=lambda r: r["seed"])
            for k in names}
    seeds = sorted({r["seed"] for v in runs.values() for r in v})
    lines = ["| variant | " + " | ".join(f"seed {s}" for s in seeds) + " |",
             "|---|" + "---|" * len(seeds)]
    for name in names:
        by_seed = {r["seed"]: r for r in runs[name]}
        cells = []
        for seed in seeds:
            r = by_seed.get(seed)
            if r is None:
                cells.append("-")
                continue
            text = f"{r['eval']['coverage_final_mean']:.0f} / {r['eval']['repaired_mean']:.1f}"
            if r.get("final_eval"):
                last = r["final_eval"]
                text += f" (last: {last['coverage_final_mean']:.0f} / {last['repaired_mean']:.1f})"
            cells.append(text)
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def mean_curve(paths: list[Path], out: Path) -> Path:
    """Average several coverage_curve.csv files (per-seed means) into one, CI across seeds."""
    curves = [read_csv(p) for p in paths]
    n = min(len(c["step"]) for c in curves)
    with open(out, "w") as fh:
        fh.write("step,mean,std,ci95\n")
        for t in range(n):
            s = mean_ci([c["mean"][t] for c in curves])
            ci = s["ci95"] if s["n"] > 1 else curves[0]["ci95"][t]
            fh.write(f"{t},{s['mean']:.3f},{s['std']:.3f},{ci:.3f}\n")
    return out


def write_csv(rows: list[dict], path: Path) -> None:
    """One line per row dict (the first row's keys as the header; floats to 3 decimals); an
    empty file for no rows."""
    with open(path, "w") as fh:
        if rows:
            fh.write(",".join(rows[0]) + "\n")
            for r in rows:
                fh.write(",".join(f"{v:.3f}" if isinstance(v, float) else str(v)
                                  for v in r.values()) + "\n")


def _against_title(against: str) -> str:
    field, value = parse_against(against)
    return (f"each row against the same recipe's {value}" if field == "algo"
            else f"each row against the same variant's recipe={value}")


def make_comparison(roots: list[Path], out: Path, against: str, name: str,
                    order: tuple[str, ...] = (), only: tuple[str, ...] = ()
                    ) -> tuple[Path, dict[str, str]]:
    """Write ``out/NAME.md`` and ``out/NAME.csv``: the evaluated training runs under ``roots``
    compared ``against`` a reference recipe or variant; return ``(md path, {"results": markdown
    table, "seeds": per-seed table of the same rows})``, as :func:`make_report` does.
    ``only``: keep these variants (``against=recipe=...``) or recipes (``against=algo=...``)."""
    training, _ = find_runs(roots)
    groups = {k: [r["eval"] for r in v if r.get("eval")] for k, v in training.items()}
    rows = compare_groups({k: v for k, v in groups.items() if v}, against, order=order,
                          only=only)
    if not rows:
        raise FileNotFoundError(f"no evaluated runs with a {against} reference under "
                                f"{', '.join(map(str, roots))}")
    out.mkdir(parents=True, exist_ok=True)
    table = comparison_table(rows)
    write_csv(rows, out / f"{name}.csv")
    figure = plot_differences(rows, (("coverage_final", "cells @ 200"), ("repaired", "repaired"),
                                     ("healthy_100", "healthy @ 100")),
                              out / f"{name}.png", _against_title(against))
    label = {split_label(k): k for k in training}
    seeds = build_seed_table(training, [label[r["algo"], r["recipe"]] for r in rows])
    (out / f"{name}.md").write_text(
        f"# {name}: runs compared against {against}\n\nMean of per-seed means ± 95% CI; "
        "Δ: difference from the reference row, Welch 95% CI (bold: excludes 0).\n\n"
        f"{table}\n\n![{name}]({figure.name})\n\nPer seed: cells at the last step / "
        f"repairs (and of the last checkpoint, where kept).\n\n{seeds}\n")
    print(table)
    return out / f"{name}.md", {"results": table, "seeds": seeds}


def _drop_stale_curves(out: Path, written: dict[str, list[str]]) -> None:
    """Remove each ``KIND_*.csv`` of ``out`` that this report did not write (``written``:
    kind -> row names), e.g. a generalisation row whose run stopped being its family's best,
    so ``out`` holds this report's curves only."""
    for kind, names in written.items():
        keep = {f"{kind}_{name}.csv" for name in names}
        for stale in out.glob(f"{kind}_*.csv"):
            if stale.name not in keep:
                stale.unlink()


def make_report(root: Path | list[Path], out: Path) -> tuple[Path, dict[str, str]]:
    """Write ``report.md``, ``results.csv`` and the figures into ``out``; return
    ``(report path, {"results": markdown table, "seeds": per-seed table})``."""
    roots = root if isinstance(root, list) else [root]
    where = ", ".join(portable(r) for r in roots)
    training, eval_only = find_runs(roots)
    if not training and not eval_only:
        raise FileNotFoundError(f"no training runs (metrics.csv) or evaluations (summary.json) "
                                f"under {where}")
    out.mkdir(parents=True, exist_ok=True)
    table, rows = build_table(training, eval_only)
    metrics = {k: [r["metrics"] for r in training[k]]
               for k in sorted(training, key=order_key)}
    figures = []
    if metrics:
        figures.append(plot_training_curves(metrics, "episode_return", out / "training_return.png",
                                            "episode return per UAV", "Training reward (Fig. 8)"))
        figures.append(plot_training_curves(metrics, "coverage", out / "training_coverage.png",
                                            "explored cells at episode end",
                                            "Training coverage (Fig. 9)"))
    curves, healthy, bars = {}, {}, {}
    for name, runs in {**eval_only, **training}.items():
        paths = [r["curve"] for r in runs if r.get("curve") and Path(r["curve"]).exists()]
        if paths:
            curves[name] = mean_curve(paths, out / f"curve_{name}.csv")
        # beside each coverage curve: healthy_curve.csv (an evaluation's folder) or
        # evaluation_healthy_curve.csv (a kept run, scripts/keep_run.sh)
        alive = [Path(p).with_name(Path(p).name.replace("coverage_curve", "healthy_curve"))
                 for p in paths]
        if paths and all(p.exists() for p in alive):
            healthy[name] = mean_curve(alive, out / f"healthy_{name}.csv")
        evals = [r["eval"] for r in runs if r.get("eval")]
        if evals:
            s = mean_ci([e["repaired_mean"] for e in evals])
            bars[name] = (s["mean"], s["ci95"])
    _drop_stale_curves(out, {"curve": list(curves), "healthy": list(healthy)})
    # the figures compare policies on the training scenario; "variant@change" rows
    # (generalisation evaluations) stay in the table only
    order = sorted((k for k in curves if "@" not in k),
                   key=order_key)
    if curves:
        figures.append(plot_coverage_curves({k: curves[k] for k in order},
                                            out / "coverage_per_step.png",
                                            title="Explored cells per time step (Fig. 10)"))
    if healthy:
        figures.append(plot_coverage_curves({k: healthy[k] for k in order if k in healthy},
                                            out / "healthy_per_step.png",
                                            title="Healthy UAVs per time step",
                                            ylabel="healthy UAVs"))
    if bars:
        figures.append(plot_bars({k: bars[k] for k in order if k in bars}, out / "repaired.png",
            "repaired UAVs per episode", "Repairs per episode (Fig. 12)"))
    write_csv(rows, out / "results.csv")
    seeds = build_seed_table(training) if training else ""
    md = [f"# Results from `{where}`", "", "Mean of per-seed evaluation means ± 95% CI "
          "(Student t across seeds; a single run shows its mean).", "", table, ""]
    if seeds:
        md += ["Per seed: cells at the last step / repaired (last checkpoint's cells).", "",
               seeds, ""]
    md += [f"![{f.stem}]({f.name})" for f in figures]
    (out / "report.md").write_text("\n".join(md) + "\n")
    print(table)
    return out / "report.md", {"results": table, "seeds": seeds}


def make_ranking(roots: list[Path], out: Path, name: str, key: str = "coverage_final",
                 reps: int = REPS) -> tuple[Path, dict[str, str]]:
    """Write ``out/NAME.md``, ``NAME.csv``, ``NAME.png`` (+ ``NAME_improvement.png``) and
    ``marl_eval.json``: every method with two or more evaluated runs under ``roots``, ranked by
    the IQM of ``key`` over its runs (:mod:`ergn_rl.evaluation.ranking`), the scripted
    evaluations as reference lines; return ``(md path, {"results": the two tables})``."""
    training, eval_only = find_runs(roots)
    runs, cells = {}, None
    for label, records in training.items():
        kept = [r for r in records if r.get("eval")]
        for r in kept:
            cells = cells or r["eval"]["cells"]
        runs[label] = [{"score": r["eval"][f"{key}_mean"], "seed": r["seed"],
                        "n_episodes": r["eval"].get("episodes"),
                        "frames": r["train"].get("frames", 0),
                        "columns": read_csv(r["episodes"]) if r["episodes"] else None}
                       for r in kept]
        for r in runs[label]:
            r["episodes"] = r["columns"][key] if r["columns"] else None
    if sum(len(v) >= 2 for v in runs.values()) < 1:
        raise FileNotFoundError(f"no method with two or more evaluated runs under "
                                f"{', '.join(map(str, roots))}")
    out.mkdir(parents=True, exist_ok=True)
    rows, pairs = rank_methods(runs, cells, reps=reps)
    references = {k: v[0]["eval"][f"{key}_mean"] for k, v in eval_only.items()
                  if "@" not in k and k not in training}
    figure = plot_ranking(rows, pairs, out / f"{name}.png", references)
    write_csv(rows, out / f"{name}.csv")
    with_episodes = {k: [r for r in v if r["columns"]] for k, v in runs.items()}
    marl = marl_eval_json({k: [{**r, "episodes": r["columns"]} for r in v]
                           for k, v in with_episodes.items() if v}, cells)
    (out / "marl_eval.json").write_text(json.dumps(marl))
    table = ranking_table(rows)
    refs = ", ".join(f"{k} {v:.1f}" for k, v in sorted(references.items(), key=lambda kv: kv[1]))
    text = (f"{table}\n\nScripted policies (one evaluation each, dashed in the figure): "
            f"{refs or '-'}.\n\nProbability of improvement, every pair (X ranked above Y; "
            f"bold: the 95 % interval excludes 0.5):\n\n{improvement_table(pairs)}")
    (out / f"{name}.md").write_text(
        f"# {name}: methods ranked by the IQM of {key} over their runs\n\nrliable: IQM and "
        f"mean with stratified-bootstrap 95 % intervals ({reps} replications); seed sd: the "
        f"spread of the per-run means; episode-set sd: the spread of the means of disjoint sets "
        f"of 100 test episodes of one run.\n\n![{name}]({figure.name})\n\n{text}\n")
    print(table)
    return out / f"{name}.md", {"results": text, "seeds": ""}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m ergn_rl.report", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("dir", type=Path, nargs="+",
                        help="sweep directories (or any parents of runs)")
    parser.add_argument("--out", type=Path, default=None, help="output folder (default DIR/report)")
    parser.add_argument("--inject", type=Path, action="append", default=[],
                        help="also write the table between the <!-- NAME:start/end --> "
                             "markers of this markdown file, and the per-seed table between "
                             "its optional <!-- NAME_seeds:start/end --> ones (without --name: "
                             "results and seeds; repeatable)")
    parser.add_argument("--against", default=None, metavar="recipe=NAME|algo=NAME",
                        help="write a comparison table against this reference instead")
    parser.add_argument("--name", default=None,
                        help="the <!-- NAME:start/end --> markers to inject into (and "
                             "NAME_seeds for the per-seed table); with --against also the file "
                             "name (default: results and seeds, or comparison with --against)")
    parser.add_argument("--ranking", action="store_true",
                        help="write a ranking instead: IQM and mean over runs with "
                             "stratified-bootstrap intervals and the probability of improvement "
                             "between methods (rliable), and marl_eval.json (--name: ranking)")
    parser.add_argument("--order", default="", help="with --against: comma-separated variants "
                        "or recipes to list first, in this order")
    parser.add_argument("--only", default="", help="with --against: keep only these "
                        "comma-separated variants (recipe=...) or recipes (algo=...)")
    args = parser.parse_args(argv)
    for d in args.dir:
        if not d.is_dir():
            parser.error(f"not a directory: {d}")
    if args.against is not None:
        try:
            parse_against(args.against)  # a bad reference fails before any work
        except ValueError as err:
            parser.error(str(err))
    out = args.out or args.dir[0] / "report"
    comparing = args.against is not None
    if comparing and args.ranking:
        parser.error("--ranking and --against are two different reports: give one")
    name = args.name or ("comparison" if comparing else "ranking" if args.ranking else None)
    try:
        if args.ranking:
            path, tables = make_ranking(args.dir, out, name)
        elif comparing:
            path, tables = make_comparison(args.dir, out, args.against, name,
                                          tuple(filter(None, args.order.split(","))),
                                          tuple(filter(None, args.only.split(","))))
        else:
            path, tables = make_report(args.dir, out)
    except FileNotFoundError as err:  # nothing to report under the folders given
        parser.error(str(err))
    names = (name, f"{name}_seeds") if name else ("results", "seeds")
    for target in args.inject:
        inject(tables["results"], target, name=names[0])
        if tables["seeds"]:  # optional <!-- NAME_seeds / seeds:start/end --> markers
            inject(tables["seeds"], target, name=names[1], required=False)
    kind = "comparison" if comparing else "ranking" if args.ranking else "report"
    print(f"{kind} written to {path}")


if __name__ == "__main__":
    main()
