"""Files an evaluation leaves behind: a summary, per-episode rows, the coverage-per-step curve
(paper Figure 10) as CSV and PNG, and optionally one episode as a GIF (Figures 13-14); and
:func:`inject`, which writes a generated table between the markers of a docs page."""

from __future__ import annotations

import csv
import json
from pathlib import Path

from ergn_rl.envs import save_gif
from ergn_rl.evaluation.metrics import EvalResult
from ergn_rl.evaluation.stats import mean_ci


def portable(path: str | Path, base: str | Path = ".") -> str:
    """``path`` as a committed file may name it: relative to ``base`` (the current directory,
    normally the repository) when inside it, else its last component; never absolute."""
    path, base = Path(path).resolve(), Path(base).resolve()
    return path.relative_to(base).as_posix() if path.is_relative_to(base) else path.name


TABLE_ROWS = (("coverage_final", "explored cells at the last step"),
              ("coverage_100", "explored cells at step 100"),
              ("full_step", "step with the whole map explored (where it was)"),
              ("repaired", "repaired UAVs per episode"),
              ("faults", "faults per episode"),
              ("healthy_100", "healthy UAVs at step 100"),
              ("healthy_final", "healthy UAVs at the last step"),
              ("episode_return", "return per UAV"))
#: rows of the fault processes, printed where the evaluation had them on (docs/environment.md)
FAULT_ROWS = (("breakdowns", "random breakdowns per episode"),
              ("battery_faults", "battery faults per episode"),
              ("lost", "lost UAVs per episode"))


def format_table(summary: dict, title: str = "") -> str:
    """A plain-text table: metric, mean, std, 95% CI."""
    lines = [title] if title else []
    lines.append(f"{'metric':<48} {'mean':>9} {'std':>9} {'95% CI':>9}")
    for key, label in TABLE_ROWS + tuple(r for r in FAULT_ROWS if f"{r[0]}_mean" in summary):
        m, s, c = (summary.get(f"{key}_{x}") for x in ("mean", "std", "ci95"))
        lines.append(f"{label:<48} {m:>9.2f} {s:>9.2f} {c:>9.2f}")
    lines.append(f"{'episodes with the whole map explored':<48} "
                 f"{100 * summary['full_fraction']:>8.0f}%   (of {summary['episodes']})")
    return "\n".join(lines)


def write_curve(curve, path: Path) -> None:
    """``[E, T + 1]`` per-episode values -> CSV of step, mean, std, 95% CI over episodes."""
    curve = curve.float()
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["step", "mean", "std", "ci95"])
        for t in range(curve.shape[1]):
            s = mean_ci(curve[:, t].tolist())
            w.writerow([t, f"{s['mean']:.3f}", f"{s['std']:.3f}", f"{s['ci95']:.3f}"])


def save_eval_outputs(result: EvalResult, out_dir: str | Path, label: str = "policy",
                      plot: bool = True, **fields) -> dict:
    """Write ``summary.json``, ``episodes.csv``, ``coverage_curve.csv``, ``healthy_curve.csv``
    (+ ``coverage.png``, ``episode.gif`` and ``final_frame.png`` when frames were recorded) into
    ``out_dir``; return the summary. ``fields`` (e.g. ``act_epsilon=0.01``) go into the
    summary after the label."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    summary = {"label": label, **fields, **result.summary()}
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    with open(out / "episodes.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["episode", "coverage_final", "coverage_100", "full_step", "repaired",
                    "faults", "episode_return", "healthy_100", "healthy_final"])
        last = result.coverage_curve.shape[1] - 1
        healthy = result.healthy_curve
        for i in range(result.repaired.numel()):
            w.writerow([i, int(result.coverage_curve[i, last]),
                        int(result.coverage_at(100)[i]), int(result.full_step[i]),
                        int(result.repaired[i]), int(result.faults[i]),
                        f"{float(result.episode_return[i]):.4f}",
                        int(healthy[i, min(100, last)]), int(healthy[i, last])])
    write_curve(result.coverage_curve, out / "coverage_curve.csv")
    write_curve(result.healthy_curve, out / "healthy_curve.csv")
    if plot:
        from ergn_rl.evaluation.plots import plot_coverage_curves

        plot_coverage_curves({label: out / "coverage_curve.csv"}, out / "coverage.png",
                             cells=result.cells)
    if result.frames:
        import imageio.v2 as imageio

        save_gif(result.frames, out / "episode.gif")
        imageio.imwrite(out / "final_frame.png", result.frames[-1])
    return summary


def inject(table: str, target: Path, name: str = "results", required: bool = True) -> bool:
    """Replace the text between the ``<!-- NAME:start -->`` / ``<!-- NAME:end -->`` markers of
    ``target`` with ``table``; without the markers, raise (``required``) or return False."""
    start, end = f"<!-- {name}:start -->", f"<!-- {name}:end -->"
    text = target.read_text()
    if start not in text or end not in text:
        if required:
            raise ValueError(f"{target} has no {start} ... {end} markers")
        return False
    head, rest = text.split(start, 1)
    _, tail = rest.split(end, 1)
    target.write_text(f"{head}{start}\n{table}\n{end}{tail}")
    return True
