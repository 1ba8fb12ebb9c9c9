"""The folders are the architecture: imports of our own code point one way, at module level.

    envs, modules  <  policies  <  config  <  evaluation  <  training  <  entry points
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "ergn_rl"
LAYER = {"envs": 0, "modules": 0, "policies": 1, "config": 2, "evaluation": 3, "training": 4}
ENTRY = 5  # ergn_rl/*.py (train, evaluate, select, report, export, __init__)
#: our modules that wrap a heavy optional library: the only ones imported inside a function
HEAVY = {"ergn_rl.evaluation.plots": "matplotlib", "ergn_rl.training.ray_collector": "ray",
         "ergn_rl.envs.pettingzoo": "pettingzoo", "ergn_rl.policies.onnx_export": "onnx"}


def _layer(module: str) -> int:
    parts = module.split(".")
    return LAYER.get(parts[1], ENTRY) if len(parts) > 1 else ENTRY


def _own_imports(path: Path):
    """``(module imported, line, at module level?)`` for every import of ``ergn_rl``."""
    tree = ast.parse(path.read_text())
    top = {id(node) for node in tree.body}
    for node in ast.walk(tree):
        names = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module:
            if node.level:  # relative: inside the file's own package
                continue
            names = [node.module]
        for name in names:
            if name == "ergn_rl" or name.startswith("ergn_rl."):
                yield name, node.lineno, id(node) in top


FILES = sorted(PACKAGE.rglob("*.py"))


@pytest.mark.parametrize("path", FILES, ids=lambda p: str(p.relative_to(PACKAGE)))
def test_imports_point_down_and_sit_at_module_level(path):
    rel = path.relative_to(PACKAGE)
    own = LAYER.get(rel.parts[0], ENTRY) if len(rel.parts) > 1 else ENTRY
    for name, line, top_level in _own_imports(path):
        target = _layer(name)
        if name == "ergn_rl" and own == ENTRY:
            continue
        assert target <= own, f"{rel}:{line} imports {name} (a higher layer)"
        if own == 0:
            assert name.split(".")[1] == rel.parts[0], f"{rel}:{line} imports {name}"
        # no import of our own code inside a function (no cycle workarounds), but the lazy
        # import of a module that wraps a heavy optional library
        assert top_level or name in HEAVY, f"{rel}:{line} imports {name} inside a function"
