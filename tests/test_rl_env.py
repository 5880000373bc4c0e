"""NavMacroEnv: specs, decision steps, rewards, partial resets, seeding; the policy networks."""
from __future__ import annotations

import warnings

import numpy as np
import pytest
import torch

warnings.filterwarnings("ignore", category=DeprecationWarning)
from tensordict import TensorDict  # noqa: E402
from torchrl.envs.utils import check_env_specs  # noqa: E402

from navfusion.rl.env import RewardConfig, downsample_map, make_env, reward_from_config  # noqa: E402
from navfusion.rl.networks import MapEncoder, ModelConfig, PointNet, make_heads, make_policy  # noqa: E402

MAX_STEPS, INTERVAL = 30, 5


def tiny_env_cfg(**over) -> dict:
    cfg = {"world": {"split": "train", "category_set": "gibson6", "width": 64, "height": 48,
                     "episodes_per_house": 3, "max_steps": MAX_STEPS},
           "agent": {"decision_interval": INTERVAL, "observation_points": 128, "points_per_frame": 128},
           "num_worlds": 2, "map_size": 60}
    cfg.update(over)
    return cfg


@pytest.fixture(scope="module")
def env():
    e = make_env(tiny_env_cfg())
    yield e
    e.close()


def actions(env, explore, identify) -> TensorDict:
    N = env.num_worlds
    return TensorDict({"explore": {"action": torch.full((N,), explore)},
                       "identify": {"action": torch.full((N,), identify)}}, batch_size=[N])


def test_check_env_specs(env):
    check_env_specs(env)
    M = env.num_categories
    assert env.observation_spec["points"].shape == (2, 128, 3 + M + 1)
    assert env.observation_spec["map"].shape == (2, 2 + M, 60, 60)
    assert env.action_spec["explore", "action"].space.n == 4
    assert env.action_spec["identify", "action"].space.n == 10


