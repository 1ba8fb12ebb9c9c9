"""The training pipeline in-process: config errors, epsilon schedule, done expansion,
determinism, NaN handling, checkpoint atomicity, and acting-time == loss-time Q-values."""

from __future__ import annotations

import csv

import pytest
import torch
from omegaconf import OmegaConf
from tensordict import TensorDict
from torchrl.collectors import Collector

from ergn_rl.config import validate_config
from ergn_rl.envs import UAVExplorationEnv, make_env, scenario_fields
from ergn_rl.modules import AgentLSTM
from ergn_rl.policies import (
    load_checkpoint,
    make_qvalue_actor,
    make_value_net_from_cfg,
    value_net_primers,
)
from ergn_rl.training import builders as B
from ergn_rl.training import replay as R
from ergn_rl.training.agent_done import AgentDone
from ergn_rl.training.experiment import NonFiniteLossError
from ergn_rl.training.loop import train
from ergn_rl.training.reward import TrainingReward
from tests.conftest import compose


@pytest.mark.parametrize("override, field", [
    ("td.gamma=1.5", "td.gamma"), ("optim.lr=0", "optim.lr"),
    ("replay.batch_size=0", "replay.batch_size"), ("explore.eps_end=0.95", "explore.eps_end"),
    ("td.loss=huber", "td.loss"), ("td.target_update=never", "td.target_update"),
    ("algo.heads=3", "algo.heads"), ("algo.lstm_position=middle", "algo.lstm_position"),
    ("env.batch=0", "env.batch"), ("device=tpu", "device"), ("seed=-1", "seed"),
    ("collector.workers=0", "collector.workers"), ("logger.backend=mlflow", "logger.backend"),
    ("reward.stranded_bonus=-5", "reward.stranded_bonus"), ("reward.team=2", "reward.team"),
    ("explore.guide=oracle", "explore.guide"), ("replay.buffer_gb=0", "replay.buffer_gb"),
    ("loop.progress=loud", "loop.progress"), ("td.tau=0", "td.tau"),
])
def test_invalid_values_name_the_field(override, field):
    with pytest.raises(ValueError, match=field.replace(".", r"\.")):
        validate_config(compose([override]))


@pytest.mark.parametrize("override, field", [("env.uavs=0", "uavs"), ("env.size=0", "size"),
                                             ("env.comm_range=-1", "comm_range"),
                                             ("env.energy_init=[40,20]", "energy_init")])
def test_invalid_scenario_fails_before_any_file_is_written(override, field, tiny, tmp_path):
    with pytest.raises(ValueError, match=field):
        train(compose([*tiny, override]), tmp_path / "run")
    assert not (tmp_path / "run" / "metrics.csv").exists()


def test_scripted_algo_cannot_be_trained(tmp_path):
    with pytest.raises(ValueError, match="ergn_rl.evaluate algo=frontier"):
        train(compose(["algo=frontier"]), tmp_path)


def test_prioritized_sampler_is_checked_at_config_time():
    try:
        from torchrl.data import PrioritizedSampler

        PrioritizedSampler(8, alpha=0.6, beta=0.4)
        available = True
    except Exception:  # noqa: BLE001
        available = False
    cfg = compose(["replay.sampler=prioritized"])
    if available:
        validate_config(cfg)
    else:
        with pytest.raises(ValueError, match="replay.sampler"):
            validate_config(cfg)


def test_epsilon_is_one_while_filling_then_linear_to_the_floor():
    ex = compose(["explore.eps_frames=1000", "explore.eps_init=0.9",
                  "explore.eps_end=0.1"]).explore
    assert B.epsilon_at(0, ex, 100) == 1.0 and B.epsilon_at(99, ex, 100) == 1.0
    assert B.epsilon_at(100, ex, 100) == pytest.approx(0.9)
    assert B.epsilon_at(600, ex, 100) == pytest.approx(0.5)
    assert B.epsilon_at(1100, ex, 100) == pytest.approx(0.1) == B.epsilon_at(10**9, ex, 100)


def test_metrics_csv_reopened_keeps_the_files_own_columns(tmp_path):
    from ergn_rl.training.progress import COLUMNS, MetricsCSV

    path = tmp_path / "metrics.csv"
    path.write_text("iteration,frames,loss\n1,400,0.5\n")  # a run started by an older version
    m = MetricsCSV(path)
    m.write({"iteration": 2, "frames": 800, "loss": 0.25, "lr": 1e-4})
    m.close()
    with open(path) as fh:
        rows = list(csv.reader(fh))
    assert rows == [["iteration", "frames", "loss"], ["1", "400", "0.5"], ["2", "800", "0.25"]]
    fresh = MetricsCSV(tmp_path / "new.csv")
    fresh.close()
    assert (tmp_path / "new.csv").read_text().strip() == ",".join(COLUMNS)


