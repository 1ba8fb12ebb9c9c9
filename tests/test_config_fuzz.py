"""Config fuzz: every field, given a wrong type or an out-of-range value on the command line, is
refused with one ``error:`` line naming that field, status 2, and nothing written.

The fields are every row of ``FIELDS`` (``python -m ergn_rl.train``), of ``EVAL_FIELDS``
(``python -m ergn_rl.evaluate``) and every scenario field of ``conf/env/paper.yaml`` (for
training, a scripted evaluation and a checkpoint's evaluation). A field's bad values are the
candidates of ``CANDIDATES`` that its own rule refuses (the ``Field`` predicate, or the
environment's validation), so a new field is covered as soon as it exists, and a field that no
candidate breaks fails :func:`test_every_field_has_bad_values`.

Every bad value goes through the entry point's checks in-process (Hydra's override parser and
merge, then the command's checks); the first bad value of the first field of every section also
goes through ``run_entry_point`` itself, aimed at an existing run directory that must stay
byte-for-byte unchanged, and one training command runs as a real subprocess.
"""

from __future__ import annotations

import copy
import functools
import re
from pathlib import Path

import pytest
import yaml
from hydra._internal.config_loader_impl import ConfigLoaderImpl
from hydra.core.override_parser.overrides_parser import OverridesParser
from omegaconf import open_dict

from ergn_rl import evaluate, train
from ergn_rl.config import conf_dir
from ergn_rl.config.cli import compose_command, hydra_errors_in_one_line, run_entry_point
from ergn_rl.config.schema import EVAL_FIELDS, FIELDS
from ergn_rl.envs import validate_config as validate_scenario
from ergn_rl.envs.factory import scenario_fields
from ergn_rl.evaluation.command import check_command
from tests.conftest import ROOT, run_cli

#: override texts tried on every field: wrong types, then numbers around the usual bounds
CANDIDATES = ("nope", "true", "[nope]", "{a:1}", "null", "-1", "0", "1.5")
POLICY = ROOT / "docs/results/runs/p7_ergn_lstm_default_s4/policy.pt"
SCENARIO = [k for k in yaml.safe_load((conf_dir() / "env/paper.yaml").read_text())
            if k != "batch"]
PARSER = OverridesParser.create()


def _value(text: str):
    return PARSER.parse_overrides([f"x={text}"])[0].value()


@functools.cache
def _paper_scenario() -> dict:
    return scenario_fields(_base("train", ()).env)


@functools.cache
def _scenario_refuses(field: str, text: str) -> bool:
    try:
        validate_scenario(**{**_paper_scenario(), field: _value(text)})
    except (TypeError, ValueError):
        return True
    return False


@functools.cache
def _bad_values(entry: str, field: str) -> list[str]:
    """The candidates the field's own rule refuses."""
    if field.startswith("env.") and field != "env.batch":
        return [t for t in CANDIDATES if _scenario_refuses(field[4:], t)]
    rule = (EVAL_FIELDS if entry == "evaluate" else FIELDS)[field]
    return [t for t in CANDIDATES if not rule.ok(_value(t))]


#: (entry point, base arguments, field) for every field the fuzz covers
CASES = ([("train", (), f) for f in FIELDS]
         + [("train", (), f"env.{f}") for f in SCENARIO]
         + [("evaluate", (), f) for f in EVAL_FIELDS]
         + [("evaluate", ("algo=frontier",), f"env.{f}") for f in SCENARIO]
         + [("evaluate", (f"checkpoint={POLICY}",), f"env.{f}") for f in SCENARIO])
#: the first field of each section, for the runs through ``run_entry_point`` (Hydra's compose
#: takes a few tenths of a second, too long to repeat for all of them)
def _first_of_each_section(cases: list) -> list:
    seen, out = set(), []
    for entry, args, field in cases:
        scenario = field.startswith("env.") and field[4:] in SCENARIO
        key = (entry, args, "scenario" if scenario else field.split(".")[0])
        if key not in seen:
            seen.add(key)
            out.append((entry, args, field))
    return out


CLI_CASES = _first_of_each_section(CASES)
_BASE: dict = {}


