"""Shared helpers: compose the Hydra config in-process, and run the real CLI in a subprocess."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

# a scenario and budget small enough for a CLI run in a few seconds, under recipe=base: the
# default recipe's margin term has the guide decide for every UAV at every step, which the
# plumbing these runs test does not need (tests/test_guide_margin.py and test_config.py cover
# the default; a later recipe= in the same list wins)
TINY = ["recipe=base", "env=small", "loop.total_frames=1600", "loop.frames_per_batch=400",
        "loop.init_random_frames=400", "replay.buffer_size=4000", "replay.batch_size=32",
        "loop.updates_per_batch=4", "explore.eps_frames=800", "loop.checkpoint_every=800",
        "eval.episodes=4", "algo.hidden=32", "algo.q_hidden=[32]", "algo.lstm_hidden=16",
        "threads=1", "loop.progress=lines"]


def compose(overrides: list[str], config_name: str = "config"):
    """The config Hydra would build for ``python -m ergn_rl.train <overrides>``."""
    from ergn_rl.config import compose_config

    return compose_config(overrides, config_name)


def run_cli(module: str, args: list[str], timeout: float = 300, check: bool = True,
            extra_env: dict | None = None, **kwargs) -> subprocess.CompletedProcess:
    """``python -m <module> <args>`` from the repository root, output captured."""
    env = {**os.environ, "WANDB_MODE": "offline", "OMP_NUM_THREADS": "1", **(extra_env or {})}
    proc = subprocess.run([sys.executable, "-m", module, *args], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=timeout, **kwargs)
    if check and proc.returncode != 0:
        raise AssertionError(f"{module} {args} failed ({proc.returncode}):\n"
                             f"{proc.stdout[-3000:]}\n{proc.stderr[-6000:]}")
    return proc


@pytest.fixture
def tiny():
    return list(TINY)


# --- the device the device-capable tests run on -------------------------------------------
# A test that takes the ``device`` fixture is device-capable: it must pass on CPU (the default,
# as in CI) and on CUDA (``ERGN_TEST_DEVICE=cuda``, ``scripts/gpu_check.sh``). Such tests get
# the ``device`` marker, so ``pytest -m device`` selects them.
DEVICE_ENV = "ERGN_TEST_DEVICE"


def pytest_configure(config):
    config.addinivalue_line("markers", f"device: takes the `device` fixture (${DEVICE_ENV}, "
                                       "default cpu; `pytest -m device` selects them)")


def pytest_collection_modifyitems(items):
    for item in items:
        if "device" in getattr(item, "fixturenames", ()):
            item.add_marker(pytest.mark.device)


@pytest.fixture(scope="session")
def device():
    """``torch.device`` named by ``$ERGN_TEST_DEVICE`` (``cpu`` unless set; ``cuda``,
    ``cuda:K``); a device this machine lacks fails the test with the config's one line."""
    from ergn_rl.config import ConfigError, resolve_device

    name = os.environ.get(DEVICE_ENV, "cpu")
    try:
        return resolve_device(name)
    except ConfigError as err:
        pytest.fail(f"{DEVICE_ENV}={name}: {err}", pytrace=False)