def test_episode_steps_flags_and_metrics(env):
    """Decision steps take <= INTERVAL low-level steps, an episode's steps sum to its length
    (<= max_steps); done = terminated xor truncated; metrics appear where done."""
    env.set_seed(3)
    td = env.reset()
    assert not td["done"].any() and (td["extra"][:, 4] == 0).all()
    steps = torch.zeros(2, dtype=torch.int64)
    ended = [False, False]
    for _ in range(MAX_STEPS // INTERVAL + 1):
        td, td_next = env.step_and_maybe_reset(td.update(actions(env, 0, 5)))
        nxt = td["next"]
        n = nxt["low_level_steps"].squeeze(-1)
        assert ((n >= 1) & (n <= INTERVAL)).all()
        done, term, trunc = (nxt[k].squeeze(-1) for k in ("done", "terminated", "truncated"))
        assert torch.equal(done, term | trunc) and not (term & trunc).any()
        for i in range(2):
            if ended[i]:
                continue
            steps[i] += n[i]
            if done[i]:
                ended[i] = True
                assert steps[i] <= MAX_STEPS
                assert trunc[i] == (steps[i] == MAX_STEPS and not term[i])
                assert 0.0 <= nxt["episode", "spl"][i] <= nxt["episode", "success"][i] + 1e-6
                assert nxt["episode", "dts"][i] >= 0
                assert float(td_next["extra"][i, 4]) == 0.0  # the next episode has begun
            else:
                assert float(nxt["extra"][i, 4]) == pytest.approx(float(steps[i]) / 500, abs=1e-6)
        if all(ended):
            break
        td = td_next
    assert all(ended), "every episode must end by max_steps"


def test_partial_reset_only_resets_masked_worlds(env):
    env.set_seed(0)
    td = env.reset()
    td = env.step(td.update(actions(env, 1, 2)))["next"]
    before = td.clone()
    # As in a collector: the reset input carries the current observations, which the worlds
    # that are not reset keep.
    out = env.reset(before.clone().set("_reset", torch.tensor([[True], [False]])))
    assert float(out["extra"][0, 4]) == 0.0  # world 0 starts a new episode (entry 1)
    assert float(before["extra"][0, 4]) > 0.0
    for key in ("points", "map", "extra", "target"):
        assert torch.equal(out[key][1], before[key][1]), key  # world 1 keeps its state
    # and world 1 can go on stepping from where it was
    nxt = env.step(out.update(actions(env, 1, 2)))["next"]
    assert float(nxt["extra"][1, 4]) > float(before["extra"][1, 4])


def test_same_seed_same_observations_different_seed_differs():
    def first_two(seed):
        e = make_env(tiny_env_cfg(num_worlds=1, seed=seed))
        td = e.reset()
        nxt = e.step(td.update(actions(e, 2, 3)))["next"]
        e.close()
        return td, nxt

    a, b, c = first_two(5), first_two(5), first_two(6)
    for key in ("points", "map", "extra", "target"):
        assert torch.equal(a[1][key], b[1][key]), key
    assert torch.equal(a[1]["explore", "reward"], b[1]["explore", "reward"])
    assert not all(torch.equal(a[1][k], c[1][k]) for k in ("points", "map", "extra"))


def test_rewards_follow_the_presets():
    paper, release = RewardConfig.paper(), RewardConfig.release()
    assert paper.rewards(False, 25, 3000, 4.0) == pytest.approx((-0.01 + 3.0, -0.01))
    assert paper.rewards(True, 7, 0, 0.0) == pytest.approx((2.49, 2.49))
    e, i = release.rewards(True, 25, 3000, 4.0)
    assert e == pytest.approx(2.5 - 25e-4 + 0.08) and i == pytest.approx(e)
    assert reward_from_config({"success": 1.0}).success == 1.0
    with pytest.raises(ValueError, match="unknown reward keys"):
        reward_from_config({"sucess": 1.0})
    with pytest.raises(ValueError, match="unknown reward preset"):
        reward_from_config("papers")
    with pytest.raises(ValueError, match="finite"):
        RewardConfig(success=float("nan"))


def test_env_rewards_match_the_reward_terms(env):
    """Identification gets success + slack only; exploration adds 1e-3 per fused point."""
    env.set_seed(1)
    td = env.reset()
    nxt = env.step(td.update(actions(env, 3, 0)))["next"]
    success = nxt["episode", "success"].squeeze(-1)
    r_i = nxt["identify", "reward"].squeeze(-1)
    assert torch.allclose(r_i, 2.5 * success - 0.01)
    gain = (nxt["explore", "reward"] - nxt["identify", "reward"]).squeeze(-1) / 1e-3
    assert (gain > 0).all() and torch.allclose(gain, gain.round(), atol=1e-2)  # a whole number of points


def test_release_preset_env_has_8_goals_and_11_thresholds():
    e = make_env(tiny_env_cfg(goal_set="release8", threshold_set="release", reward="release"))
    assert e.action_spec["explore", "action"].space.n == 8
    assert e.action_spec["identify", "action"].space.n == 11
    assert e.reward_config == RewardConfig.release()
    e.close()


def test_byte_map_is_the_rounded_float_map():
    a, b = make_env(tiny_env_cfg()), make_env(tiny_env_cfg(map_dtype="float32"))
    assert a.observation_spec["map"].dtype == torch.uint8 and b.observation_spec["map"].dtype == torch.float32
    ta, tb = a.reset(), b.reset()
    action = a.action_spec.zero()
    for _ in range(2):  # after a decision step the maps hold something
        ta, tb = a.step(ta.update(action))["next"], b.step(tb.update(action))["next"]
    assert tb["map"].max() > 0
    torch.testing.assert_close(ta["map"], torch.round(tb["map"] * 255).to(torch.uint8), rtol=0, atol=0)
    a.close(), b.close()


def test_bad_env_configs_raise():
    with pytest.raises(ValueError, match="map_size"):
        make_env(tiny_env_cfg(map_size=70))
    with pytest.raises(ValueError, match="map_dtype"):
        make_env(tiny_env_cfg(map_dtype="float16"))
    with pytest.raises(ValueError, match="unknown env config keys"):
        make_env(tiny_env_cfg(num_world=2))
    with pytest.raises(ValueError, match="unknown AgentConfig keys"):
        make_env(tiny_env_cfg(agent={"observation_pts": 3}))
    with pytest.raises(ValueError, match="goal set"):
        make_env(tiny_env_cfg(goal_set="corners5"))
    with pytest.raises(ValueError, match="threshold set"):
        make_env(tiny_env_cfg(threshold_set="papers"))
    with pytest.raises(ValueError, match="num_worlds"):
        make_env(tiny_env_cfg(num_worlds=0))
    with pytest.raises(ValueError, match="agent camera"):
        make_env(tiny_env_cfg(agent={"width": 80}))
    with pytest.raises(ValueError, match="num_categories"):
        cfg = tiny_env_cfg()
        cfg["agent"] = {**cfg["agent"], "num_categories": 21}
        make_env(cfg)


def test_downsample_map_is_a_block_max():
    rng = np.random.default_rng(0)
    window = rng.random((3, 12, 12)).astype(np.float32)
    out = downsample_map(window, 4)
    ref = np.array([[[window[c, 3 * r:3 * r + 3, 3 * q:3 * q + 3].max() for q in range(4)] for r in range(4)]
                    for c in range(3)])
    np.testing.assert_array_equal(out, ref)
    for size in (1, 2, 3, 6):
        np.testing.assert_array_equal(downsample_map(window, size),
                                      window.reshape(3, size, 12 // size, size, 12 // size).max(axis=(2, 4)))
    full = rng.random((23, 240, 240)).astype(np.float32)
    np.testing.assert_array_equal(downsample_map(full, 60), full.reshape(23, 60, 4, 60, 4).max(axis=(2, 4)))
    assert downsample_map(full, 60).dtype == np.float32 and downsample_map(full, 60).flags.c_contiguous
    assert downsample_map(window, 12) is window
    with pytest.raises(ValueError, match="dividing"):
        downsample_map(window, 5)
    with pytest.raises(ValueError, match="window must be"):
        downsample_map(window[0], 4)


# ---------------------------------------------------------------------- networks
def test_pointnet_ignores_padding_and_order():
    torch.manual_seed(0)
    net = PointNet(10, 32)
    pts = torch.randn(2, 50, 10)
    padded = torch.cat([pts, torch.zeros(2, 30, 10)], dim=1)
    shuffled = pts[:, torch.randperm(50)]
    f = net(pts)
    assert f.shape == (2, 32)
    assert torch.allclose(net(padded), f) and torch.allclose(net(shuffled), f)
    assert torch.equal(net(torch.zeros(1, 8, 10)), torch.zeros(1, 32))  # an empty map
    padded.requires_grad_(True)
    net(padded).sum().backward()  # no gradient reaches the padding rows
    assert torch.equal(padded.grad[:, 50:], torch.zeros(2, 30, 10)) and padded.grad[:, :50].abs().sum() > 0
    with pytest.raises(ValueError, match="points must be"):
        net(torch.randn(2, 5, 9))


def test_map_encoder_any_size():
    enc = MapEncoder(8, 64)
    for S in (60, 120):
        assert enc(torch.rand(3, 8, S, S)).shape == (3, 64)
    with pytest.raises(ValueError, match="map must be"):
        enc(torch.rand(3, 7, 60, 60))


def test_policy_writes_both_heads(env):
    heads = make_heads(env.num_categories, 4, 10, ModelConfig(hidden=32, feature=32))
    td = env.reset()
    out = make_policy(heads)(td.clone())
    for h, n in (("explore", 4), ("identify", 10)):
        a = out[h, "action"]
        assert a.shape == (2,) and a.dtype == torch.int64 and ((a >= 0) & (a < n)).all()
        lp = heads[h]["actor"].get_dist(out).log_prob(a)
        assert torch.allclose(lp, out[h, "action_log_prob"])
        assert heads[h]["critic"](out.clone())[h, "state_value"].shape == (2, 1)
    # the map encoder reads a byte map as value = byte / 255
    assert td["map"].dtype == torch.uint8
    encoder = MapEncoder(td["map"].shape[1], 32)
    m = torch.randint(0, 256, (2, *td["map"].shape[1:]), dtype=torch.uint8)
    assert torch.allclose(encoder(m), encoder(m.float() / 255), atol=1e-6)
    # the identification head does not look at the map
    td2 = td.clone()
    td2["map"] = torch.randint_like(td2["map"], 256)
    assert torch.equal(heads["identify"]["critic"](td.clone())["identify", "state_value"],
                       heads["identify"]["critic"](td2)["identify", "state_value"])
    with pytest.raises(ValueError, match="num_explore_actions"):
        make_heads(6, 1, 10)