def _base(entry: str, args: tuple):
    """The command's composed config, without the ``hydra`` node (as Hydra's task gets it)."""
    if (entry, args) not in _BASE:
        cfg = compose_command(list(args), "config" if entry == "train" else "evaluate")
        with open_dict(cfg):
            del cfg["hydra"]
        _BASE[entry, args] = cfg
    return copy.deepcopy(_BASE[entry, args])


def _error(entry: str, args: tuple, override: str) -> str | None:
    """The entry point's checks on ``args + [override]``: the message, or None if accepted."""
    cfg = _base(entry, args)
    try:
        with hydra_errors_in_one_line():
            ConfigLoaderImpl._apply_overrides_to_config(PARSER.parse_overrides([override]), cfg)
        if entry == "train":
            train.check_command(cfg)
        else:
            check_command(cfg, [*args, override])
    except ValueError as err:
        return str(err)
    return None


def _names(message: str, field: str) -> bool:
    """``message`` is about ``field`` (the first field it names)."""
    lead = r"invalid (config|command line): (Error merging override |Could not override ')?"
    return re.match(lead + re.escape(field) + r"(?![\w.])", message) is not None


def _id(case) -> str:
    entry, args, field = case
    return f"{entry}{'+ckpt' if args and 'checkpoint' in args[0] else ''}:{field}"


def test_every_field_has_bad_values():
    unbreakable = [f"{e}:{f}" for e, _, f in CASES if not _bad_values(e, f)]
    assert not unbreakable, f"the fuzz has no bad value for {unbreakable}: add a candidate"
    assert len(CASES) >= len(FIELDS) + len(EVAL_FIELDS) + 3 * len(SCENARIO)


@pytest.mark.parametrize("case", CASES, ids=_id)
def test_every_bad_value_is_refused_naming_its_field(case):
    entry, args, field = case
    for text in _bad_values(entry, field):
        message = _error(entry, args, f"{field}={text}")
        assert message is not None, f"{field}={text} slipped through"
        assert "\n" not in message and _names(message, field), (text, message)


# --- the same through run_entry_point, aimed at an existing run ---------------------------------


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    """A run directory as a training run leaves it (by hand: the fuzz must not write there)."""
    run = tmp_path_factory.mktemp("fuzz") / "run"
    (run / "checkpoints").mkdir(parents=True)
    (run / ".hydra").mkdir()
    (run / "checkpoints" / "last.pt").write_bytes(POLICY.read_bytes())
    (run / "metrics.csv").write_text("frames,loss\n400,1.0\n")
    (run / "config.yaml").write_text("seed: 0\n")
    (run / ".hydra" / "overrides.yaml").write_text("- seed=0\n")
    return run


def _snapshot(root: Path) -> dict:
    return {str(p.relative_to(root)): p.read_bytes() if p.is_file() else None
            for p in sorted(root.rglob("*"))}


def _not_reached() -> None:
    raise AssertionError("the command reached Hydra's main: a bad value slipped through")


PREPARE = {"train": train.claim_run_dir, "evaluate": evaluate.check_before_hydra}


@pytest.mark.parametrize("case", CLI_CASES, ids=_id)
def test_the_entry_point_refuses_in_one_line_and_writes_nothing(case, run_dir, capsys):
    entry, args, field = case
    before = _snapshot(run_dir)
    argv = [*args, f"{field}={_bad_values(entry, field)[0]}", f"hydra.run.dir={run_dir}"]
    if entry == "evaluate" and field != "out_dir":
        argv.append(f"out_dir={run_dir}")
    with pytest.raises(SystemExit) as exit_:
        run_entry_point(_not_reached, argv, prepare=PREPARE[entry])
    lines = capsys.readouterr().err.strip().splitlines()
    assert exit_.value.code == 2 and len(lines) == 1 and lines[0].startswith("error: ")
    assert _names(lines[0][len("error: "):], field), lines
    assert _snapshot(run_dir) == before


@pytest.mark.slow
def test_the_real_command_refuses_in_one_line_and_writes_nothing(run_dir):
    before = _snapshot(run_dir)
    proc = run_cli("ergn_rl.train", ["td.gamma=1.5", f"hydra.run.dir={run_dir}"], check=False,
                   timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr == "error: invalid config: td.gamma=1.5; allowed: a number in [0, 1]\n"
    assert _snapshot(run_dir) == before
