"""One DQN update at the paper's scale: its compute floor, torchrl's ``DQNLoss`` against
:class:`~ergn_rl.training.fused_loss.FusedDQNLoss` side by side, and where the time goes.

Usage::

    .venv/bin/python benchmarks/update.py                        # 4 variants, 1 and 2 threads
    .venv/bin/python benchmarks/update.py --variants ergn_lstm --threads 2 --repeats 60
    .venv/bin/python benchmarks/update.py --variants ergn_lstm --threads 1 --profile
    .venv/bin/python benchmarks/update.py --smoke    # seconds: every configuration, tiny sizes

Setup: the training config (``algo=<variant>``, ``recipe=base``: ``L = 30``, ``N = 10``,
``obs_dim = 67``, hidden 128, ``lstm_hidden`` 64, double DQN, ``n_step = 3``, soft target
update, Adam, gradient clipping at 10). The replay buffer (``make_replay_buffer``) holds
``--worlds x --steps`` world-steps collected by the policy on the real environment,
post-processed and stored as the loop stores them (``make_postproc``, ``transition_keys``,
n-step returns); the ``stored`` configurations sample a second buffer of the same
world-steps that also keeps the next LSTM state (``transition_keys(..., keep_next_state=True)``),
which the loop's buffer leaves out and only they read. One update = ``buffer.sample()`` (128
world-steps), loss, ``zero_grad``, ``backward``, ``clip_grad_norm_``, ``Adam.step``,
``SoftUpdate.step``: the loop's ``gradient_step``. The configurations below share the online
network and run in turn, update by update, so load on the machine hits them alike; each row is
the minimum (and median) over ``--repeats``.

Compute floor: every matrix product of one update, taken from the network with forward hooks
(``nn.Linear``, ``nn.LSTM``'s gate products, the attention's two batched products), timed back
to back as bare ``torch.mm`` / ``torch.bmm`` on tensors of the same shapes: three forward passes
(online on the observation, online and target on the next observation) and one backward of the
online pass (``dW`` for every layer, ``dX`` for all but the first). FLOPs: ``2 m k n`` per
product. The extra backward through the target network that ``DQNLoss`` (and ``"recomputed"``)
runs for the LSTM variant is not part of the floor.

=================  ======================================================================
column             meaning
=================  ======================================================================
GFLOP / update     matrix-product work of one update (3 forward + 1 backward)
floor ms           those products alone, back to back (taking turns with the updates, so
                   load on the machine hits them alike); GFLOP/s from the minimum
update ms          one full update of each configuration (min / median over the repeats)
speed-up           DQNLoss / configuration (minima)
x floor            configuration / floor (minima)
per phase          median ms of sample, loss forward, backward, clip + Adam, target update
=================  ======================================================================

Configurations: ``DQNLoss`` (torchrl's, as the loop had it before ``make_loss`` took the fused
one); ``fused`` (``FusedDQNLoss``, the same numbers);
``exact=False`` (``torch.lstm_cell``, explicit attention softmax; equal to rounding);
``stored`` (``next_recurrent_state="stored"``, ``ergn_lstm`` only: other numbers, see
:mod:`ergn_rl.training.fused_loss`); the fastest of those plus two loop changes,
``torch.optim.Adam(..., fused=True)`` and :class:`~ergn_rl.training.fused_loss.ForeachSoftUpdate`.
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections import defaultdict

import torch
from torchrl.objectives import SoftUpdate

from ergn_rl.config import compose_config
from ergn_rl.envs import make_env, scenario_fields
from ergn_rl.envs.keys import RECURRENT_STATE_C, RECURRENT_STATE_H
from ergn_rl.modules import GraphAttentionNet
from ergn_rl.policies import make_qvalue_actor, make_value_net_from_cfg, value_net_primers
from ergn_rl.training import builders as B
from ergn_rl.training.fused_loss import ForeachSoftUpdate, FusedDQNLoss, dqn_loss_like
from ergn_rl.training.n_step import n_step_returns
from ergn_rl.training.replay import make_replay_buffer, transition_keys

VARIANTS = ("dqn", "dgn", "ergn", "ergn_lstm")
PHASES = ("sample", "forward", "backward", "optimizer", "target update")
FLOOR = "matmul floor"

#: what ``--smoke`` sets: every configuration (all of them run for ERGN-LSTM; ERGN: those of a
#: network without memory), the floor and the profile, at tiny sizes
SMOKE = dict(variants=["ergn", "ergn_lstm"], threads=[1], repeats=1, worlds=2, steps=8,
             profile=True, profile_steps=1,
             overrides=["algo.hidden=16", "algo.q_hidden=[16]", "algo.lstm_hidden=8",
                        "replay.batch_size=8"])


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=VARIANTS)
    p.add_argument("--threads", nargs="+", type=int, default=[1, 2])
    p.add_argument("--repeats", type=int, default=30, help="timed updates per loss")
    p.add_argument("--worlds", type=int, default=32, help="worlds collected into the buffer")
    p.add_argument("--steps", type=int, default=64, help="steps collected per world")
    p.add_argument("--overrides", nargs="*", default=[], help="extra config overrides")
    p.add_argument("--profile", action="store_true", help="top ops of the fused update")
    p.add_argument("--profile-steps", type=int, default=10, help="updates profiled")
    p.add_argument("--smoke", action="store_true",
                   help="a seconds-long check of every code path: tiny sizes, one repeat")
    args = p.parse_args(argv)
    if args.smoke:
        vars(args).update(SMOKE)
    return args


def collect(variant: str, worlds: int, steps: int, overrides=(),
            keep_next_state: bool = False) -> tuple:
    """``(cfg, actor, transitions)``: ``worlds x steps`` world-steps of the variant's policy on
    the configured scenario, stored as the loop stores them (flat, n-step; with
    ``keep_next_state``, also the next LSTM state)."""
    cfg = compose_config([f"algo={variant}", "recipe=base", *overrides], "config")
    scenario = scenario_fields(cfg.env)
    torch.manual_seed(0)
    probe = make_env(scenario, 1)
    net = make_value_net_from_cfg(cfg.algo, probe.base_env.obs_dim, "cpu")
    env = make_env(scenario, worlds, "cpu", 0, tuple(value_net_primers(net, cfg.env.uavs)))
    actor = make_qvalue_actor(net, env.full_action_spec_unbatched)
    with torch.no_grad():
        batch = B.make_postproc(cfg.reward, cfg.env)(env.rollout(steps, actor))
    keys = transition_keys(net, keep_next_state=keep_next_state)
    transitions = n_step_returns(batch.select(*keys), int(cfg.td.n_step), float(cfg.td.gamma))
    return cfg, actor, transitions.reshape(-1)


def make_update(loss, buffer, cfg, adam: dict | None = None, updater=SoftUpdate):
    """The loop's ``gradient_step`` for ``loss`` (``adam``: extra ``Adam`` arguments,
    ``updater``: the target updater class); ``step(phases)`` appends each phase's seconds to
    ``phases[phase]`` and returns the total."""
    updater = updater(loss, tau=float(cfg.td.tau))
    optimizer = torch.optim.Adam(loss.parameters(), lr=float(cfg.optim.lr), **(adam or {}))
    params = list(loss.parameters())
    clip = float(cfg.optim.max_grad_norm)

    def step(phases) -> float:
        t0 = time.perf_counter()
        sample = buffer.sample()
        t1 = time.perf_counter()
        value = loss(sample)["loss"]
        t2 = time.perf_counter()
        optimizer.zero_grad(set_to_none=True)
        value.backward()
        t3 = time.perf_counter()
        torch.nn.utils.clip_grad_norm_(params, clip)
        optimizer.step()
        t4 = time.perf_counter()
        updater.step()
        t5 = time.perf_counter()
        for name, dt in zip(PHASES, (t1 - t0, t2 - t1, t3 - t2, t4 - t3, t5 - t4)):
            phases[name].append(dt)
        return t5 - t0

    return step


def matmul_shapes(net, sample) -> list[tuple]:
    """The matrix products of one forward pass of ``net`` on ``sample``, in call order:
    ``("mm", m, k, n)`` per ``nn.Linear`` and per LSTM gate product (``[x, h] W^T``), and
    ``("bmm", b, m, k, n)`` for the attention's ``q k^T`` and ``a v``."""
    shapes, hooks = [], []

    def linear(mod, args, _):
        shapes.append(("mm", args[0].shape[:-1].numel(), mod.in_features, mod.out_features))

    def lstm(mod, args, _):
        rows = args[0].shape[:-1].numel()
        shapes.append(("mm", rows, mod.input_size + mod.hidden_size, 4 * mod.hidden_size))

    def attention(mod, args, _):
        b, n = args[0].shape[:-2].numel() * mod.heads, args[0].shape[-2]
        shapes.extend([("bmm", b, n, mod.head_dim, n), ("bmm", b, n, n, mod.head_dim)])

    for m in net.modules():
        hook = {torch.nn.Linear: linear, torch.nn.LSTM: lstm, GraphAttentionNet: attention}
        if type(m) in hook:
            hooks.append(m.register_forward_hook(hook[type(m)]))
    with torch.no_grad():
        net(sample.clone())
    for h in hooks:
        h.remove()
    return shapes