def test_agent_done_expands_flags_and_leaves_the_reward_alone():
    td = TensorDict({"next": {"done": torch.tensor([[True], [False]]),
                              "terminated": torch.tensor([[False], [False]]),
                              "agents": TensorDict({"reward": torch.full((2, 3, 1), 2.0)},
                                                   [2, 3])}}, [2])
    out = AgentDone()(td)
    assert out["next", "agents", "done"].shape == (2, 3, 1)
    assert out["next", "agents", "done"][0].all() and not out["next", "agents", "done"][1].any()
    assert ("next", "agents", "train_reward") not in out.keys(True)
    out = TrainingReward(scale=0.5)(out)
    assert torch.equal(out["next", "agents", "train_reward"], torch.ones(2, 3, 1))
    assert torch.equal(out["next", "agents", "reward"], torch.full((2, 3, 1), 2.0))


def _metrics(run_dir):
    with open(run_dir / "metrics.csv") as fh:
        return [{k: r[k] for k in ("frames", "loss", "q_mean", "coverage", "episode_return")}
                for r in csv.DictReader(fh)]


def test_same_seed_same_metrics(tiny, tmp_path):
    overrides = [*tiny, "algo=ergn_lstm", "eval.episodes=0", "logger=none", "seed=3"]
    train(compose(overrides), tmp_path / "a")
    train(compose(overrides), tmp_path / "b")
    train(compose([*overrides[:-1], "seed=4"]), tmp_path / "c")
    a, b, c = (_metrics(tmp_path / x) for x in "abc")
    assert a == b
    assert a != c


def test_nan_loss_stops_with_a_clear_error_and_keeps_the_checkpoint(tiny, tmp_path):
    run = tmp_path / "run"
    train(compose([*tiny, "algo=dqn", "eval.episodes=0", "logger=none"]), run)
    before = load_checkpoint(run)["counters"]
    with pytest.raises(NonFiniteLossError, match="loss became"):
        train(compose([*tiny, "algo=dqn", f"resume={run}", "loop.total_frames=4000",
                       "reward.scale=1e38"]), tmp_path / "other",
              overrides=["loop.total_frames=4000", "reward.scale=1e38"])
    assert load_checkpoint(run)["counters"] == before


def test_lstm_loss_time_q_equals_acting_time_q(tiny):
    """Transitions replayed from the buffer give the Q-values the policy acted with (the
    stored hidden state is used, in step mode, even though DQNLoss runs in recurrent mode)."""
    cfg = compose([*tiny, "algo=ergn_lstm"])
    torch.manual_seed(0)
    value_net, actor, env = _learner(cfg)
    with torch.no_grad():
        rollout = env.rollout(20, actor)  # [4, 20]
    batch = B.make_postproc(cfg.reward, cfg.env)(rollout)
    loss_module, _ = B.make_loss(actor, cfg.td)
    flat = batch.select(*R.transition_keys(value_net)).reshape(-1)
    perm = torch.randperm(flat.shape[0])
    sample = flat[perm].clone()
    acted = rollout.reshape(-1)[perm]["agents", "action_value"]
    from torchrl.modules import set_recurrent_mode

    with set_recurrent_mode(True), torch.no_grad():
        replayed = value_net(sample.clone())["agents", "action_value"]
    torch.testing.assert_close(replayed, acted)
    loss = loss_module(sample)["loss"]
    assert torch.isfinite(loss)
    h = rollout["agents", "recurrent_state_h"]
    assert h[:, 0].abs().sum() == 0 and h[:, 5].abs().sum() > 0  # zero at reset, then advances


def _learner(cfg, max_steps=None, sequences=False):
    """``(value_net, greedy actor, env of 4 worlds)`` for ``cfg``, built as the loop does."""
    scenario = scenario_fields(cfg.env)
    if max_steps:
        scenario["max_steps"] = max_steps
    probe = UAVExplorationEnv(**scenario, batch_size=[1])
    value_net = make_value_net_from_cfg(cfg.algo, probe.obs_dim, "cpu")
    if sequences:
        R.use_sequence_training(value_net)
    primers = tuple(value_net_primers(value_net, probe.n_agents))
    env = make_env(scenario, 4, "cpu", 0, primers)
    return value_net, make_qvalue_actor(value_net, env.full_action_spec_unbatched), env


