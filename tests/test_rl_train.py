"""navfusion-train: a two-iteration run, checkpoints (kill and resume, corrupt files), the
collector backends, seeding, the PPO loss on two heads, and the learned agent."""
from __future__ import annotations

import csv
import os
from pathlib import Path
import subprocess
import sys
import time
import warnings

import numpy as np
import pytest
import torch

warnings.filterwarnings("ignore", category=DeprecationWarning)
from hydra import compose, initialize_config_dir  # noqa: E402

from navfusion._conf import conf_dir  # noqa: E402
from navfusion.rl.checkpoint import export_policy, load_checkpoint, main as export_main, save_checkpoint  # noqa: E402
from navfusion.rl.env import HEADS, make_env, run_episodes  # noqa: E402
from navfusion.rl.learned import make_learned_agent  # noqa: E402
from navfusion.rl.networks import ModelConfig, make_heads, make_policy, value_layer  # noqa: E402
from navfusion.rl.train import drop_hidden, make_collector, make_losses, train  # noqa: E402

TINY = ["collector=direct", "env.num_worlds=2", "env.map_size=60", "env.world.width=64", "env.world.height=48",
        "env.world.category_set=gibson6", "env.world.max_steps=40", "env.world.episodes_per_house=3",
        "env.agent.decision_interval=5", "env.agent.observation_points=128", "env.agent.points_per_frame=128",
        "collector.decisions_per_batch=8", "ppo.minibatch_size=4", "ppo.epochs=2",
        "model.hidden=32", "model.feature=32", "eval.episodes=1", "logger=csv"]


def compose_cfg(*overrides):
    with initialize_config_dir(config_dir=str(conf_dir("train.yaml")), version_base=None):
        return compose("train", overrides=[*TINY, *overrides])


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    out = tmp_path_factory.mktemp("train")
    summary = train(compose_cfg("collector.total_frames=80", f"output_dir={out}"))
    return out, summary


def test_two_iterations_write_checkpoint_metrics_and_summary(trained, capsys):
    out, s = trained
    assert s["iterations"] == 2 and s["frames"] >= 80 and s["decisions"] == 16
    rows = list(csv.DictReader(open(out / "metrics.csv")))
    assert [int(r["iteration"]) for r in rows] == [1, 2, 2]  # two iterations, then the final evaluation
    assert rows[-1]["eval_spl"] != "" and 0.0 <= float(rows[-1]["eval_spl"]) <= 1.0
    assert float(rows[0]["entropy_explore"]) == pytest.approx(torch.log(torch.tensor(4.0)).item(), abs=0.05)
    # the update's parts: 8 decisions / minibatch 4 x 2 epochs = 4 PPO steps; the parts add up
    assert int(rows[0]["ppo_steps"]) == 4
    parts = sum(float(rows[0][k]) for k in ("to_device_s", "gae_s", "ppo_s", "sync_s"))
    assert 0 < parts == pytest.approx(float(rows[0]["update_s"]), rel=1e-6, abs=1e-6)
    assert (out / "logs" / "ppo" / "scalars" / "frames_per_s.csv").is_file()
    state = load_checkpoint(out / "checkpoint.pt")
    assert state["iteration"] == 2 and state["frames"] == s["frames"]
    assert state["config"]["env"]["world"]["category_set"] == "gibson6"


