"""Pick a training run's best checkpoint on *validation* episodes.

    python -m ergn_rl.select RUN_DIR                    # 20 episodes, validation seed 777
    python -m ergn_rl.select RUN_DIR --episodes 50 --seed 9
    python -m ergn_rl.select RUN_DIR --act-epsilon 0.01 # each UAV's own random action

DQN policies swing by 100 cells or more between checkpoints 100,000 world-steps apart, so the
last one is a noisy pick. This evaluates every checkpoint the run saved
(``checkpoints/frames_*.pt``, ``final.pt``) greedily on ``--episodes`` worlds drawn with
``--seed``, ranks them by explored cells at the last step (then repairs), writes
``RUN_DIR/selection.csv`` and saves the winner as ``RUN_DIR/checkpoints/best.pt`` (atomically).
Report the selected checkpoint on *other* episodes: the default validation seed (777) differs
from ``ergn_rl.evaluate``'s test seed (12345). ``--act-epsilon`` (default 0: greedy) validates
under decentralised action noise (:mod:`ergn_rl.policies.noise`), as ``ergn_rl.evaluate
act_epsilon=`` measures it.
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import torch

from ergn_rl.config.cli import USER_ERRORS, fail
from ergn_rl.envs import scenario_fields
from ergn_rl.evaluation import evaluate_policy
from ergn_rl.policies import load_checkpoint, policy_from_checkpoint, save_checkpoint
from ergn_rl.policies.checkpoint import config_of
from ergn_rl.policies.noise import check_epsilon

VALIDATION_SEED = 777


def candidate_checkpoints(run_dir: Path) -> list[Path]:
    """The run's periodic checkpoints in frame order, then ``final.pt``."""
    ckpt_dir = Path(run_dir) / "checkpoints"
    found = sorted(ckpt_dir.glob("frames_*.pt"))
    if (ckpt_dir / "final.pt").exists():
        found.append(ckpt_dir / "final.pt")
    if not found:
        raise FileNotFoundError(f"no checkpoints in {ckpt_dir} (frames_*.pt or final.pt)")
    return found


def select_checkpoint(run_dir: str | Path, episodes: int = 20, seed: int = VALIDATION_SEED,
                      device: str = "cpu", act_epsilon: float = 0.0) -> dict:
    """Evaluate every checkpoint of ``run_dir``; save the best as ``checkpoints/best.pt``.
    ``act_epsilon``: each UAV's action replaced by a random one with that probability.

    Returns ``{"best": path of the chosen checkpoint, "rows": [per-checkpoint dicts]}``.
    """
    if not (isinstance(episodes, int) and episodes >= 1):
        raise ValueError(f"invalid value: episodes={episodes!r}; allowed: an integer >= 1")
    check_epsilon(act_epsilon)
    run_dir = Path(run_dir)
    rows, best, best_key = [], None, None
    for path in candidate_checkpoints(run_dir):
        ckpt = load_checkpoint(path, map_location=device)
        if rows and ckpt["counters"]["frames"] == rows[-1]["frames"]:
            continue  # final.pt repeats the last periodic checkpoint
        scenario = scenario_fields(config_of(ckpt).env)
        policy, primers = policy_from_checkpoint(ckpt, scenario, device)
        torch.manual_seed(seed)
        summary = evaluate_policy(policy, scenario, episodes=episodes, seed=seed, device=device,
                                  primers=primers, act_epsilon=act_epsilon).summary()
        row = {"checkpoint": path.name, "frames": ckpt["counters"]["frames"],
               "coverage_final": summary["coverage_final_mean"],
               "coverage_100": summary["coverage_100_mean"],
               "repaired": summary["repaired_mean"]}
        rows.append(row)
        key = (row["coverage_final"], row["repaired"])
        if best_key is None or key > best_key:
            best, best_key = (path, ckpt), key
    with open(run_dir / "selection.csv", "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=[*rows[0], "selected"])
        writer.writeheader()
        for row in rows:
            writer.writerow({**row, "selected": row["checkpoint"] == best[0].name})
    save_checkpoint(run_dir / "checkpoints" / "best.pt", {**best[1], "selected_from": {
        "checkpoint": best[0].name, "episodes": episodes, "seed": seed,
        **({"act_epsilon": act_epsilon} if act_epsilon else {})}})
    return {"best": str(best[0]), "rows": rows}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("run_dir", type=Path, help="a training run directory")
    parser.add_argument("--episodes", type=int, default=20,
                        help="validation episodes per checkpoint")
    parser.add_argument("--seed", type=int, default=VALIDATION_SEED, help="validation seed")
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--act-epsilon", type=float, default=0.0,
                        help="each UAV's action replaced by a random one with this probability")
    args = parser.parse_args(argv)
    try:
        check_epsilon(args.act_epsilon)  # before any work
        out = select_checkpoint(args.run_dir, args.episodes, args.seed, args.device,
                                args.act_epsilon)
    except USER_ERRORS as err:
        fail(str(err))
    for row in out["rows"]:
        print(f"{row['checkpoint']:>24s}  {row['frames']:>9d} frames  "
              f"{row['coverage_final']:7.1f} cells  {row['repaired']:5.1f} repaired")
    print(f"best: {out['best']} -> {args.run_dir / 'checkpoints' / 'best.pt'}")


if __name__ == "__main__":
    main()
