"""Tests of navfusion-eval (navfusion.evaluation): the command end to end through Hydra, worker
count independence, exact repetition from the written episode list, config errors, the house
chunking, multirun sweeps and the report files."""
from __future__ import annotations

import json
import math

import pytest
from hydra import compose, initialize_config_dir

from navfusion._conf import conf_dir
from navfusion.evaluation import report
from navfusion.evaluation.rollout import build_agent, world_config
from navfusion.evaluation.run import chunks_by_house, evaluate, main, plain_config
from navfusion.sim.episodes import load_episodes

# Tiny episodes: 64 x 48 camera, 25 steps, a 12 m map (the 48 m default allocates 85 MB per agent).
SMALL = ["sim.width=64", "sim.height=48", "sim.max_steps=25", "sim.episodes_per_house=2",
         "agent.config.full_size_m=12.0", "progress=false"]


def compose_eval(overrides) -> dict:
    with initialize_config_dir(config_dir=str(conf_dir()), version_base=None):
        return plain_config(compose("eval", overrides=list(overrides)))


def records(out) -> list[dict]:
    return report.read_episodes_jsonl(out / report.EPISODES_JSONL)


@pytest.fixture(scope="module")
def two_workers(tmp_path_factory):
    out = tmp_path_factory.mktemp("eval2")
    main(["episodes=2", "workers=2", f"out={out}", f"hydra.run.dir={out / 'hydra'}", *SMALL])
    return out


@pytest.fixture(scope="module")
def one_worker(tmp_path_factory):
    out = tmp_path_factory.mktemp("eval1")
    main(["episodes=2", "workers=1", f"out={out}", f"hydra.run.dir={out / 'hydra'}", *SMALL])
    return out


def test_configs_are_found():
    d = conf_dir()
    for name in ("eval.yaml", "video.yaml", "sim/mp3d.yaml", "agent/corners.yaml", "noise/redwood.yaml"):
        assert (d / name).is_file(), name


def test_eval_writes_the_expected_files(two_workers):
    for name in (report.EPISODES_JSONL, report.EPISODES_LIST, report.SUMMARY_JSON, report.SUMMARY_MD, "config.yaml"):
        assert (two_workers / name).is_file(), name
    recs = records(two_workers)
    assert [r["index"] for r in recs] == [0, 1]
    for r in recs:
        assert set(r["metrics"]) >= {"success", "spl", "soft_spl", "dts"}
        assert 1 <= r["steps"] <= 25 and r["wall_s"] > 0
        assert {"fusion", "map", "plan"} <= set(r["timings_s"])
        assert r["house"] == 100_000 and isinstance(r["category"], str)
    doc = report.load_summary(two_workers)
    assert doc["count"] == 2 and doc["agent"] == "corners"
    assert set(doc["groups"]) == {r["category"] for r in recs}
    for key in ("success", "spl", "soft_spl", "dts"):
        m = doc["metrics"][key]
        assert m["mean"] == pytest.approx(sum(r["metrics"][key] for r in recs) / 2)
        assert m["ci95"][0] <= m["mean"] <= m["ci95"][1]
    assert doc["config"]["workers"] == 2 and doc["timing"]["steps"] == sum(r["steps"] for r in recs)
    md = (two_workers / report.SUMMARY_MD).read_text()
    assert "| **all** | 2 |" in md and "SPL (%)" in md
    episodes = load_episodes(two_workers / report.EPISODES_LIST)
    assert [e.episode_id for e in episodes] == [r["episode_id"] for r in recs]


def test_worker_count_does_not_change_results(one_worker, two_workers):
    a, b = records(one_worker), records(two_workers)
    assert [r["metrics"] for r in a] == [r["metrics"] for r in b]
    assert [(r["episode_id"], r["steps"]) for r in a] == [(r["episode_id"], r["steps"]) for r in b]


def test_episodes_file_repeats_the_evaluation(one_worker, tmp_path):
    cfg = compose_eval(["episodes=null", f"episodes_file={one_worker / report.EPISODES_LIST}", "workers=1",
                        f"out={tmp_path}", *SMALL])
    evaluate(cfg)
    assert [r["metrics"] for r in records(tmp_path)] == [r["metrics"] for r in records(one_worker)]


def test_another_seed_plays_other_episodes(one_worker, tmp_path):
    evaluate(compose_eval(["episodes=1", "seed=1", "workers=1", f"out={tmp_path}", *SMALL]))
    theirs = records(one_worker)[0]
    mine = records(tmp_path)[0]
    assert (mine["category"], mine["geodesic_distance"]) != (theirs["category"], theirs["geodesic_distance"])


