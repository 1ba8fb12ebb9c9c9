"""Replay memory per stored world-step, per variant, and what derivable data costs.

Usage::

    .venv/bin/python benchmarks/replay_memory.py                  # N = 10 and 100
    .venv/bin/python benchmarks/replay_memory.py --uavs 10 --capacity 100000
    .venv/bin/python benchmarks/replay_memory.py --keep-next-state   # the layout before
    .venv/bin/python benchmarks/replay_memory.py --smoke     # seconds: both layouts, N = 3

One world-step is collected with the variant's policy on the configured scenario (the base
recipe, ``env.uavs = N``) and stored as the loop stores it: ``transition_keys`` plus the n-step
``steps_to_next_obs``; bytes are those of its tensors (``replay.bytes_per_step``).
``--keep-next-state`` stores the next LSTM state too, as the loop did before it left it out of
single transitions (``transition_keys(..., keep_next_state=True)``). The
savings are computed from the same tensors, for layouts not implemented here:

===================  ========================================================================
column               saving
===================  ========================================================================
unread LSTM next     drop ``("next", "agents", "recurrent_state_h" | "_c")``: ``DQNLoss`` (and
                     ``FusedDQNLoss``'s default) never reads it (it recomputes the next state)
next from t+1        drop every ``("next", <net input>)`` entry: within a trajectory it is the
                     input of the step after the n-step window (``t + m``), so a storage kept
                     in trajectory order can gather it by index; one extra record per world is
                     kept at each collector-batch edge (every ``frames_per_batch / env.batch``
                     steps) and at each episode end (``max_steps``, the bootstrap at the time
                     limit)
adjacency bits       the bool ``[N, N]`` adjacency (1 byte per entry) packed 8 entries a byte
adjacency from pos.  the adjacency rebuilt from ``int8`` positions (2 bytes per UAV,
                     maps up to 127 cells) in the loss: ``|p_i - p_j|^2 <= comm_range^2``
small ints           ``action`` int64 -> uint8 and ``steps_to_next_obs`` float32 -> uint8
all                  next from t+1 + adjacency from positions + small ints
===================  ========================================================================
"""

from __future__ import annotations

import argparse

from update import NEXT_STATE, VARIANTS, collect

from ergn_rl.envs.keys import ACTION, ADJACENCY, RECURRENT_STATE_C, RECURRENT_STATE_H
from ergn_rl.training.n_step import STEPS_KEY
from ergn_rl.training.replay import bytes_per_step


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--uavs", nargs="+", type=int, default=[10, 100])
    p.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=VARIANTS)
    p.add_argument("--capacity", type=int, default=100_000, help="world-steps, for the GB column")
    p.add_argument("--keep-next-state", action="store_true",
                   help="also store the next LSTM state (the loop's layout before it dropped it)")
    p.add_argument("--smoke", action="store_true",
                   help="a seconds-long run: N = 3, both layouts")
    args = p.parse_args(argv)
    args.layouts = [False, True] if args.smoke else [args.keep_next_state]
    if args.smoke:
        args.uavs = [3]
    return args


def key_bytes(step) -> dict:
    """Bytes of every stored leaf of one world-step, by nested key."""
    return {k: t.numel() * t.element_size()
            for k, t in step.items(include_nested=True, leaves_only=True)}


def savings(sizes: dict, net_inputs: list, uavs: int, kept: float) -> dict:
    """Bytes saved per world-step by each layout of the module docs (``kept``: the share of
    world-steps that still store their next entries)."""
    nxt = sum(sizes.get(("next", *k), 0) for k in net_inputs)
    lstm_next = sum(sizes.get(("next", *k), 0) for k in (RECURRENT_STATE_H, RECURRENT_STATE_C))
    adjacency = [k for k in sizes if k[-2:] == ADJACENCY]
    adj_bytes = sum(sizes[k] for k in adjacency)
    per_matrix = -(-uavs * uavs // 8)
    small = sizes[ACTION] - uavs + sizes.get(STEPS_KEY, 0) - (uavs if STEPS_KEY in sizes else 0)
    out = {"unread LSTM next": lstm_next, "next from t+1": nxt * (1 - kept),
           "adjacency bits": adj_bytes - per_matrix * len(adjacency),
           "adjacency from pos.": adj_bytes - 2 * uavs * len(adjacency),
           "small ints": small}
    now_adjacency = sizes.get(ADJACENCY, 0)
    out["all"] = out["next from t+1"] + now_adjacency - 2 * uavs + small
    return out


def rows_of(variant: str, uavs: int, layouts: list[bool]) -> list[dict]:
    """One row per layout (``True``: with the next LSTM state), from one collection."""
    cfg, actor, full = collect(variant, 1, 2, [f"env.uavs={uavs}"], keep_next_state=True)
    return [row(cfg, actor, full if keep else full.exclude(*NEXT_STATE), variant, uavs)
            for keep in layouts]


def row(cfg, actor, transitions, variant: str, uavs: int) -> dict:
    step = transitions[0]
    sizes = key_bytes(step)
    net_inputs = [k if isinstance(k, tuple) else (k,) for k in actor.module[0].in_keys]
    steps_per_batch = int(cfg.loop.frames_per_batch) // int(cfg.env.batch)
    kept = 1 / steps_per_batch + 1 / int(cfg.env.max_steps)
    lstm = sum(sizes.get(p + k, 0) for k in (RECURRENT_STATE_H, RECURRENT_STATE_C)
               for p in ((), ("next",)))
    return dict(variant=variant, uavs=uavs, total=bytes_per_step(step), lstm=lstm,
                obs_dim=step.get(("agents", "observation")).shape[-1],
                saved=savings(sizes, net_inputs, uavs, kept))


def print_table(rows: list[dict], capacity: int) -> None:
    names = list(rows[0]["saved"])
    print("| variant | N | bytes / world-step | of which LSTM state | "
          + " | ".join(f"{n} (saves)" for n in names) + f" | GB at {capacity:,}: now -> all |")
    print("|---|---:|---:|---:|" + "---:|" * (len(names) + 1))
    for r in rows:
        total = r["total"]
        cells = [f"{s:,.0f} ({s / total:.0%})" for s in r["saved"].values()]
        after = total - r["saved"]["all"]
        print(f"| {r['variant']} | {r['uavs']} | {total:,} | {r['lstm']:,} | " + " | ".join(cells)
              + f" | {total * capacity / 1e9:.2f} -> {after * capacity / 1e9:.2f} |")


def main(argv=None) -> None:
    args = parse_args(argv)
    rows = [rows_of(v, n, args.layouts) for n in args.uavs for v in args.variants]
    print(f"obs_dim {rows[0][0]['obs_dim']}")
    for i, keep in enumerate(args.layouts):
        print(f"\n{'with' if keep else 'without'} the next LSTM state:")
        print_table([r[i] for r in rows], args.capacity)


if __name__ == "__main__":
    main()