def _collect_for_sequences(cfg, max_steps=None):
    """A sequence-mode ERGN-LSTM, its actor, and one collector batch [4 worlds, 25 steps]
    replayed into the configured slice buffer: ``(value_net, actor, batch, buffer)``."""
    torch.manual_seed(0)
    value_net, actor, env = _learner(cfg, max_steps, sequences=True)
    collector = Collector(env, actor, frames_per_batch=4 * 25, total_frames=4 * 25,
                          postproc=B.make_postproc(cfg.reward, cfg.env),
                          auto_register_policy_transforms=False)
    batch = next(iter(collector))
    collector.shutdown()
    buffer = R.make_replay_buffer(cfg.replay, int(cfg.replay.buffer_size),
                                  seq_len=int(cfg.replay.seq_len),
                                  burn_in=int(cfg.replay.burn_in))
    buffer.extend(batch.select(*R.transition_keys(value_net, sequences=True)).reshape(-1))
    return value_net, actor, batch, buffer


def test_lstm_sequence_training_replays_slices_with_acting_time_q(tiny):
    """With ``replay.seq_len``, the buffer hands out runs of consecutive steps of one episode and
    the LSTM unrolls along them from the stored state at each run's start: with unchanged
    weights that reproduces, at every step of every run, the Q-values the policy acted with."""
    seq_len = 4
    cfg = compose([*tiny, "algo=ergn_lstm", f"replay.seq_len={seq_len}"])
    value_net, actor, batch, buffer = _collect_for_sequences(cfg, max_steps=10)  # ends inside
    assert R.sequence_len(cfg.replay, value_net) == seq_len
    sample = buffer.sample().reshape(-1, seq_len)
    assert sample.shape == (cfg.replay.batch_size // seq_len, seq_len)
    traj = sample["collector", "traj_ids"]
    assert (traj == traj[:, :1]).all()  # a run never spans two episodes
    assert not sample["is_init"][:, 1:].any()
    # the acting-time Q of each sampled step, found by its (trajectory, step in episode)
    acted = {}
    for w in range(4):
        for t in range(25):
            key = (int(batch["collector", "traj_ids"][w, t]),
                   batch["agents", "observation"][w, t].sum().item())
            acted[key] = batch["agents", "action_value"][w, t]
    from torchrl.modules import set_recurrent_mode

    with set_recurrent_mode(True), torch.no_grad():
        replayed = value_net(sample.clone())["agents", "action_value"]
    hidden = sample["agents", "recurrent_state_h"]
    assert hidden[:, 1:].abs().sum() > 0  # stored states exist but only the first is read
    for i in range(sample.shape[0]):
        for t in range(seq_len):
            key = (int(traj[i, t]), sample["agents", "observation"][i, t].sum().item())
            torch.testing.assert_close(replayed[i, t], acted[key])
    # the step mode (one transition from its own stored state) gives the same numbers
    step = value_net(sample.clone())["agents", "action_value"]
    torch.testing.assert_close(step, replayed)
    loss_module, _ = B.make_loss(actor, cfg.td)
    loss = loss_module(sample)["loss"]
    assert torch.isfinite(loss)
    loss.backward()
    lstm = next(m for m in value_net.modules() if isinstance(m, AgentLSTM))
    assert lstm.lstm.weight_hh_l0.grad.abs().sum() > 0  # gradients flow through time


def test_burn_in_refreshes_the_stored_state_with_the_current_weights(tiny):
    seq_len, burn_in = 4, 3
    cfg = compose([*tiny, "algo=ergn_lstm", f"replay.seq_len={seq_len}",
                   f"replay.burn_in={burn_in}"])
    value_net, actor, batch, buffer = _collect_for_sequences(cfg)
    sample = buffer.sample().reshape(-1, burn_in + seq_len)
    assert sample.shape == (cfg.replay.batch_size // seq_len, burn_in + seq_len)
    key = ("agents", "recurrent_state_h")
    # same weights as when acting: the refreshed states are the stored ones
    same = R.refresh_recurrent_state(value_net, sample, burn_in)
    assert same.shape == (sample.shape[0], seq_len)
    torch.testing.assert_close(same.get(key), sample[:, burn_in:].get(key))
    torch.testing.assert_close(same.get(("next", *key)), sample[:, burn_in:].get(("next", *key)))
    # new weights: the first state is recomputed, the later stored ones are left (never read)
    with torch.no_grad():
        for p in value_net.parameters():
            p.add_(0.1 * torch.randn_like(p))
    fresh = R.refresh_recurrent_state(value_net, sample, burn_in)
    assert not torch.allclose(fresh.get(key)[:, 0], sample.get(key)[:, burn_in])
    torch.testing.assert_close(fresh.get(key)[:, 1:], sample.get(key)[:, burn_in + 1:])
    loss_module, _ = B.make_loss(actor, cfg.td)
    assert torch.isfinite(loss_module(fresh)["loss"])


def test_sequence_training_runs_end_to_end(tiny, tmp_path):
    summary = train(compose([*tiny, "algo=ergn_lstm", "replay.seq_len=4", "replay.burn_in=2",
                             "td.n_step=1",
                             "eval.episodes=2", "logger=none"]), tmp_path)
    assert summary["updates"] > 0 and summary["eval"]["episodes"] == 2
    rows = _metrics(tmp_path)
    assert all(r["loss"] not in ("", "nan") for r in rows[1:])


@pytest.mark.parametrize("override,message", [
    (["replay.seq_len=5"], "divisor of replay.batch_size"),
    (["replay.seq_len=64", "replay.batch_size=128"], r"in \[1, 50\].*steps per world"),
    (["replay.seq_len=0"], "integer >= 1"),
])
def test_bad_seq_len_is_refused(tiny, override, message):
    with pytest.raises(ValueError, match=message):
        validate_config(compose([*tiny, "algo=ergn_lstm", *override]))


def test_seq_len_is_ignored_by_variants_without_memory(tiny):
    cfg = compose([*tiny, "algo=ergn", "replay.seq_len=4"])
    net = make_value_net_from_cfg(cfg.algo, 30, "cpu")
    assert R.sequence_len(cfg.replay, net) == 1


def test_resume_rejects_a_model_change(tiny, tmp_path):
    run = tmp_path / "run"
    train(compose([*tiny, "algo=dgn", "eval.episodes=0", "logger=none"]), run)
    with pytest.raises(ValueError, match="algo.hidden"):
        train(compose([*tiny, "algo=dgn", "algo.hidden=64", f"resume={run}"]), tmp_path / "x",
              overrides=["algo.hidden=64"])


def test_resolved_config_is_saved_with_the_run(tiny, tmp_path):
    train(compose([*tiny, "algo=dqn", "eval.episodes=0", "logger=none"]), tmp_path)
    saved = OmegaConf.load(tmp_path / "config.yaml")
    assert saved.algo.name == "dqn" and saved.env.size == 8


def test_guided_exploration_takes_the_guides_actions_when_eps_is_one():
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    from ergn_rl.policies.scripted import FrontierExplorer
    from ergn_rl.training.exploration import GuidedEGreedy

    explored = torch.ones(1, 8, 8, dtype=torch.bool)
    explored[0, 7, 7] = False
    td = TensorDict({"agents": TensorDict({
        "position": torch.tensor([[[0, 0], [3, 0], [7, 0]]]),
        "status": torch.tensor([[False, True, True]]),
        "action": torch.tensor([[1, 1, 1]])}, [1, 3]), "explored": explored}, [1])
    guided = GuidedEGreedy(FrontierExplorer(), eps_init=1.0, uniform=0.0)
    assert guided(td.clone())["agents", "action"].tolist() == [[4, 2, 0]]
    guided.eps.fill_(0.0)
    assert guided(td.clone())["agents", "action"].tolist() == [[1, 1, 1]]
    guided.eps.fill_(1.0)
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        assert guided(td.clone())["agents", "action"].tolist() == [[1, 1, 1]]


def test_the_next_lstm_state_is_not_stored_and_the_loss_does_not_need_it(tiny):
    """Single transitions leave ``("next", "agents", "recurrent_state_*")`` out of the buffer
    (DQNLoss recomputes it): the loss and its gradients are those of the full transition."""
    from ergn_rl.training.fused_loss import dqn_loss_like
    from ergn_rl.training.n_step import n_step_returns

    cfg = compose([*tiny, "algo=ergn_lstm"])
    torch.manual_seed(0)
    value_net, actor, env = _learner(cfg)
    with torch.no_grad():
        batch = B.make_postproc(cfg.reward, cfg.env)(env.rollout(12, actor))
    slim, full = (n_step_returns(batch.select(*R.transition_keys(value_net, keep_next_state=k)),
                                 3, 0.95).reshape(-1) for k in (False, True))
    assert ("next", "agents", "recurrent_state_h") in full.keys(True)
    assert ("next", "agents", "recurrent_state_h") not in slim.keys(True)
    fused, _ = B.make_loss(actor, cfg.td)
    for loss_module in (fused, dqn_loss_like(fused)):
        grads = []
        for sample in (slim, full):
            loss_module.zero_grad()
            loss = loss_module(sample.clone())["loss"]
            loss.backward()
            grads.append([p.grad.clone() for p in value_net.parameters()])
            grads[-1].append(loss.detach())
        for a, b in zip(*grads):
            assert torch.equal(a, b)
