"""Where the rescue mask matters, step 1: how often an ERGN mask row differs from DGN's adjacency
row, without training, over a grid of scenarios (docs/results.md, "Where the rescue mask could
matter").

    python scripts/mask_grid.py                                   # the whole grid, 20 episodes
    python scripts/mask_grid.py --policies frontier RUN/policy.pt --episodes 50
    python scripts/mask_grid.py --uavs 10 --comm-ranges 4 --faults none --episodes 2  # smoke

For each policy (``frontier``, ``local_frontier``, or a checkpoint) and scenario it rolls the
policy out greedily and compares the masks of every live step (:func:`mask_difference`, on the
adjacency the env emitted: lost UAVs and dropped links out). The scenario grid, on the paper
scenario (``conf/env/paper.yaml``; a checkpoint: its own, with these fields replaced):

| field        | values                                                                  |
|--------------|-------------------------------------------------------------------------|
| ``uavs`` N   | 10, 20, 40                                                              |
| ``size`` L   | ``round(30 sqrt(N / 10))`` (the paper's density, ``paper``) and          |
|              | ``round(30 sqrt(N / 10) / sqrt(2))`` (twice it, ``double``)              |
| comm_range   | 2, 4, 8                                                                 |
| faults       | none; ``fault_rate=0.02``; ``link_drop=0.5``; ``loss_prob=0.5``         |

Writes ``OUT/mask_grid.csv`` (every statistic of :func:`mask_difference` per policy and
scenario) and ``OUT/mask_grid.md``, prints the two regimes (scenarios) whose rows differ most on
average over the policies, and with ``--inject FILE`` writes the table between FILE's
``<!-- mask_grid:start/end -->`` markers.
"""

from __future__ import annotations

import argparse
import csv
import math
import os
from pathlib import Path

import torch
from fault_diagnostic import load  # siblings (scripts/ is on sys.path)
from mask_difference import mask_difference
from rescue_group_hops import rollout_graphs

from ergn_rl.evaluation.outputs import inject

FAULTS = ("none", "fault_rate=0.02", "link_drop=0.5", "loss_prob=0.5")
DENSITIES = {"paper": 1.0, "double": math.sqrt(2.0)}
STATS = ("rows", "steps", "rows_healthy", "rows_faulty", "added", "dropped", "links",
         "links_ergn", "faulty")


def fault_fields(spec: str) -> dict:
    """``"none"`` -> ``{}``; ``"fault_rate=0.02,link_drop=0.5"`` -> the fields as floats."""
    if spec == "none":
        return {}
    return {k: float(v) for k, v in (part.split("=") for part in spec.split(","))}


def scenarios(uavs=(10, 20, 40), comm_ranges=(2.0, 4.0, 8.0), faults=FAULTS,
              densities=tuple(DENSITIES)) -> list[dict]:
    """The grid: one dict per scenario, ``{"uavs", "size", "density", "comm_range",
    "faults"}`` (``size``: the paper's 30 x 30 for 10 UAVs, scaled to keep the density, or
    twice the density)."""
    out = []
    for n in uavs:
        for density in densities:
            size = round(30 * math.sqrt(n / 10) / DENSITIES[density])
            for comm in comm_ranges:
                out += [{"uavs": n, "size": size, "density": density, "comm_range": float(comm),
                         "faults": spec} for spec in faults]
    return out


def measure(policy: str, scenario: dict, episodes: int, seed: int,
            max_steps: int | None = None) -> dict:
    """:func:`mask_difference` of ``policy``'s greedy rollouts on ``scenario`` as floats, plus
    ``faulty`` (the share of live UAV-steps that are faulty) and ``uav_steps``."""
    fields = {"uavs": scenario["uavs"], "size": scenario["size"],
              "comm_range": scenario["comm_range"], **fault_fields(scenario["faults"])}
    if max_steps is not None:
        fields["max_steps"] = max_steps
    torch.manual_seed(seed)
    net, env = load(policy, episodes, seed, **fields)
    adjacency, status = rollout_graphs(net, env)
    env.close()
    stats = {k: float(v) for k, v in mask_difference(adjacency, status).items()}
    return {**stats, "faulty": float((~status).float().mean()), "uav_steps": status.numel()}


def policy_name(policy: str) -> str:
    """A scripted policy's name, or a checkpoint's run folder (``p7_ergn_default_s0``)."""
    path = Path(policy)
    if path.suffix != ".pt":
        return policy
    return (path.parent.parent if path.parent.name == "checkpoints" else path.parent).name


def regime(row: dict) -> str:
    """``N=20 L=30 (double) comm 2, link_drop=0.5``: one scenario in words."""
    return (f"N={row['uavs']} L={row['size']} ({row['density']}) comm {row['comm_range']:g}, "
            f"{row['faults']}")


