"""Every script under ``benchmarks/`` in its ``--smoke`` mode: each documented command at tiny
sizes, checked by what it prints (the tables' rows, finite numbers).

The smokes run one after the other in one subprocess (``python tests/test_benchmarks.py``, from
a temporary folder), so that torch, torchrl and the package are imported once for all of them;
each script still runs as ``__main__`` with ``sys.argv = [script, "--smoke"]``.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import re
import runpy
import subprocess
import sys
import tempfile
import time
import traceback
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BENCHMARKS = ROOT / "benchmarks"
MARK = "SMOKE_RESULTS "
# collectors.py starts a local Ray instance: one at a time, on the xdist worker of test_ray.py
pytestmark = pytest.mark.xdist_group("ray")


def table(out: str, header: str) -> list[list[str]]:
    """The cells of each row of every markdown table whose header line starts with ``header``."""
    rows, lines = [], out.splitlines()
    for i, line in enumerate(lines):
        if line.startswith(header) and i + 1 < len(lines) and lines[i + 1].startswith("|---"):
            for row in lines[i + 2:]:
                if not row.startswith("|"):
                    break
                rows.append([c.strip() for c in row.strip().strip("|").split("|")])
    return rows


def numbers(text: str) -> list[float]:
    """Every number in ``text`` (``1,234``, ``0.5``, ``nan``, ``inf``), as floats."""
    found = re.findall(r"-?\d[\d,]*(?:\.\d+)?(?:e[-+]?\d+)?|\bnan\b|\binf\b", text)
    return [float(x.replace(",", "")) for x in found]


def assert_finite(rows: list[list[str]], first: int = 1) -> None:
    """Each row has numbers from column ``first`` on, all finite and not negative."""
    for row in rows:
        values = numbers(" ".join(row[first:]))
        assert values and all(math.isfinite(v) and v >= 0 for v in values), row


def check_update(out: str) -> None:
    floor = table(out, "| variant | threads | GFLOP")
    assert [r[0] for r in floor] == ["ergn", "ergn_lstm"]
    assert_finite(floor)
    memoryless = ["DQNLoss", "fused", "fused, exact=False",
                  "fastest + Adam(fused=True) + ForeachSoftUpdate"]
    every = [*memoryless[:3], "fused stored", "fused stored, exact=False", memoryless[3]]
    expected = [("ergn", c) for c in memoryless] + [("ergn_lstm", c) for c in every]
    for header in ("| variant | threads | configuration | update", "| variant | threads | "
                   "configuration | sample"):
        rows = table(out, header)
        assert [(r[0], r[2]) for r in rows] == expected
        assert_finite([r[3:] for r in rows], first=0)
    assert out.count("Self CPU time total") == 2  # --profile, once per variant


def check_env_throughput(out: str) -> None:
    line = re.compile(r"^\s*(\d+) (torchrl step|torchrl rand_step|raw)\s+(baseline HEAD|this tree)"
                      r"\s+([\d.]+)\s+([\d,]+)\s+([\d,]+)(?:\s+([\d.]+))?$", re.M)
    rows = line.findall(out)
    modes = ["torchrl step", "torchrl rand_step", "raw"]
    both = ["baseline HEAD", "this tree"]
    expected = ([(b, m, e) for b in ("1", "8") for m in modes for e in both]
                + [("8", m, e) for m in modes[::2] for e in both]
                + [("8", m, "this tree") for m in modes[::2]])
    assert [r[:3] for r in rows] == expected
    assert all(float(x.replace(",", "")) > 0 for r in rows for x in r[3:] if x)
    assert sum(bool(r[6]) for r in rows) == 16  # the ratio column of the baseline runs
    assert "obs_dim=65" in out and "frontier_sensors=False, near_offsets=False" in out
    assert re.search(r"B=8: [\d.]+ ms of op time per raw step", out)


def check_modules(out: str) -> None:
    rows = table(out, "| N | mean neighbours")
    assert [r[0] for r in rows] == ["3", "10", "10"] and "dense 30x30" in out
    assert all(len(r) == 7 for r in rows)
    assert_finite(rows)


def check_guide(out: str) -> None:
    rows = table(out, "| N | L | env step")
    assert [r[:2] for r in rows] == [["10", "30"], ["20", "16"]]
    assert all(len(r) == 7 for r in rows)
    assert_finite(rows)


def check_replay_memory(out: str) -> None:
    tables = [table(t, "| variant | N | bytes") for t in out.split("with the next LSTM state:")]
    for rows in tables:
        assert [r[0] for r in rows] == ["dqn", "dgn", "ergn", "ergn_lstm"]
        assert_finite(rows)
    slim, full = ({r[0]: numbers(r[2])[0] for r in rows} for rows in tables)
    assert slim["ergn_lstm"] < full["ergn_lstm"]  # the next LSTM state, left out of the loop's
    assert all(slim[v] == full[v] for v in ("dqn", "dgn", "ergn"))
    assert numbers(tables[0][3][4])[0] == 0 < numbers(tables[1][3][4])[0]  # unread LSTM next


def check_train_throughput(out: str) -> None:
    rows = table(out, "| variant | frames/s")
    assert [r[0] for r in rows] == ["ergn_lstm"]
    assert_finite(rows)
    assert numbers(rows[0][1])[0] > 0


def check_train_compare(out: str) -> None:
    rows = table(out, "| setting | code")
    assert [r[:3] for r in rows] == [["smoke", "before", "1"], ["smoke", "after", "1"]]
    assert_finite(rows, first=3)
    assert all(numbers(r[3])[0] > 0 for r in rows)


def check_onnx_latency(out: str) -> None:
    rows = table(out, "| variant (checkpoint)")
    assert [(r[0], r[3]) for r in rows] == [("0_dqn_s0", "3"), ("0_dqn_s0", "10")]
    assert_finite(rows)


def check_collectors(out: str) -> None:
    rows = re.findall(r"^(sync 1 x 2|ray  1 x 2)\s+(.*)$", out, re.M)
    assert [r[0] for r in rows] == ["sync 1 x 2", "ray  1 x 2"]
    assert all(numbers(r[1])[-2] > 0 for r in rows), rows


def check_any(out: str) -> None:
    """A script without its own check: it printed table rows, every number in them finite."""
    rows = [line for line in out.splitlines() if line.startswith("| ") and numbers(line)]
    assert rows and all(math.isfinite(v) for row in rows for v in numbers(row)), rows


def check_exact_resume(out: str) -> None:
    rows = table(out, "| variant | threads | buffer")
    assert [r[0] for r in rows] == ["ergn_lstm"]
    assert_finite(rows)
    assert float(rows[0][5].split()[0]) > float(rows[0][3].split()[0])  # the dump is the bulk


CHECKS = {"exact_resume": check_exact_resume, "update": check_update,
          "replay_memory": check_replay_memory,
          "env_throughput": check_env_throughput, "modules": check_modules,
          "guide": check_guide, "train_throughput": check_train_throughput,
          "train_compare": check_train_compare, "onnx_latency": check_onnx_latency,
          "collectors": check_collectors}
# every script there is, with its check (check_any for one not listed); Ray's last
SCRIPTS = sorted(sorted(p.stem for p in BENCHMARKS.glob("*.py")), key=lambda s: s == "collectors")


def test_the_documented_scripts_are_there():
    assert set(CHECKS) <= set(SCRIPTS)


@pytest.fixture(scope="module")
def smoke() -> dict:
    """``{script: {"ok", "out", "seconds"}}`` of one subprocess running every smoke."""
    env = {**os.environ, "OMP_NUM_THREADS": "1", "WANDB_MODE": "offline", "RL_WARNINGS": "False"}
    with tempfile.TemporaryDirectory() as cwd:  # nothing a smoke writes lands in the checkout
        proc = subprocess.run([sys.executable, __file__, *SCRIPTS], cwd=cwd, env=env, text=True,
                              capture_output=True, timeout=900)
    results = [line for line in proc.stdout.splitlines() if line.startswith(MARK)]
    assert proc.returncode == 0 and results, f"{proc.stdout[-3000:]}\n{proc.stderr[-6000:]}"
    return json.loads(results[-1][len(MARK):])


@pytest.mark.parametrize("script", SCRIPTS)
def test_smoke(smoke, script):
    result = smoke[script]
    assert result["ok"], result["out"][-6000:]
    try:
        CHECKS.get(script, check_any)(result["out"])
    except AssertionError as err:
        raise AssertionError(f"{script}.py --smoke printed:\n{result['out'][-6000:]}") from err


def run_smokes(names: list[str]) -> dict:
    """Run ``benchmarks/<name>.py --smoke`` for each name in this process, capturing its
    output (a failure is recorded with its traceback, and the next script runs)."""
    sys.path.insert(0, str(BENCHMARKS))  # the scripts import their siblings
    results = {}
    for name in names:
        path, buf = BENCHMARKS / f"{name}.py", io.StringIO()
        sys.argv, start, ok = [str(path), "--smoke"], time.perf_counter(), True
        with contextlib.redirect_stdout(buf):
            try:
                runpy.run_path(str(path), run_name="__main__")
            except BaseException as err:  # noqa: BLE001 - SystemExit from argparse included
                ok = isinstance(err, SystemExit) and err.code in (0, None)
                print(traceback.format_exc())
        results[name] = {"ok": ok, "out": buf.getvalue(),
                         "seconds": round(time.perf_counter() - start, 1)}
    return results


if __name__ == "__main__":
    print(MARK + json.dumps(run_smokes(sys.argv[1:])), flush=True)