def backward_shapes(forward: list[tuple]) -> list[tuple]:
    """``dW`` of every product and ``dX`` of all but the first (the observation needs none)."""
    out = []
    for i, (kind, *dims) in enumerate(forward):
        *b, m, k, n = dims
        out.append((kind, *b, k, m, n))  # dW = X^T dY
        if i:
            out.append((kind, *b, m, n, k))  # dX = dY W
    return out


def flops(shapes: list[tuple]) -> int:
    return sum(2 * torch.Size(dims).numel() for _, *dims in shapes)


def matmul_step(shapes: list[tuple]):
    """``step(phases)`` running ``shapes`` back to back (``torch.mm`` / ``torch.bmm`` on
    fresh tensors of those shapes), timed like an update so it can take turns with them."""
    pairs = []
    for kind, *dims in shapes:
        *b, m, k, n = dims
        pairs.append((torch.mm if kind == "mm" else torch.bmm,
                      torch.randn(*b, m, k), torch.randn(*b, k, n)))

    def step(phases) -> float:
        t0 = time.perf_counter()
        for fn, a, w in pairs:
            fn(a, w)
        return time.perf_counter() - t0

    return step


def floor(net, buffer) -> tuple[float, object]:
    """``(GFLOP, step)`` of one update's matrix products (3 forward + 1 backward)."""
    fwd = matmul_shapes(net, buffer.sample())
    work = fwd * 3 + backward_shapes(fwd)
    return flops(work) / 1e9, matmul_step(work)