def top_regimes(rows: list[dict], k: int = 2) -> list[tuple[str, float]]:
    """The ``k`` scenarios with the largest share of differing rows, averaged over policies."""
    shares: dict[str, list[float]] = {}
    for r in rows:
        shares.setdefault(regime(r), []).append(r["rows"])
    means = {name: sum(v) / len(v) for name, v in shares.items()}
    return sorted(means.items(), key=lambda kv: -kv[1])[:k]


def markdown(rows: list[dict]) -> str:
    """One line per scenario: per policy the share of differing rows (and of steps with any),
    the DGN row size and the faulty share (mean over policies); then the two top regimes."""
    policies = list(dict.fromkeys(r["policy"] for r in rows))
    by: dict[str, dict] = {}
    for r in rows:
        by.setdefault(regime(r), {})[r["policy"]] = r
    head = ["N", "L", "density", "comm_range", "faults"] + [
        f"{p}: rows % (steps %)" for p in policies] + ["DGN row size", "faulty %"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for per in by.values():
        first = next(iter(per.values()))
        cells = [f"{100 * per[p]['rows']:.1f} ({100 * per[p]['steps']:.0f})" if p in per
                 else "-" for p in policies]
        size = sum(r["links"] for r in per.values()) / len(per)
        faulty = sum(r["faulty"] for r in per.values()) / len(per)
        lines.append(f"| {first['uavs']} | {first['size']} | {first['density']} | "
                     f"{first['comm_range']:g} | {first['faults']} | " + " | ".join(cells)
                     + f" | {size:.2f} | {100 * faulty:.0f} |")
    top = "; ".join(f"{name}: {100 * share:.1f} %" for name, share in top_regimes(rows))
    episodes = rows[0]["episodes"] if rows else 0
    return ("\n".join(lines) + f"\n\nEpisodes per policy and scenario: {episodes}. The two "
            f"regimes where rows differ most (mean over the policies): {top}.")


def write_csv(rows: list[dict], path: Path) -> None:
    """Every row, every field (floats to 4 significant digits)."""
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows({k: f"{v:.4g}" if isinstance(v, float) else v for k, v in r.items()}
                    for r in rows)


def run_grid(policies: list[str], grid: list[dict], episodes: int, seed: int,
             max_steps: int | None = None, log=print) -> list[dict]:
    """One row per policy and scenario: the scenario, ``policy``, ``episodes`` and
    :func:`measure`'s statistics."""
    rows = []
    for scenario in grid:
        for policy in policies:
            stats = measure(policy, scenario, episodes, seed, max_steps)
            rows.append({**scenario, "policy": policy_name(policy), "episodes": episodes,
                         **stats})
            log(f"{regime(rows[-1])} {rows[-1]['policy']}: rows differ {stats['rows']:.1%}")
    return rows


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--policies", nargs="+", default=["frontier", "local_frontier"],
                        help="scripted names or checkpoint paths")
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--uavs", type=int, nargs="+", default=[10, 20, 40])
    parser.add_argument("--comm-ranges", type=float, nargs="+", default=[2.0, 4.0, 8.0])
    parser.add_argument("--faults", nargs="+", default=list(FAULTS),
                        help="none, or FIELD=VALUE[,FIELD=VALUE] (env fault fields)")
    parser.add_argument("--densities", nargs="+", default=list(DENSITIES),
                        choices=list(DENSITIES))
    parser.add_argument("--max-steps", type=int, default=None,
                        help="episode length (default: the scenario's, 200)")
    parser.add_argument("--out", type=Path, default=Path("docs/results/mask_grid"))
    parser.add_argument("--inject", type=Path, action="append", default=[])
    return parser.parse_args(argv)


def main(argv=None) -> list[dict]:
    args = parse_args(argv)
    torch.set_num_threads(int(os.environ.get("OMP_NUM_THREADS", "1")))
    grid = scenarios(args.uavs, args.comm_ranges, args.faults, args.densities)
    rows = run_grid(args.policies, grid, args.episodes, args.seed, args.max_steps)
    args.out.mkdir(parents=True, exist_ok=True)
    write_csv(rows, args.out / "mask_grid.csv")
    table = markdown(rows)
    (args.out / "mask_grid.md").write_text(
        "# ERGN mask rows against DGN adjacency rows, without training\n\nShare of live "
        "UAV-steps whose ERGN rescue-mask row differs from the DGN row (`adjacency | self`), "
        f"and of steps with any differing row.\n\n{table}\n")
    for target in args.inject:
        inject(table, target, name="mask_grid")
    for name, share in top_regimes(rows):
        print(f"top regime: {name}: rows differ {share:.1%}")
    return rows


if __name__ == "__main__":
    main()
