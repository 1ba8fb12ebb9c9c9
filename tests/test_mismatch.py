"""A policy run on a scenario whose observation its network cannot read: the error names the
switch that differs, with the trained and the given value; the swarm size is free."""

from __future__ import annotations

import pytest

from ergn_rl import evaluate, load_policy
from ergn_rl.config.cli import run_entry_point
from ergn_rl.policies.loader import check_observation_fits
from tests.conftest import ROOT

RUNS = ROOT / "docs/results/runs"
#: trained at L=30 with 6-bit position codes, beacons (15 cells), frontier sensors, near offsets
DQN = RUNS / "0_dqn_default_s1" / "policy.pt"
TRAINED = dict(size=30, uavs=10, position_bits=6, view_radius=1, beacon_radius=15,
               frontier_sensors=True, near_offsets=True)


@pytest.mark.parametrize("override, message", [
    ({"beacon_radius": 0}, "env.beacon_radius=0 does not fit the checkpoint, trained with "
                           "env.beacon_radius=15 (its network reads the 6 beacon inputs"),
    ({"frontier_sensors": False}, "env.frontier_sensors=false does not fit the checkpoint, "
                                  "trained with env.frontier_sensors=true"),
    ({"near_offsets": False}, "env.near_offsets=false does not fit the checkpoint, trained "
                              "with env.near_offsets=true (its network reads 17 neighbour"),
    ({"view_radius": 2}, "env.view_radius=2 does not fit the checkpoint, trained with "
                         "env.view_radius=1 (its network reads a 3 x 3 explored patch, this "
                         "scenario gives a 5 x 5"),
    ({"position_bits": 8}, "env.position_bits=8 does not fit the checkpoint, trained with "
                           "6-bit position codes (env.position_bits=6); allowed: 6"),
    ({"position_bits": 4}, "env.position_bits=4 does not fit"),
    ({"size": 100}, "env.size=100 gives 7-bit position codes (env.position_bits=6), but the "
                    "checkpoint was trained with 6-bit ones; allowed: an integer <= 64"),
])
def test_a_committed_policy_names_the_switch_that_differs(override, message):
    with pytest.raises(ValueError) as err:
        load_policy(DQN, **override)
    assert str(err.value).startswith(f"invalid config: {message}"), str(err.value)


def test_a_code_sized_by_the_map_blames_the_size_and_says_how_to_keep_it():
    trained = {**TRAINED, "position_bits": None}  # 5 bits at L = 30
    with pytest.raises(ValueError, match=r"env.size=40 gives 6-bit position codes .*trained "
                                         r"with 5-bit ones; allowed: an integer in \[17, 32\]"):
        check_observation_fits(trained, {**trained, "size": 40})
    with pytest.raises(ValueError, match=r"env.size=16 .* or up to 32 with env.position_bits=5"):
        check_observation_fits(trained, {**trained, "size": 16})
    assert check_observation_fits(trained, {**trained, "size": 16, "position_bits": 5}) == 65


def test_beacons_a_network_never_saw_are_refused_and_their_reach_is_free():
    trained = {**TRAINED, "beacon_radius": 0}
    with pytest.raises(ValueError, match="env.beacon_radius=10 .* trained with "
                                         "env.beacon_radius=0 .*; allowed: 0$"):
        check_observation_fits(trained, {**trained, "beacon_radius": 10})
    assert check_observation_fits(TRAINED, {**TRAINED, "beacon_radius": 5}) == 67


@pytest.mark.parametrize("run", ["0_dqn_default_s1", "1_dgn_default_s1", "2_ergn_default_s1",
                                 "p7_ergn_lstm_default_s4"])
def test_no_variant_fixes_the_swarm_size(run):
    policy, env = load_policy(RUNS / run / "policy.pt", batch_size=[2], uavs=4, size=16)
    assert env.rollout(3, policy)["agents", "action"].shape == (2, 3, 4)


def test_the_evaluate_command_names_the_switch_before_writing(tmp_path, capsys):
    out = tmp_path / "eval"

    def not_reached():
        raise AssertionError("the command reached Hydra's main")

    with pytest.raises(SystemExit) as exit_:
        run_entry_point(not_reached, [f"checkpoint={DQN}", "env.beacon_radius=0",
                                      f"out_dir={out}", f"hydra.run.dir={out}"],
                        prepare=evaluate.check_before_hydra)
    lines = capsys.readouterr().err.strip().splitlines()
    assert exit_.value.code == 2 and len(lines) == 1
    assert lines[0].startswith("error: invalid config: env.beacon_radius=0 does not fit")
    assert not out.exists()