def compare(steps: dict, repeats: int) -> tuple[dict, dict]:
    """Run every update in turn ``repeats`` times: ``({name: [seconds]}, {name: phases})``."""
    times, phases = defaultdict(list), {name: defaultdict(list) for name in steps}
    for step in steps.values():
        for _ in range(3):  # warm-up
            step(defaultdict(list))
    for _ in range(repeats):
        for name, step in steps.items():
            times[name].append(step(phases[name]))
    return times, phases


#: name -> (FusedDQNLoss keyword arguments, None for DQNLoss; loop: Adam keyword arguments,
#: target updater class)
CONFIGS = {
    "DQNLoss": (None, {}),
    "fused": ({}, {}),
    "fused, exact=False": ({"exact": False}, {}),
    "fused stored": ({"next_recurrent_state": "stored"}, {}),
    "fused stored, exact=False": ({"next_recurrent_state": "stored", "exact": False}, {}),
    "fastest + Adam(fused=True) + ForeachSoftUpdate":
        ("fastest", {"adam": {"fused": True}, "updater": ForeachSoftUpdate}),
}
STORED = ("fused stored", "fused stored, exact=False")
NEXT_STATE = [("next", *RECURRENT_STATE_H), ("next", *RECURRENT_STATE_C)]


def updates(cfg, actor, buffers: dict) -> dict:
    """``{config name: update step}``: torchrl's ``DQNLoss`` and the fused losses, configured as
    ``make_loss`` configures the loop's (the ``"stored"`` ones only for the variant with
    memory). ``buffers[stored]``: the buffer of the loop (``False``) and the one that keeps the
    next LSTM state for ``next_recurrent_state="stored"`` (``True``)."""
    reference = dqn_loss_like(B.make_loss(actor, cfg.td)[0])
    recurrent = cfg.algo.name == "ergn_lstm"
    fastest = CONFIGS[STORED[1] if recurrent else "fused, exact=False"][0]
    out = {}
    for name, (fused, loop) in CONFIGS.items():
        if name in STORED and not recurrent:
            continue
        fused = fastest if fused == "fastest" else fused
        loss = reference if fused is None else FusedDQNLoss.from_dqn(reference, **fused)
        stored = (fused or {}).get("next_recurrent_state") == "stored"
        out[name] = make_update(loss, buffers[stored], cfg, **loop)
    return out