def test_training_changes_the_weights_and_learned_agent_replays_the_env(trained):
    out, _ = trained
    state = load_checkpoint(out / "checkpoint.pt")
    torch.manual_seed(0)  # the initial weights of the run (seed 0)
    fresh = make_heads(6, 4, 10, ModelConfig(32, 32))
    assert all(v.shape == fresh.state_dict()[k].shape for k, v in state["model"].items())
    assert any(not torch.equal(v, fresh.state_dict()[k]) for k, v in state["model"].items())
    # The learned agent outside TorchRL plays the same greedy episode as the env does.
    from navfusion.sim.world import ObjectNavWorld

    agent = make_learned_agent(out / "checkpoint.pt", seed=0)
    world = ObjectNavWorld(agent.world_config)
    obs = world.reset(seed=0)
    agent.reset(obs, seed=0)
    done, n = False, 0
    while not done:
        obs, done, info = world.step(agent.act(obs))
        n += 1
    env = make_env({**state["config"]["env"], "num_worlds": 1, "seed": 0})
    ref = run_episodes(env, make_policy(agent.heads), 1)[0]
    assert n == ref["frames"]
    assert info["metrics"]["spl"] == pytest.approx(ref["spl"], abs=1e-6)
    assert info["metrics"]["dts"] == pytest.approx(ref["dts"], abs=1e-5)
    assert agent.timings["policy"] > 0


