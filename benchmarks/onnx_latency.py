"""ONNX export time, file size and onnxruntime's per-step latency of every variant.

    .venv/bin/python benchmarks/onnx_latency.py                       # committed s0 checkpoints
    .venv/bin/python benchmarks/onnx_latency.py --uavs 10 100 --calls 500 --threads 1
    .venv/bin/python benchmarks/onnx_latency.py --smoke     # seconds: DQN, N = 3 and 10

For each committed checkpoint
(``docs/results/sixth_report/runs/{0_dqn,1_dgn,2_ergn,3_ergn_lstm}_s0``): export
it (:func:`ergn_rl.policies.onnx_export.export_onnx`, traced at the trained N = 10, after one
warm-up export), then time one swarm step (one ``session.run``) at each ``--uavs`` on real
inputs: the observations, adjacency and statuses of a reset of the trained scenario with that
many UAVs, a third of them given zero energy (faulty), so the rescue mask has groups to merge.
The torch column times the same network as a TensorDict module (``value_net(td)``, no
gradient) on the same inputs, for reference.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
import onnxruntime as ort
import torch
from tensordict import TensorDict

from ergn_rl import load_policy
from ergn_rl.envs.keys import ADJACENCY, ENERGY, GROUP, OBSERVATION, STATUS
from ergn_rl.policies import make_value_network
from ergn_rl.policies.onnx_export import OnnxPolicy, export_onnx

ROOT = Path(__file__).resolve().parents[1]
RUNS = [f"{i}_{v}_s0" for i, v in enumerate(("dqn", "dgn", "ergn", "ergn_lstm"))]


def swarm_inputs(path: str, uavs: int, seed: int = 0) -> dict:
    """Numpy inputs of one swarm step: a reset of the checkpoint's scenario with ``uavs`` UAVs,
    every third one faulty (energy 0), recurrent states zero."""
    _, env = load_policy(path, [1], seed, uavs=uavs)
    energy = torch.randint(20, 41, (1, uavs))
    energy[:, ::3] = 0
    td = env.reset(TensorDict({GROUP: TensorDict({"energy": energy}, batch_size=[1, uavs])},
                              batch_size=[1]), set_state=True)
    assert bool((td.get(ENERGY) == energy).all())
    return {"observation": td.get(OBSERVATION)[0].numpy(),
            "adjacency": td.get(ADJACENCY)[0].numpy(), "status": td.get(STATUS)[0].numpy()}


def time_calls(fn, calls: int, warm_up: int = 20) -> tuple[float, float]:
    """Median and 90th percentile of ``fn()`` in microseconds (after ``warm_up`` calls)."""
    for _ in range(warm_up):
        fn()
    times = []
    for _ in range(calls):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return float(np.median(times) * 1e6), float(np.percentile(times, 90) * 1e6)


def torch_call(value_net, feed: dict, model: OnnxPolicy):
    """``value_net`` on a TensorDict of ``feed`` (batch ``[1, N]``)."""
    n = feed["observation"].shape[0]
    agents = {k: torch.from_numpy(v)[None] for k, v in feed.items() if k in ("observation",
                                                                           "adjacency", "status")}
    if model.recurrent:
        agents.update(recurrent_state_h=torch.zeros(1, *model.state_shape(n)),
                      recurrent_state_c=torch.zeros(1, *model.state_shape(n)))
    td = TensorDict({GROUP: TensorDict(agents, batch_size=[1, n]),
                     "is_init": torch.zeros(1, 1, dtype=torch.bool)}, batch_size=[1])

    def call():
        with torch.no_grad():
            value_net(td.clone(False))
    return call


def warm_up_exporter(out_dir: Path) -> None:
    """One throw-away export, so that the first variant's time excludes the exporter's start-up
    (imports and registries, about 3 s)."""
    export_onnx(make_value_network("dqn", 8, hidden=8, q_hidden=()), out_dir / "warm_up.onnx",
                n_agents_example=3)


def bench(run: str, uavs: list[int], args, out_dir: Path) -> list[dict]:
    """One row per N: export time and size of ``run``'s checkpoint, onnxruntime and torch
    latencies (``args``: ``calls``, ``warm_up``, ``threads``)."""
    path = str(ROOT / "docs/results/sixth_report/runs" / run / "policy.pt")
    policy, _ = load_policy(path, [1], 0)
    value_net = policy.module[0]
    info = export_onnx(value_net, out_dir / f"{run}.onnx", n_agents_example=10)
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = args.threads
    session = ort.InferenceSession(info["path"], opts, providers=["CPUExecutionProvider"])
    model = OnnxPolicy(value_net)
    rows = []
    for n in uavs:
        feed = swarm_inputs(path, n)
        if model.recurrent:
            shape = model.state_shape(n)
            feed.update(h=np.zeros(shape, np.float32), c=np.zeros(shape, np.float32))
        ort_med, ort_p90 = time_calls(lambda f=feed: session.run(None, f), args.calls,
                                      args.warm_up)
        torch_med, _ = time_calls(torch_call(value_net, feed, model), args.calls, args.warm_up)
        rows.append({"run": run, "uavs": n, "export_s": info["seconds"],
                     "kib": info["bytes"] / 1024, "ort_us": ort_med, "ort_p90_us": ort_p90,
                     "torch_us": torch_med})
    return rows


#: ``--smoke``: the DQN checkpoint (the quickest export), a few calls, N = 3 and 10
SMOKE = dict(runs=[RUNS[0]], uavs=[3, 10], calls=2, warm_up=1)


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--uavs", type=int, nargs="+", default=[10, 100])
    parser.add_argument("--calls", type=int, default=500)
    parser.add_argument("--threads", type=int, default=1, help="onnxruntime and torch threads")
    parser.add_argument("--runs", nargs="+", default=RUNS, choices=RUNS, help="checkpoints")
    parser.add_argument("--warm-up", type=int, default=20, help="untimed calls before timing")
    parser.add_argument("--smoke", action="store_true",
                        help="a seconds-long run: DQN, N = 3 and 10, 2 calls")
    args = parser.parse_args(argv)
    if args.smoke:
        vars(args).update(SMOKE)
    return args


def main(argv=None) -> None:
    args = parse_args(argv)
    torch.set_num_threads(args.threads)
    print("| variant (checkpoint) | export s | file KiB | N | onnxruntime median us (p90) | "
          "torch TensorDict median us |")
    print("|---|---:|---:|---:|---:|---:|")
    with tempfile.TemporaryDirectory() as tmp:
        warm_up_exporter(Path(tmp))
        for run in args.runs:
            for r in bench(run, args.uavs, args, Path(tmp)):
                print(f"| {r['run']} | {r['export_s']:.1f} | {r['kib']:.0f} | {r['uavs']} | "
                      f"{r['ort_us']:.0f} ({r['ort_p90_us']:.0f}) | {r['torch_us']:.0f} |")


if __name__ == "__main__":
    main()
