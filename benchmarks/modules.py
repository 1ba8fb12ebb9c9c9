"""Forward time of the rescue-mask builder and of every policy variant, for growing N.

Usage::

    .venv/bin/python benchmarks/modules.py                 # N = 10, 100, 1000; B = 32; 2 threads
    .venv/bin/python benchmarks/modules.py --n 10 100 --batch 8 --threads 1 --budget 0.5
    .venv/bin/python benchmarks/modules.py --smoke    # seconds: both tables at N = 10, B = 2

Inputs are hand-made (no environment import): N UAVs on random cells of an L x L grid with
``L = 30 * sqrt(N / 10)`` (the paper's density: 10 UAVs on 30 x 30), adjacency within Euclidean
range 4, 20 % of the UAVs faulty; ``--dense`` keeps L = 30 for every N (many neighbours, large
merged rescue groups). Prints a markdown table of min / median forward times (no grad, default model
sizes).
"""

from __future__ import annotations

import argparse
import math
import statistics
import time

import torch
from tensordict import TensorDict

from ergn_rl.modules import RescueMaskBuilder
from ergn_rl.policies import VARIANTS, make_value_network

OBS_DIM = 32


def make_batch(batch: int, n: int, dense: bool, device) -> TensorDict:
    side = 30 if dense else max(2, round(30 * math.sqrt(n / 10)))
    pos = torch.randint(side, (batch, n, 2), device=device)
    d2 = (pos.unsqueeze(-2) - pos.unsqueeze(-3)).pow(2).sum(-1)
    adj = (d2 <= 16) & ~torch.eye(n, dtype=torch.bool, device=device)
    status = torch.rand(batch, n, device=device) >= 0.2
    agents = TensorDict(
        {
            "observation": torch.randn(batch, n, OBS_DIM, device=device),
            "adjacency": adj,
            "status": status,
            "recurrent_state_h": torch.zeros(batch, n, 1, 128, device=device),
            "recurrent_state_c": torch.zeros(batch, n, 1, 128, device=device),
        },
        batch_size=[batch, n],
    )
    return TensorDict(
        {"agents": agents, "is_init": torch.zeros(batch, 1, dtype=torch.bool, device=device)},
        batch_size=[batch],
    )


def timeit(fn, budget: float, min_repeats: int = 3, max_repeats: int = 50) -> list[float]:
    fn()  # warm-up
    times: list[float] = []
    start = time.perf_counter()
    while len(times) < max_repeats and (
        len(times) < min_repeats or time.perf_counter() - start < budget
    ):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return times


#: ``--smoke``: both documented tables (paper density and ``--dense``) at tiny sizes
SMOKE = [["--n", "3", "10", "--batch", "2", "--threads", "1", "--budget", "0"],
         ["--n", "10", "--batch", "2", "--threads", "1", "--budget", "0", "--dense"]]


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, nargs="+", default=[10, 100, 1000])
    parser.add_argument("--batch", type=int, default=32)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--budget", type=float, default=1.0, help="seconds per measurement")
    parser.add_argument("--dense", action="store_true", help="fixed 30 x 30 map for every N")
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--smoke", action="store_true",
                        help="a seconds-long run of both tables at tiny sizes")
    return parser.parse_args(argv)


def main(argv=None) -> None:
    args = parse_args(argv)
    if args.smoke:
        for command in SMOKE:
            main(command)
        return
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    device = torch.device(args.device)

    columns = ["rescue_mask", *VARIANTS]
    nets = {v: make_value_network(v, OBS_DIM, device=device).eval() for v in VARIANTS}
    builder = RescueMaskBuilder()
    print(
        f"# B={args.batch}, threads={args.threads}, device={device}, "
        f"{'dense 30x30' if args.dense else 'paper density'}, torch {torch.__version__}"
    )
    print("# each cell: min / median forward time in ms (repeats); min is the robust figure on a")
    print("# shared machine, the median shows the interference")
    print("| N | mean neighbours | " + " | ".join(columns) + " |")
    print("|---" * (len(columns) + 2) + "|")
    for n in args.n:
        td = make_batch(args.batch, n, args.dense, device)
        degree = td["agents", "adjacency"].sum(-1).float().mean().item()
        cells = []
        with torch.no_grad():
            for col in columns:
                module = builder if col == "rescue_mask" else nets[col]
                fn = lambda module=module, td=td: module(td.clone())  # noqa: E731
                times = timeit(fn, args.budget)
                best, median = min(times) * 1e3, statistics.median(times) * 1e3
                cells.append(f"{best:.3g} / {median:.3g} (x{len(times)})")
        print(f"| {n} | {degree:.1f} | " + " | ".join(cells) + " |", flush=True)


if __name__ == "__main__":
    main()