def ms(seconds: list[float]) -> str:
    return f"{min(seconds) * 1e3:.1f} / {statistics.median(seconds) * 1e3:.1f}"


def filled_buffer(replay, transitions):
    buffer = make_replay_buffer(replay, transitions.shape[0])
    buffer.extend(transitions)
    return buffer


def bench(variant: str, args) -> list[dict]:
    cfg, actor, full = collect(variant, args.worlds, args.steps, args.overrides,
                               keep_next_state=True)
    buffers = {False: filled_buffer(cfg.replay, full.exclude(*NEXT_STATE)),
               True: filled_buffer(cfg.replay, full)}
    gflop, floor_step = floor(actor.module[0], buffers[False])
    steps = {FLOOR: floor_step, **updates(cfg, actor, buffers)}
    rows = []
    for threads in args.threads:
        torch.set_num_threads(threads)
        times, phases = compare(steps, args.repeats)
        rows.append(dict(variant=variant, threads=threads, gflop=gflop, floor=min(times[FLOOR]),
                         times=times, phases=phases, repeats=args.repeats))
        if args.profile:
            profile(steps[list(steps)[-1]], args.profile_steps)
    return rows


def profile(step, updates: int) -> None:
    from torch.profiler import profile as torch_profile

    with torch_profile() as prof:
        for _ in range(updates):
            step(defaultdict(list))
    print(prof.key_averages().table(sort_by="self_cpu_time_total", row_limit=25))


def print_tables(rows: list[dict]) -> None:
    print("\n| variant | threads | GFLOP / update | floor ms (min / median) | GFLOP/s |")
    print("|---|---:|---:|---:|---:|")
    for r in rows:
        print(f"| {r['variant']} | {r['threads']} | {r['gflop']:.2f} | {ms(r['times'][FLOOR])} | "
              f"{r['gflop'] / r['floor']:.0f} |")
    print("\n| variant | threads | configuration | update ms (min / median) | speed-up | x floor |")
    print("|---|---:|---|---:|---:|---:|")
    for r in rows:
        base = min(r["times"]["DQNLoss"])
        for name, t in r["times"].items():
            if name == FLOOR:
                continue
            print(f"| {r['variant']} | {r['threads']} | {name} | {ms(t)} | {base / min(t):.2f} | "
                  f"{min(t) / r['floor']:.2f} |")
    print("\nMedian ms per phase:\n")
    print("| variant | threads | configuration | " + " | ".join(PHASES) + " | total |")
    print("|---|---:|---|" + "---:|" * (len(PHASES) + 1))
    for r in rows:
        for name, phases in r["phases"].items():
            if name == FLOOR:
                continue
            cells = [statistics.median(phases[p]) * 1e3 for p in PHASES]
            print(f"| {r['variant']} | {r['threads']} | {name} | "
                  + " | ".join(f"{c:.2f}" for c in cells) + f" | {sum(cells):.2f} |")


def main(argv=None) -> None:
    args = parse_args(argv)
    print(f"torch {torch.__version__}, load average {open('/proc/loadavg').read().split()[:3]}")
    rows = [row for variant in args.variants for row in bench(variant, args)]
    print_tables(rows)


if __name__ == "__main__":
    main()