def test_corrupt_checkpoints_raise_clear_errors(trained, tmp_path):
    out, _ = trained
    good = (out / "checkpoint.pt").read_bytes()
    truncated = tmp_path / "truncated.pt"
    truncated.write_bytes(good[: len(good) // 2])
    rng = np.random.default_rng(0)
    garbage = []
    for i in range(50):  # random bytes once reached the legacy unpickler's IndexError
        g = tmp_path / f"garbage{i}.pt"
        g.write_bytes(rng.bytes(4096))
        garbage.append(g)
    flipped = bytearray(good)  # a valid zip whose stored records are damaged
    flipped[len(good) // 4: len(good) // 4 + 256] = rng.bytes(256)
    damaged = tmp_path / "damaged.pt"
    damaged.write_bytes(bytes(flipped))
    foreign = tmp_path / "foreign.pt"
    torch.save({"weights": torch.zeros(3)}, foreign)
    for path in garbage:
        with pytest.raises(ValueError, match="not a readable navfusion checkpoint"):
            load_checkpoint(path)
    for path in (truncated, damaged, garbage[0]):
        with pytest.raises(ValueError, match="not a readable navfusion checkpoint"):
            load_checkpoint(path)
        with pytest.raises(ValueError, match=str(path.name)):
            make_learned_agent(path)
    with pytest.raises(ValueError, match="format"):
        load_checkpoint(foreign)
    with pytest.raises(FileNotFoundError):
        load_checkpoint(tmp_path / "missing.pt")
    with pytest.raises(ValueError, match="not a readable"):
        train(compose_cfg(f"resume={truncated}", f"output_dir={tmp_path / 'r'}"))


def test_exported_policy_evaluates_like_the_checkpoint_and_cannot_resume(trained, tmp_path, capsys):
    out, _ = trained
    full = load_checkpoint(out / "checkpoint.pt")
    small = export_policy(out / "checkpoint.pt", tmp_path / "policy.pt")
    assert small.stat().st_size < 0.6 * (out / "checkpoint.pt").stat().st_size  # no Adam moments
    state = load_checkpoint(small, resumable=False)
    assert "optimizer" not in state and "rng" not in state
    assert state["config"] == full["config"] and state["frames"] == full["frames"]
    assert all(torch.equal(v, full["model"][k]) for k, v in state["model"].items())
    a, b = make_learned_agent(out / "checkpoint.pt"), make_learned_agent(small)
    assert all(torch.equal(v, b.heads.state_dict()[k]) for k, v in a.heads.state_dict().items())
    with pytest.raises(ValueError, match="policies only.*not resumed"):
        load_checkpoint(small)
    with pytest.raises(ValueError, match="not resumed"):
        train(compose_cfg(f"resume={small}", f"output_dir={tmp_path / 'r'}"))
    assert not (tmp_path / "r" / "checkpoint.pt").exists()
    export_main([str(small), str(tmp_path / "again.pt")])  # the shell form; an exported file re-exports
    assert "wrote" in capsys.readouterr().out
    assert load_checkpoint(tmp_path / "again.pt", resumable=False)["iteration"] == full["iteration"]
    with pytest.raises(FileNotFoundError):
        export_policy(tmp_path / "missing.pt", tmp_path / "x.pt")


def test_resume_needs_the_same_config(trained, tmp_path):
    out, _ = trained
    with pytest.raises(ValueError, match=r"other \['ppo'\]"):
        train(compose_cfg("ppo.lr=1e-3", f"resume={out / 'checkpoint.pt'}", f"output_dir={tmp_path}"))


def test_kill_then_resume_continues_from_the_saved_step(tmp_path):
    run_dir = tmp_path / "killed"
    ckpt = run_dir / "checkpoint.pt"
    args = [*TINY, "collector.total_frames=100000", "checkpoint.every=1", f"output_dir={run_dir}",
            f"hydra.run.dir={tmp_path / 'hydra'}"]
    proc = subprocess.Popen([sys.executable, "-m", "navfusion.rl.train", *args], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, env={**os.environ, "OPENBLAS_NUM_THREADS": "1"})
    try:
        deadline = time.time() + 120
        while not ckpt.exists():
            assert proc.poll() is None, proc.stderr.read().decode()[-2000:]
            assert time.time() < deadline, "no checkpoint within 120 s"
            time.sleep(0.2)
        time.sleep(0.5)
    finally:
        proc.kill()  # SIGKILL: no clean shutdown
        proc.wait()
    saved = load_checkpoint(ckpt)
    assert saved["iteration"] >= 1
    resumed_dir = tmp_path / "resumed"
    s = train(compose_cfg(f"collector.total_frames={saved['frames'] + 60}", "checkpoint.every=1",
                          f"resume={ckpt}", f"output_dir={resumed_dir}", "eval.episodes=0"))
    rows = list(csv.DictReader(open(resumed_dir / "metrics.csv")))
    assert int(rows[0]["iteration"]) == saved["iteration"] + 1
    assert int(rows[0]["frames"]) > saved["frames"]
    assert s["iterations"] > saved["iteration"] and s["frames"] >= saved["frames"] + 60
    final = load_checkpoint(resumed_dir / "checkpoint.pt")
    assert final["iteration"] == s["iterations"] and final["episodes"] >= saved["episodes"]


ENV_CFG = {"world": {"split": "train", "category_set": "gibson6", "width": 64, "height": 48,
                     "episodes_per_house": 3, "max_steps": 40},
           "agent": {"decision_interval": 5, "observation_points": 128, "points_per_frame": 128},
           "num_worlds": 1, "map_size": 60, "seed": 0}


def first_batch(backend: str = "direct", seed: int = 0, **collector):
    torch.manual_seed(seed)
    heads = make_heads(6, 4, 10, ModelConfig(32, 32))
    cfg = {"backend": backend, "num_collectors": 1, "decisions_per_batch": 4, "policy_device": "cpu", **collector}
    col = make_collector(cfg, {**ENV_CFG, "seed": seed}, make_policy(heads))
    try:
        return next(iter(col))
    finally:
        col.shutdown()


def test_same_seed_gives_the_same_first_batch():
    a, b, c = first_batch(seed=3), first_batch(seed=3), first_batch(seed=4)
    assert a.batch_size == (1, 4)
    for key in ("points", "map", ("explore", "action"), ("identify", "action"), ("next", "explore", "reward")):
        assert torch.equal(a[key], b[key]), key
    assert not torch.equal(a["points"], c["points"])


def test_shared_trunk_losses_equal_the_full_critic_losses():
    # make_losses runs each head's trunk once per minibatch (the critic reads the actor's
    # hidden): the same loss terms and gradients as the full critic running the trunk again.
    torch.manual_seed(0)
    heads = make_heads(6, 4, 10, ModelConfig(32, 32))
    col = make_collector({"backend": "direct", "num_collectors": 1, "decisions_per_batch": 8,
                          "policy_device": "cpu"}, ENV_CFG, make_policy(heads))
    try:
        data = next(iter(col))
    finally:
        col.shutdown()
    ppo = compose_cfg().ppo
    grads = {}
    for shared in (True, False):
        advantages, losses = make_losses(heads, ppo, "cpu", shared_trunk=shared)
        batch = data.clone()
        with torch.no_grad():
            for h in HEADS:
                advantages[h](batch)
        batch = drop_hidden(batch).reshape(-1)
        heads.zero_grad()
        total, terms = 0.0, {}
        for h in HEADS:
            out = losses[h](batch)
            terms[h] = {k: out[k].detach().clone() for k in ("loss_objective", "loss_critic", "loss_entropy")}
            total = total + out["loss_objective"] + out["loss_critic"] + out["loss_entropy"]
        total.backward()
        grads[shared] = ({n: p.grad.clone() for n, p in heads.named_parameters()}, terms)
    (g1, t1), (g0, t0) = grads[True], grads[False]
    for h in HEADS:
        for k in t1[h]:
            torch.testing.assert_close(t1[h][k], t0[h][k], rtol=1e-5, atol=1e-6)
    assert g1.keys() == g0.keys()
    for n in g1:
        torch.testing.assert_close(g1[n], g0[n], rtol=1e-4, atol=1e-6, msg=n)
    assert any(g.abs().sum() > 0 for n, g in g1.items() if ".points." in n)  # the value loss reaches the trunks
    # Without the actor's fresh hidden the value layer cannot run: no stale feature is read.
    with pytest.raises(KeyError):
        value_layer(heads, "explore")(drop_hidden(data).reshape(-1)[:2])


def test_process_backend_sync_and_async_batch_layouts():
    """sync=true: every worker's share stacked (workers, worlds, T); sync=false: each batch is
    one worker's T decisions (worlds, T), collected while the trainer updates. Time stays the
    last dimension either way, which is what GAE needs."""
    sync = first_batch("process", num_collectors=2, decisions_per_batch=4, sync=True)
    # An asynchronous batch is one worker's: it need not split over the workers.
    free = first_batch("process", num_collectors=2, decisions_per_batch=3, sync=False)
    assert sync.batch_size == (2, 1, 2) and free.batch_size == (1, 3)
    for data in (sync, free):
        assert (data["next", "low_level_steps"] >= 1).all()


def test_ray_backend_collects_one_batch_locally():
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        data = first_batch("ray", num_collectors=2, decisions_per_batch=4,
                           ray={"actor_cpus": 1, "actor_memory_gb": 0.5})
    finally:
        ray.shutdown()
    assert data.numel() == 4
    assert (data["next", "low_level_steps"] >= 1).all()
    assert data["explore", "action_log_prob"].shape == data["explore", "action"].shape


def test_ppo_loss_per_head_matches_the_clipped_objective():
    """ClipPPOLoss on nested keys: shapes line up ((B,) log-probs vs (B, 1) advantages) and the
    objective is the clipped surrogate of that head alone."""
    from torchrl.objectives import ClipPPOLoss

    torch.manual_seed(0)
    env = make_env(ENV_CFG)
    heads = make_heads(6, 4, 10, ModelConfig(16, 16))
    with torch.no_grad():
        td = make_policy(heads)(env.reset().expand(6).clone())
    adv = torch.randn(6, 1)
    td.set(("explore", "advantage"), adv)
    td.set(("explore", "action_log_prob"), td["explore", "action_log_prob"] - 0.3 * torch.randn(6))
    loss = ClipPPOLoss(heads["explore"]["actor"], heads["explore"]["critic"], clip_epsilon=0.2,
                       entropy_coeff=0.0, critic_coeff=0.0, normalize_advantage=False)
    loss.set_keys(action=("explore", "action"), sample_log_prob=("explore", "action_log_prob"),
                  value=("explore", "state_value"), advantage=("explore", "advantage"))
    out = loss(td.clone())
    with torch.no_grad():
        new_lp = heads["explore"]["actor"].get_dist(td.clone()).log_prob(td["explore", "action"])
    ratio = (new_lp - td["explore", "action_log_prob"]).exp().unsqueeze(-1)
    ref = -torch.min(ratio * adv, ratio.clamp(0.8, 1.2) * adv).mean()
    assert float(out["loss_objective"].detach()) == pytest.approx(float(ref), rel=1e-5)
    env.close()


def test_bad_collector_configs_raise():
    heads = make_heads(6, 4, 10, ModelConfig(16, 16))
    with pytest.raises(ValueError, match="multiple of"):
        make_collector({"backend": "direct", "decisions_per_batch": 3, "policy_device": "cpu"},
                       {**ENV_CFG, "num_worlds": 2}, make_policy(heads))
    with pytest.raises(ValueError, match="num_collectors x env.num_worlds = 2 x 1"):  # a sync batch splits
        make_collector({"backend": "process", "num_collectors": 2, "sync": True, "decisions_per_batch": 3,
                        "policy_device": "cpu"}, ENV_CFG, make_policy(heads))
    with pytest.raises(ValueError, match="sync=false"):
        make_collector({"backend": "process", "num_collectors": 2, "sync": False, "decisions_per_batch": 3,
                        "policy_device": "cpu"}, {**ENV_CFG, "num_worlds": 2}, make_policy(heads))
    with pytest.raises(ValueError, match="backend"):
        make_collector({"backend": "mpi", "decisions_per_batch": 4, "policy_device": "cpu"}, ENV_CFG,
                       make_policy(heads))


def test_checkpoint_round_trip(tmp_path):
    heads = make_heads(6, 4, 10, ModelConfig(16, 16))
    opt = torch.optim.Adam(heads.parameters(), lr=1e-3)
    path = save_checkpoint(tmp_path / "c.pt", model=heads, optimizer=opt, config={"a": 1}, iteration=3,
                           frames=100, decisions=10, episodes=2, metrics={"spl": 0.5})
    state = load_checkpoint(path)
    assert (state["iteration"], state["frames"], state["metrics"]["spl"]) == (3, 100, 0.5)
    assert not Path(str(path) + ".tmp").exists()
    with pytest.raises(TypeError, match="plain dict"):
        save_checkpoint(tmp_path / "d.pt", model=heads, optimizer=opt, config=[1], iteration=0, frames=0,
                        decisions=0, episodes=0)


def test_learned_agent_follows_the_world_camera_not_its_categories(trained):
    from navfusion.sim.world import WorldConfig

    out, _ = trained
    agent = make_learned_agent(out / "checkpoint.pt", world_config=WorldConfig(category_set="gibson6", width=80,
                                                                               height=60))
    assert (agent.config.width, agent.config.height) == (80, 60)
    assert agent.config.observation_points == 128 and agent.map_size == 60  # as trained
    with pytest.raises(ValueError, match="category set"):
        make_learned_agent(out / "checkpoint.pt", world_config=WorldConfig(category_set="mp3d21"))
    with pytest.raises(TypeError, match="WorldConfig"):
        make_learned_agent(out / "checkpoint.pt", world_config={"category_set": "gibson6"})


def test_metrics_of_a_resumed_run_keep_the_files_columns(tmp_path):
    from navfusion.rl.train import _log

    path = tmp_path / "metrics.csv"
    path.write_text("iteration,frames,lr\n1,10,0.1\n")  # an older version's columns
    _log(None, path, {"iteration": 2, "frames": 20, "lr": 0.05, "ppo_s": 1.0}, 20)
    assert path.read_text().splitlines() == ["iteration,frames,lr", "1,10,0.1", "2,20,0.05"]
    fresh = tmp_path / "new.csv"
    _log(None, fresh, {"iteration": 1, "frames": 5, "ppo_s": 1.0}, 5)
    header, row = list(csv.reader(open(fresh)))
    assert "ppo_s" in header and row[header.index("ppo_s")] == "1.0"