@pytest.mark.parametrize("overrides, error, match", [
    (["agent.name=teleport"], ValueError, "unknown agent"),
    (["agent=_base"], ValueError, "agent.name"),
    (["agent.name=policy+fixed3d"], ValueError, "agent=learned"),
    (["agent=learned"], ValueError, "checkpoint"),
    (["agent=learned", "checkpoint=/nonexistent/ckpt.pt"], ValueError, "not a file"),
    (["sim.renderer=optix"], ValueError, "renderer"),
    (["sim.predictor=rednet"], ValueError, "predictor"),
    (["noise.depth_noise=kinect"], ValueError, "depth_noise"),
    (["noise.pose_noise=true"], ValueError, "actuation_noise"),
    (["split=dev"], ValueError, "split"),
    (["episodes=0"], ValueError, "episodes"),
    (["episodes=-3"], ValueError, "episodes"),
    (["episodes=null"], ValueError, "episodes_file"),
    (["workers=0"], ValueError, "workers"),
    (["bootstrap=-1"], ValueError, "bootstrap"),
    (["agent.config.decision_interval=0"], ValueError, "decision_interval"),
    (["+agent.config.teleport=1"], ValueError, "agent.config"),
    (["+agent.config.width=640"], ValueError, "follow the world"),
    (["episodes_file=/nonexistent/episodes.json"], ValueError, "cannot read episode file"),
])
def test_bad_configs_raise(tmp_path, overrides, error, match):
    with pytest.raises(error, match=match):
        evaluate(compose_eval([f"out={tmp_path}", *SMALL, *overrides]))
    assert not (tmp_path / report.SUMMARY_JSON).exists()


def test_learned_agent_rejects_a_corrupt_checkpoint(tmp_path):
    ckpt = tmp_path / "policy.pt"
    ckpt.write_bytes(b"not a checkpoint")
    cfg = compose_eval(["agent=learned", f"checkpoint={ckpt}", f"out={tmp_path}", *SMALL])
    with pytest.raises(ValueError):
        build_agent(cfg["agent"], world_config(cfg), checkpoint=cfg["checkpoint"])
    cfg = compose_eval(["agent=learned", f"out={tmp_path}", *SMALL])
    with pytest.raises(ValueError, match="needs checkpoint"):
        build_agent(cfg["agent"], world_config(cfg), checkpoint=None)


def test_unknown_group_options_name_the_choices(tmp_path):
    from hydra.errors import MissingConfigException

    for bad in ("noise=foo", "agent=teleport", "sim=carla"):
        with pytest.raises(MissingConfigException, match="Available options"):
            compose_eval([bad, f"out={tmp_path}"])


def test_unset_out_outside_hydra_is_explained():
    with initialize_config_dir(config_dir=str(conf_dir()), version_base=None):
        cfg = compose("eval", overrides=SMALL)
    with pytest.raises(ValueError, match="out=PATH"):
        evaluate(cfg)


def test_command_exits_nonzero_on_bad_config(tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        main(["workers=0", f"out={tmp_path}", f"hydra.run.dir={tmp_path / 'h'}", *SMALL])
    assert e.value.code != 0
    assert "workers" in capsys.readouterr().err


@pytest.mark.parametrize("houses, workers", [
    ([0, 0, 0, 1, 1, 2], 1), ([5] * 40, 2), ([1, 2, 3, 4], 8), (list(range(3)) * 2, 2), ([7], 4)])
def test_chunks_follow_houses(houses, workers):
    chunks = chunks_by_house(houses, workers)
    assert [k for c in chunks for k in c] == list(range(len(houses)))
    size = math.ceil(len(houses) / (4 * workers))
    for c in chunks:
        assert len({houses[k] for k in c}) == 1 and 1 <= len(c) <= size
        assert c == list(range(c[0], c[0] + len(c)))
    # a new chunk only where the house changes or the previous one is full
    for a, b in zip(chunks, chunks[1:]):
        assert houses[a[-1]] != houses[b[0]] or len(a) == size


def test_multirun_sweep_and_table(tmp_path, capsys):
    sweep = tmp_path / "sweep"
    main(["-m", "noise=none,gaussian", "episodes=1", "workers=1", f"hydra.sweep.dir={sweep}", *SMALL])
    runs = report.find_runs(sweep)
    assert len(runs) == 2
    docs = [report.load_summary(r) for r in runs]
    assert sorted(d["config"]["noise"]["depth_noise"] for d in docs) == ["gaussian", "none"]
    table = report.sweep_table(runs)
    assert table.count("\n") == 3 and "noise=gaussian" in table and "noise=none" in table
    assert report.main([str(sweep)]) == 0
    assert "noise=gaussian" in capsys.readouterr().out


def test_one_episode_summary_is_strict_json(one_worker, tmp_path):
    recs = records(one_worker)[:1]
    report.write_summary(tmp_path, recs, {"agent": {"name": "corners"}}, wall_s=1.0)
    doc = json.loads((tmp_path / report.SUMMARY_JSON).read_text(), parse_constant=lambda c: pytest.fail(c))
    assert doc["metrics"]["spl"]["half_width"] is None  # one episode: no interval
    back = report.load_summary(tmp_path)
    assert math.isnan(back["metrics"]["spl"]["half_width"])
    assert "| **all** | 1 |" in report.summary_markdown(back)


def test_records_are_checked(tmp_path):
    with pytest.raises(ValueError, match="missing keys"):
        report.check_record({"index": 0})
    with pytest.raises(ValueError, match="metrics must hold"):
        report.check_record({"index": 0, "episode_id": "e", "house": 1, "category": "chair", "steps": 3,
                             "metrics": {"success": 1.0}})
    bad = tmp_path / "episodes.jsonl"
    bad.write_text('{"index": 0\n')
    with pytest.raises(ValueError, match="episodes.jsonl:1"):
        report.read_episodes_jsonl(bad)
    (tmp_path / "summary.json").write_text("[1, 2]")
    with pytest.raises(ValueError, match="not a navfusion-eval summary"):
        report.load_summary(tmp_path)
    with pytest.raises(ValueError, match="no episode records"):
        report.summarise([])
