"""Collector construction details that the training tests do not see."""
import multiprocessing.spawn as spawn
import sys

import pytest

pytest.importorskip("torchrl")

from navfusion.rl.collect import _main_module_hidden  # noqa: E402


def _main_entries():
    data = spawn.get_preparation_data("probe")
    return {k: data[k] for k in ("init_main_from_name", "init_main_from_path") if k in data}


def test_spawned_workers_do_not_import_the_main_module_while_hidden():
    main = sys.modules["__main__"]
    before = (main.__dict__.get("__spec__"), main.__dict__.get("__file__"))
    assert _main_entries(), "pytest's main module should be visible to spawn outside the context"
    with _main_module_hidden():
        assert _main_entries() == {}
    assert (main.__dict__.get("__spec__"), main.__dict__.get("__file__")) == before


def test_the_main_module_is_restored_after_an_error():
    main = sys.modules["__main__"]
    before = (main.__dict__.get("__spec__"), main.__dict__.get("__file__"))
    with pytest.raises(RuntimeError, match="boom"):
        with _main_module_hidden():
            raise RuntimeError("boom")
    assert (main.__dict__.get("__spec__"), main.__dict__.get("__file__")) == before


def test_traced_starts_print_and_restore_process_start(monkeypatch, capsys):
    import multiprocessing
    from multiprocessing import process

    from navfusion.rl.collect import _traced_process_starts

    original = process.BaseProcess.start
    monkeypatch.setenv("NAVFUSION_TRACE_STARTUP", "1")
    with _traced_process_starts():
        assert process.BaseProcess.start is not original
        p = multiprocessing.get_context("fork").Process(target=int)
        p.start()
        p.join()
    assert process.BaseProcess.start is original
    assert "started in" in capsys.readouterr().err
    monkeypatch.setenv("NAVFUSION_TRACE_STARTUP", "0")
    with _traced_process_starts():
        assert process.BaseProcess.start is original


# ---------------------------------------------------------------------- DevicePolicy
ENV_CFG = {"world": {"split": "val", "width": 64, "height": 48, "category_set": "gibson6", "predictor": "noisy",
                     "episodes_per_house": 3, "max_steps": 40},
           "agent": {"decision_interval": 5, "observation_points": 128, "points_per_frame": 128},
           "num_worlds": 1, "map_size": 60, "seed": 0}


def _policy_and_obs():
    import torch

    from navfusion.rl.env import make_env
    from navfusion.rl.networks import ModelConfig, make_heads, make_policy

    torch.manual_seed(0)
    heads = make_heads(6, 4, 10, ModelConfig(32, 32))
    env = make_env({**ENV_CFG, "num_worlds": 2})
    td = env.reset()
    env.close()
    return heads, make_policy(heads), td


def test_device_policy_computes_what_the_policy_computes_and_follows_its_weights():
    import pickle

    import torch

    from navfusion.rl.device_policy import DevicePolicy

    heads, policy, td = _policy_and_obs()
    wrapped = DevicePolicy(policy, "cpu")
    assert [p.data_ptr() for p in wrapped.parameters()] == [p.data_ptr() for p in policy.parameters()]
    torch.manual_seed(1)
    want = policy(td.clone())
    torch.manual_seed(1)
    got = wrapped(td.clone())
    for key in want.keys(True, True):
        assert torch.equal(got[key], want[key]), key
    assert wrapped._mirror is not None and not any(p is q for p, q in zip(wrapped._mirror.parameters(),
                                                                          policy.parameters()))
    # New weights (in place, as the collector's sync writes them) reach the next call.
    with torch.no_grad():
        for p in heads.parameters():
            p.add_(0.5)
    torch.manual_seed(1)
    want = policy(td.clone())
    torch.manual_seed(1)
    got = wrapped(td.clone())
    assert torch.equal(got["explore", "logits"], want["explore", "logits"])
    # A pickled wrapper (what a worker receives) carries no copy; its state is the policy's.
    clone = pickle.loads(pickle.dumps(wrapped))
    assert clone._mirror is None
    assert set(clone.state_dict()) == {f"policy.{k}" for k in policy.state_dict()}


def test_a_process_worker_runs_a_device_policy():
    import torch
    from torchrl.collectors import Collector

    from navfusion.rl.collect import make_worker_env
    from navfusion.rl.device_policy import DevicePolicy
    from functools import partial

    heads, policy, _ = _policy_and_obs()
    col = Collector([partial(make_worker_env, ENV_CFG, 0, 1)], DevicePolicy(policy, "cpu"), backend="process",
                    frames_per_batch=4, total_frames=-1, policy_device="cpu", env_device="cpu",
                    storing_device="cpu", auto_register_policy_transforms=False, trust_policy=True)
    try:
        it = iter(col)
        first = next(it)
        with torch.no_grad():
            for p in heads.parameters():
                p.mul_(0.0)  # all-zero logits: both heads then sample uniformly, and log-probs say so
        col.update_policy_weights_()
        next(it)  # the worker may have begun this batch before the update
        third = next(it)
    finally:
        col.shutdown()
    assert first.batch_size == (1, 4) and first["explore", "action"].dtype == torch.int64
    assert torch.allclose(third["explore", "action_log_prob"], torch.full((1, 4), -torch.log(torch.tensor(4.0)).item()))


def test_an_opted_in_worker_writes_its_profile(monkeypatch, tmp_path):
    import pstats

    from navfusion.rl import profiling

    def work():
        return sum(range(1000))

    monkeypatch.setattr(profiling, "_active", {})
    monkeypatch.setenv("NAVFUSION_PROFILE_WORKERS", str(tmp_path))
    monkeypatch.setenv("NAVFUSION_PROFILE_IDS", "1")
    monkeypatch.setenv("NAVFUSION_PROFILE_EVERY", "0")
    profiling.start_worker_profile(0)  # not one of the ids
    assert profiling._active == {}
    with profiling.section():
        work()
    assert not (tmp_path / "worker1.prof").exists()
    profiling.start_worker_profile(1)
    work()  # outside a section: not recorded
    with profiling.section():
        work()
    stats = pstats.Stats(str(tmp_path / "worker1.prof"))
    (calls,) = [v for (_, _, name), v in stats.stats.items() if name == "work"]
    assert calls[1] == 1  # one complete call


def test_an_impossible_policy_device_is_refused_before_any_worker_starts(monkeypatch):
    import torch

    from navfusion.rl.collect import make_collector

    cfg = {"backend": "process", "num_collectors": 1, "decisions_per_batch": 4}
    with pytest.raises(ValueError, match="not a torch device"):
        make_collector({**cfg, "policy_device": "gpu0"}, ENV_CFG, None)
    with pytest.raises(ValueError, match="only 'cpu' and 'cuda"):
        make_collector({**cfg, "policy_device": "meta"}, ENV_CFG, None)
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    with pytest.raises(ValueError, match="CUDA is not available"):
        make_collector({**cfg, "policy_device": "cuda"}, ENV_CFG, None)
