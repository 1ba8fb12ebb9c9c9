"""scripts/learning_check.py: the learning check of an inexact switch, on hand-made runs."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path
from types import SimpleNamespace

import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "learning_check.py"
_spec = importlib.util.spec_from_file_location("learning_check", SCRIPT)
learning_check = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(learning_check)


def _main(capsys, *args: str):
    code = learning_check.main(list(args))
    out = capsys.readouterr()
    return SimpleNamespace(returncode=code, stdout=out.out, stderr=out.err)


def _run(path: Path, cells: float, repaired: float, healthy: float) -> None:
    path.mkdir(parents=True)
    (path / "evaluation_summary.json").write_text(json.dumps(
        {"coverage_final_mean": cells, "repaired_mean": repaired, "healthy_100_mean": healthy}))


def _check(capsys, tmp_path: Path, *candidates: tuple[float, float, float]):
    for i, cells in enumerate((820.0, 830.0, 840.0)):  # mean 830, t-CI +-24.8
        _run(tmp_path / "ref" / f"s{i}", cells, 78.0 + i, 8.5 + 0.1 * i)
    for i, values in enumerate(candidates):
        _run(tmp_path / "cand" / f"s{i}", *values)
    return _main(capsys, str(tmp_path / "ref" / "*"), str(tmp_path / "cand" / "*"))


def test_a_candidate_mean_inside_on_every_metric_passes(capsys, tmp_path):
    # seed 0's 856 cells is outside [805.2, 854.8]; the candidates' mean (832) is inside
    out = _check(capsys, tmp_path, (856.0, 79.0, 8.6), (808.0, 79.0, 8.6))
    assert out.returncode == 0, out.stdout + out.stderr
    assert "| cells @ 200 | 830.0 [805.2, 854.8] | 856.0, 808.0 | 832.0 | yes | 1 of 2 |" \
        in out.stdout
    assert "PASS: 2 candidate seeds against 3 reference seeds" in out.stdout


def test_one_metric_outside_fails(capsys, tmp_path):
    out = _check(capsys, tmp_path, (830.0, 60.0, 8.6), (830.0, 61.0, 8.6))  # repairs far below
    assert out.returncode == 1
    assert "| repaired | 79.0 [76.5, 81.5] | 60.0, 61.0 | 60.5 | no | 0 of 2 |" in out.stdout
    assert "FAIL" in out.stdout


def test_too_few_runs_is_one_line(capsys, tmp_path):
    with pytest.raises(SystemExit) as exit_:
        learning_check.main([str(tmp_path / "none*"), str(tmp_path / "x*")])
    assert exit_.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert "need two or more evaluated reference runs" in err
