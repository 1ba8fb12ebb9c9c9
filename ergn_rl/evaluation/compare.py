"""Comparison tables: every row against a reference row that shares its variant or its recipe.

A *group* is a report label, ``"dgn [base]"`` or ``"dgn [no_guide]"``, with the evaluation
summaries of its seeds. ``against="recipe=base"`` compares each group with the same variant's
``recipe=base`` group (the attribution table); ``against="algo=dgn"`` with the
same recipe's ``dgn`` group (does the rescue mask help under this recipe?).

Each cell is the mean of the per-seed means ± the Student-t 95 % CI across seeds; each
difference is Welch's, so the two rows may have different numbers of seeds.

Example:
    >>> groups = {"dgn [base]": [{"coverage_final_mean": v} for v in (700.0, 720.0, 740.0)],
    ...           "dgn [no_guide]": [{"coverage_final_mean": v} for v in (500.0, 520.0, 540.0)]}
    >>> rows = compare_groups(groups, "recipe=base", keys=("coverage_final",))
    >>> rows[1]["recipe"], round(rows[1]["coverage_final_diff"])
    ('no_guide', -200)
"""

from __future__ import annotations

from ergn_rl.config.recipes import UNTAGGED
from ergn_rl.evaluation.stats import diff_ci, mean_ci

COLUMNS = (("coverage_final", "cells @ 200"), ("coverage_100", "cells @ 100"),
           ("repaired", "repaired"), ("healthy_100", "healthy @ 100"))


def split_label(label: str) -> tuple[str, str]:
    """``"dgn [paper_obs]"`` -> ``("dgn", "paper_obs")``; ``"dgn"`` -> ``("dgn", "unnamed")``."""
    if label.endswith("]") and " [" in label:
        algo, recipe = label[:-1].split(" [", 1)
        return algo, recipe
    return label, UNTAGGED


def parse_against(against: str) -> tuple[str, str]:
    """``"recipe=base"`` -> ``("recipe", "base")``; one clear error for anything else."""
    field, _, value = against.partition("=")
    if field not in ("recipe", "algo") or not value:
        raise ValueError(f"--against must be recipe=NAME or algo=NAME, got {against!r}")
    return field, value


def _values(evals: list[dict], key: str) -> list[float]:
    values = [float(e.get(f"{key}_mean", float("nan"))) for e in evals]
    return [v for v in values if v == v]


def compare_groups(groups: dict[str, list[dict]], against: str,
                   keys: tuple[str, ...] = tuple(k for k, _ in COLUMNS),
                   order: tuple[str, ...] = (), only: tuple[str, ...] = ()) -> list[dict]:
    """One dict per group that has a reference group: ``algo, recipe, seeds, is_reference`` and
    per key ``KEY_mean, KEY_ci95, KEY_diff, KEY_diff_ci95`` (differences NaN on reference rows).

    A *block* shares the field that is not compared: the variant for ``recipe=...``, the recipe
    for ``algo=...``. Blocks are ordered by ``order`` first, then by name, the reference first
    within each; a block holding only its reference is dropped, and with ``only`` every block
    not named in it."""
    field, ref = parse_against(against)
    side = 0 if field == "recipe" else 1  # index of the block's name in (algo, recipe)
    parsed = {label: split_label(label) for label in groups}
    rank = {name: i for i, name in enumerate(order)}
    blocks: dict[str, list[str]] = {}
    for label, pair in parsed.items():
        if not only or pair[side] in only:
            blocks.setdefault(pair[side], []).append(label)
    rows = []
    for name in sorted(blocks, key=lambda b: (rank.get(b, len(rank)), b)):
        labels = blocks[name]
        ref_label = next((lab for lab in labels if parsed[lab][1 - side] == ref), None)
        if ref_label is None or len(labels) < 2:
            continue
        others = sorted((lab for lab in labels if lab != ref_label),
                        key=lambda lab: (rank.get(parsed[lab][1 - side], len(rank)), lab))
        for label in [ref_label, *others]:
            algo, recipe = parsed[label]
            row = {"algo": algo, "recipe": recipe, "seeds": len(groups[label]),
                   "is_reference": label == ref_label}
            for key in keys:
                values, base = _values(groups[label], key), _values(groups[ref_label], key)
                s = mean_ci(values)
                d = diff_ci(values, base) if label != ref_label else {"diff": float("nan"),
                                                                      "ci95": float("nan")}
                row.update({f"{key}_mean": s["mean"], f"{key}_ci95": s["ci95"],
                            f"{key}_diff": d["diff"], f"{key}_diff_ci95": d["ci95"]})
            rows.append(row)
    return rows


def _pm(mean: float, ci: float) -> str:
    if mean != mean:
        return "-"
    return f"{mean:.1f}" + (f" ± {ci:.1f}" if ci == ci else "")


def _diff(row: dict, key: str) -> str:
    d, ci = row[f"{key}_diff"], row[f"{key}_diff_ci95"]
    if row["is_reference"]:
        return "ref."
    if d != d:
        return "-"
    text = f"{d:+.1f}" + (f" ± {ci:.1f}" if ci == ci else "")
    return f"**{text}**" if ci == ci and abs(d) > ci else text


def comparison_table(rows: list[dict], columns: tuple = COLUMNS) -> str:
    """Markdown: variant, recipe, seeds, then per column its value and its difference from the
    block's reference (bold where the 95 % interval excludes zero)."""
    header = ["variant", "recipe", "seeds"]
    for _, name in columns:
        header += [name, f"Δ {name}"]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for row in rows:
        cells = [row["algo"], row["recipe"], str(row["seeds"])]
        for key, _ in columns:
            cells += [_pm(row[f"{key}_mean"], row[f"{key}_ci95"]), _diff(row, key)]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)
