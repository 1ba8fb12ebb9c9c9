"""The training pipeline in-process: config errors, epsilon schedule, done expansion,
determinism, NaN handling, checkpoint atomicity, and acting-time == loss-time Q-values."""

from __future__ import annotations

import csv

import pytest
import torch
from omegaconf import OmegaConf
from tensordict import TensorDict

from ergn_rl.modules import AgentLSTM
from ergn_rl.training import builders as B
from ergn_rl.training.agent_done import AgentDone
from ergn_rl.training.checkpoint import load_checkpoint, save_checkpoint
from ergn_rl.training.config import validate_config
from ergn_rl.training.loop import NonFiniteLossError, train
from tests.conftest import compose


@pytest.mark.parametrize("override, field", [
    ("train.gamma=1.5", "train.gamma"), ("train.lr=0", "train.lr"),
    ("train.batch_size=0", "train.batch_size"), ("train.eps_end=0.95", "train.eps_end"),
    ("train.loss=huber", "train.loss"), ("train.target_update=never", "train.target_update"),
    ("algo.heads=3", "algo.heads"), ("algo.lstm_position=middle", "algo.lstm_position"),
    ("env.batch=0", "env.batch"), ("device=tpu", "device"), ("seed=-1", "seed"),
    ("collector.workers=0", "collector.workers"), ("logger.backend=mlflow", "logger.backend"),
    ("train.lr_end=0", "train.lr_end"), ("train.rescuer_bonus_end=-1", "train.rescuer_bonus_end"),
    ("train.stranded_bonus=-5", "train.stranded_bonus"),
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
    cfg = compose(["train.sampler=prioritized"])
    if available:
        validate_config(cfg)
    else:
        with pytest.raises(ValueError, match="train.sampler"):
            validate_config(cfg)


def test_epsilon_is_one_while_filling_then_linear_to_the_floor():
    t = compose(["train.init_random_frames=100", "train.eps_frames=1000", "train.eps_init=0.9",
                 "train.eps_end=0.1"]).train
    assert B.epsilon_at(0, t) == 1.0 and B.epsilon_at(99, t) == 1.0
    assert B.epsilon_at(100, t) == pytest.approx(0.9)
    assert B.epsilon_at(600, t) == pytest.approx(0.5)
    assert B.epsilon_at(1100, t) == pytest.approx(0.1) == B.epsilon_at(10**9, t)


def test_anneal_holds_while_filling_then_runs_linearly_to_the_end_at_total_frames():
    t = compose(["train.init_random_frames=100", "train.total_frames=1100"]).train
    assert B.anneal_at(0, 30.0, 10.0, t) == 30.0 == B.anneal_at(100, 30.0, 10.0, t)
    assert B.anneal_at(600, 30.0, 10.0, t) == pytest.approx(20.0)
    assert B.anneal_at(1100, 30.0, 10.0, t) == pytest.approx(10.0) == B.anneal_at(10**9, 30.0,
                                                                                10.0, t)
    assert B.anneal_at(600, 30.0, None, t) == 30.0  # null end: constant


def test_the_loop_anneals_the_optimizer_lr_and_the_rescuer_bonus(tiny, tmp_path):
    run = tmp_path / "run"
    train(compose([*tiny, "algo=dqn", "eval.episodes=0", "logger=none", "train.lr=1e-3",
                   "train.lr_end=1e-4", "train.rescuer_bonus=30", "train.rescuer_bonus_end=0"]),
          run)
    with open(run / "metrics.csv") as fh:
        rows = list(csv.DictReader(fh))
    lr = [float(r["lr"]) for r in rows]
    bonus = [float(r["rescuer_bonus"]) for r in rows]
    assert lr[0] == pytest.approx(1e-3) and lr[-1] == pytest.approx(1e-4)
    assert bonus[0] == pytest.approx(30.0) and bonus[-1] == pytest.approx(0.0)
    assert all(a > b for a, b in zip(lr[1:], lr[2:]))  # strictly falling once learning starts
    # the optimizer itself ran at the scheduled rate (checkpointed with its state)
    groups = load_checkpoint(run)["optimizer"]["param_groups"]
    assert groups[0]["lr"] == pytest.approx(1e-4)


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


def test_agent_done_expands_flags_and_scales_reward():
    td = TensorDict({"next": {"done": torch.tensor([[True], [False]]),
                              "terminated": torch.tensor([[False], [False]]),
                              "agents": TensorDict({"reward": torch.full((2, 3, 1), 2.0)},
                                                   [2, 3])}}, [2])
    out = AgentDone(0.5)(td)
    assert out["next", "agents", "done"].shape == (2, 3, 1)
    assert out["next", "agents", "done"][0].all() and not out["next", "agents", "done"][1].any()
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
        train(compose([*tiny, "algo=dqn", f"resume={run}", "train.total_frames=4000",
                       "train.reward_scale=1e38"]), tmp_path / "other",
              overrides=["train.total_frames=4000", "train.reward_scale=1e38"])
    assert load_checkpoint(run)["counters"] == before


def test_checkpoint_write_is_atomic(tmp_path, monkeypatch):
    path = tmp_path / "ckpt.pt"
    save_checkpoint(path, {"counters": {"frames": 1}})

    def broken_save(obj, fh):
        fh.write(b"partial")
        raise OSError("disk full")

    monkeypatch.setattr(torch, "save", broken_save)
    with pytest.raises(OSError):
        save_checkpoint(path, {"counters": {"frames": 2}})
    monkeypatch.undo()
    assert torch.load(path, weights_only=True)["counters"]["frames"] == 1


def test_lstm_loss_time_q_equals_acting_time_q(tiny):
    """Transitions replayed from the buffer give the Q-values the policy acted with (the
    stored hidden state is used, in step mode, even though DQNLoss runs in recurrent mode)."""
    cfg = compose([*tiny, "algo=ergn_lstm"])
    torch.manual_seed(0)
    scenario = B.env_kwargs(cfg.env)
    probe = B.make_env(scenario, 1)
    value_net = B.make_value_net_from_cfg(cfg.algo, probe.base_env.obs_dim, "cpu")
    primers = tuple(B.value_net_primers(value_net, probe.base_env.n_agents))
    env = B.make_env(scenario, 4, "cpu", 0, primers)
    actor = B.make_qvalue_actor(value_net, env.full_action_spec_unbatched)
    with torch.no_grad():
        rollout = env.rollout(20, actor)  # [4, 20]
    batch = AgentDone(1.0)(rollout)
    loss_module, _ = B.make_loss(actor, cfg.train)
    flat = batch.select(*B.transition_keys(value_net)).reshape(-1)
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


def _collect_for_sequences(cfg, max_steps=None):
    """A sequence-mode ERGN-LSTM, its actor, and one collector batch [4 worlds, 25 steps]
    replayed into the configured slice buffer: ``(value_net, actor, batch, buffer)``."""
    torch.manual_seed(0)
    scenario = B.env_kwargs(cfg.env)
    if max_steps:
        scenario["max_steps"] = max_steps
    probe = B.make_env(scenario, 1)
    value_net = B.make_value_net_from_cfg(cfg.algo, probe.base_env.obs_dim, "cpu")
    B.use_sequence_training(value_net)
    primers = tuple(B.value_net_primers(value_net, probe.base_env.n_agents))
    env = B.make_env(scenario, 4, "cpu", 0, primers)
    actor = B.make_qvalue_actor(value_net, env.full_action_spec_unbatched)
    collector = B.Collector(env, actor, frames_per_batch=4 * 25, total_frames=4 * 25,
                            postproc=AgentDone(1.0), auto_register_policy_transforms=False)
    batch = next(iter(collector))
    collector.shutdown()
    buffer = B.make_replay_buffer(cfg.train, seq_len=int(cfg.train.seq_len),
                                  burn_in=int(cfg.train.burn_in))
    buffer.extend(batch.select(*B.transition_keys(value_net, sequences=True)).reshape(-1))
    return value_net, actor, batch, buffer


def test_lstm_sequence_training_replays_slices_with_acting_time_q(tiny):
    """With ``train.seq_len``, the buffer hands out runs of consecutive steps of one episode and
    the LSTM unrolls along them from the stored state at each run's start: with unchanged
    weights that reproduces, at every step of every run, the Q-values the policy acted with."""
    seq_len = 4
    cfg = compose([*tiny, "algo=ergn_lstm", f"train.seq_len={seq_len}"])
    value_net, actor, batch, buffer = _collect_for_sequences(cfg, max_steps=10)  # ends inside
    assert B.sequence_len(cfg.train, value_net) == seq_len
    sample = buffer.sample().reshape(-1, seq_len)
    assert sample.shape == (cfg.train.batch_size // seq_len, seq_len)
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
    loss_module, _ = B.make_loss(actor, cfg.train)
    loss = loss_module(sample)["loss"]
    assert torch.isfinite(loss)
    loss.backward()
    lstm = next(m for m in value_net.modules() if isinstance(m, AgentLSTM))
    assert lstm.lstm.weight_hh_l0.grad.abs().sum() > 0  # gradients flow through time


def test_burn_in_refreshes_the_stored_state_with_the_current_weights(tiny):
    seq_len, burn_in = 4, 3
    cfg = compose([*tiny, "algo=ergn_lstm", f"train.seq_len={seq_len}",
                   f"train.burn_in={burn_in}"])
    value_net, actor, batch, buffer = _collect_for_sequences(cfg)
    sample = buffer.sample().reshape(-1, burn_in + seq_len)
    assert sample.shape == (cfg.train.batch_size // seq_len, burn_in + seq_len)
    key = ("agents", "recurrent_state_h")
    # same weights as when acting: the refreshed states are the stored ones
    same = B.refresh_recurrent_state(value_net, sample, burn_in)
    assert same.shape == (sample.shape[0], seq_len)
    torch.testing.assert_close(same.get(key), sample[:, burn_in:].get(key))
    torch.testing.assert_close(same.get(("next", *key)), sample[:, burn_in:].get(("next", *key)))
    # new weights: the first state is recomputed, the later stored ones are left (never read)
    with torch.no_grad():
        for p in value_net.parameters():
            p.add_(0.1 * torch.randn_like(p))
    fresh = B.refresh_recurrent_state(value_net, sample, burn_in)
    assert not torch.allclose(fresh.get(key)[:, 0], sample.get(key)[:, burn_in])
    torch.testing.assert_close(fresh.get(key)[:, 1:], sample.get(key)[:, burn_in + 1:])
    loss_module, _ = B.make_loss(actor, cfg.train)
    assert torch.isfinite(loss_module(fresh)["loss"])


def test_sequence_training_runs_end_to_end(tiny, tmp_path):
    summary = train(compose([*tiny, "algo=ergn_lstm", "train.seq_len=4", "train.burn_in=2",
                             "train.n_step=1",
                             "eval.episodes=2", "logger=none"]), tmp_path)
    assert summary["updates"] > 0 and summary["eval"]["episodes"] == 2
    rows = _metrics(tmp_path)
    assert all(r["loss"] not in ("", "nan") for r in rows[1:])


@pytest.mark.parametrize("override,message", [
    (["train.seq_len=5"], "divisor of train.batch_size"),
    (["train.seq_len=64", "train.batch_size=128"], r"in \[1, 50\].*steps per world"),
    (["train.seq_len=0"], "integer >= 1"),
])
def test_bad_seq_len_is_refused(tiny, override, message):
    from ergn_rl.training.config import validate_config

    with pytest.raises(ValueError, match=message):
        validate_config(compose([*tiny, "algo=ergn_lstm", *override]))


def test_seq_len_is_ignored_by_variants_without_memory(tiny):
    cfg = compose([*tiny, "algo=ergn", "train.seq_len=4"])
    net = B.make_value_net_from_cfg(cfg.algo, 30, "cpu")
    assert B.sequence_len(cfg.train, net) == 1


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


def test_team_reward_and_rescue_bonus_by_hand():
    td = TensorDict({"repaired": torch.tensor([[1], [2]]),
                     "next": {"done": torch.zeros(2, 1, dtype=torch.bool),
                              "terminated": torch.zeros(2, 1, dtype=torch.bool),
                              "repaired": torch.tensor([[3], [2]]),
                              "agents": TensorDict({"reward": torch.tensor(
                                  [[[4.0], [0.0]], [[2.0], [2.0]]])}, [2, 2])}}, [2])
    out = AgentDone(0.1, team=0.5, rescue_bonus=10.0)(td)["next", "agents", "train_reward"]
    # world 0: mixed (3, 1) + 2 repairs x 10; world 1: mixed (2, 2), no repair
    torch.testing.assert_close(out, torch.tensor([[[2.3], [2.1]], [[0.2], [0.2]]]))


def test_global_weight_removes_the_global_term_by_hand():
    # 4 x 4 map, 10 cells explored after the step, global_scale 2: global term (10 - 16) / 2 = -3
    td = TensorDict({"repaired": torch.tensor([[0]]),
                     "next": {"done": torch.zeros(1, 1, dtype=torch.bool),
                              "terminated": torch.zeros(1, 1, dtype=torch.bool),
                              "repaired": torch.tensor([[0]]), "coverage": torch.tensor([[10]]),
                              "agents": TensorDict({"reward": torch.tensor(
                                  [[[7.0], [-3.0]]])}, [1, 2])}}, [1])
    full = AgentDone(1.0, cells=16, global_scale=2.0)(td.clone())["next", "agents", "train_reward"]
    torch.testing.assert_close(full, torch.tensor([[[7.0], [-3.0]]]))  # paper's reward
    none = AgentDone(1.0, global_weight=0.0, cells=16, global_scale=2.0)(td.clone())
    torch.testing.assert_close(none["next", "agents", "train_reward"],
                               torch.tensor([[[10.0], [0.0]]]))  # new cells only
    half = AgentDone(0.5, global_weight=0.5, cells=16, global_scale=2.0)(td.clone())
    torch.testing.assert_close(half["next", "agents", "train_reward"],
                               torch.tensor([[[4.25], [-0.75]]]))
    assert torch.equal(half["next", "agents", "reward"], td["next", "agents", "reward"])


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


def test_partner_bonus_pays_healthy_uavs_with_a_healthy_partner_in_rescue_range():
    # UAV 0 and 1 side by side (rescue range 1), 2 diagonal to 1 (distance sqrt 2: out of range),
    # 3 on 0's cell but faulty: only 0 and 1 are paired; a faulty partner never counts
    pos = torch.tensor([[[0, 0], [1, 0], [2, 1], [0, 0]]])
    status = torch.tensor([[True, True, True, False]])
    td = TensorDict({"repaired": torch.tensor([[0]]),
                     "next": {"done": torch.zeros(1, 1, dtype=torch.bool),
                              "terminated": torch.zeros(1, 1, dtype=torch.bool),
                              "repaired": torch.tensor([[0]]),
                              "agents": TensorDict({"reward": torch.zeros(1, 4, 1),
                                                    "position": pos, "status": status},
                                                   [1, 4])}}, [1])
    out = AgentDone(1.0, partner_bonus=3.0, rescue_d2=1)(td.clone())["next", "agents",
                                                                       "train_reward"]
    torch.testing.assert_close(out, torch.tensor([[[3.0], [3.0], [0.0], [0.0]]]))
    wide = AgentDone(1.0, partner_bonus=3.0, rescue_d2=2)(td.clone())["next", "agents",
                                                                        "train_reward"]
    torch.testing.assert_close(wide, torch.tensor([[[3.0], [3.0], [3.0], [0.0]]]))


def test_rescue_credit_goes_to_the_rescuer_and_the_penalty_to_a_uav_stranded_alone():
    # before the step: 0 healthy (energy 5), 1 faulty, 2 about to run dry (energy 1) far away,
    # 3 about to run dry next to 0. After: 0 repaired 1 and 3 (both within range), 2 stranded
    before = TensorDict({"energy": torch.tensor([[5, 0, 1, 1]]),
                         "status": torch.tensor([[True, False, True, True]])}, [1, 4])
    after = TensorDict({"reward": torch.zeros(1, 4, 1),
                        "position": torch.tensor([[[3, 3], [3, 4], [9, 9], [2, 3]]]),
                        "status": torch.tensor([[True, True, False, True]]),
                        "energy": torch.tensor([[4, 20, 0, 20]])}, [1, 4])
    td = TensorDict({"repaired": torch.tensor([[0]]), "agents": before,
                     "next": {"done": torch.zeros(1, 1, dtype=torch.bool),
                              "terminated": torch.zeros(1, 1, dtype=torch.bool),
                              "repaired": torch.tensor([[2]]), "agents": after}}, [1])
    done = AgentDone(1.0, rescuer_bonus=10.0, strand_penalty=7.0, rescue_d2=1, energy_cost=1,
                     stranded_bonus=5.0)
    rescues, revives, stranded = done.rescue_credit(td)
    assert rescues.tolist() == [[2, 0, 0, 0]] and stranded.tolist() == [[False, False, True, False]]
    assert revives.tolist() == [[1, 0, 0, 0]]  # 1 was faulty before the step; 3 ran dry in it
    out = done(td)["next", "agents", "train_reward"]
    torch.testing.assert_close(out, torch.tensor([[[25.0], [0.0], [-7.0], [0.0]]]))


def test_the_reward_terms_reach_the_postproc_from_the_config():
    cfg = compose(["train.stranded_bonus=7", "train.strand_penalty=2"])
    done = B.make_postproc(cfg.train, cfg.env)
    assert (done.stranded_bonus, done.strand_penalty, done.rescuer_bonus) == (7.0, 2.0, 30.0)
    del cfg.train.stranded_bonus  # a run saved before the field existed
    assert B.make_postproc(cfg.train, cfg.env).stranded_bonus == 0.0
