"""The agent pipeline: goals, identification rules, every named agent finishing an episode."""
from __future__ import annotations

import numpy as np
import pytest

from navfusion.agent import AgentConfig, make_agent, parse_agent_name
from navfusion.agent.goals import GOAL_SETS, goal_of_action, local_goal_cell, num_goals
from navfusion.agent.identification import THRESHOLD_SETS, threshold_of_action
from navfusion.planning import STOP
from navfusion.sim.world import ObjectNavWorld, WorldConfig

W, H = 80, 60


def test_thresholds_match_the_paper_and_the_release():
    assert [round(threshold_of_action("paper", s), 2) for s in (0, 9)] == [0.5, 0.95]
    assert len(THRESHOLD_SETS["paper"]) == 10 and len(THRESHOLD_SETS["release"]) == 11
    assert threshold_of_action("release", 5) == pytest.approx(0.75)
    assert threshold_of_action("release", 10) == pytest.approx(1.0)
    for bad in (-1, 10, 1.5, True):
        with pytest.raises(ValueError):
            threshold_of_action("paper", bad)
    with pytest.raises(ValueError):
        threshold_of_action("nope", 0)


def test_goal_sets_and_corner_cells():
    assert num_goals("corners4") == 4 and num_goals("release8") == 8
    origin, L = (100, 200), 240
    cells = [goal_of_action("corners4", a, origin, L)[0] for a in range(4)]
    assert [tuple(c) for c in cells] == [(100, 200), (100, 439), (339, 200), (339, 439)]
    assert tuple(goal_of_action("continuous", (0.5, 0.5), origin, L)[0]) == (220, 320)
    assert tuple(local_goal_cell((1.0, 1.0), (900, 900), L, map_cells=960)[0]) == (959, 959)
    assert set(GOAL_SETS["release8"][:4]) == set(GOAL_SETS["corners4"])
    with pytest.raises(ValueError):
        goal_of_action("corners4", 4, origin, L)


def test_agent_names():
    assert parse_agent_name("corners") == ("corners", "fixed3d")
    assert parse_agent_name("fixed2d") == ("corners", "fixed2d")
    assert parse_agent_name("fbe+fixed2d") == ("fbe", "fixed2d")
    for bad in ("nope", "corners+", "corners+fixed4d", "a+b+c"):
        with pytest.raises(ValueError):
            parse_agent_name(bad)


def run_episode(name, seed, max_steps=60, predictor="oracle"):
    world = ObjectNavWorld(WorldConfig(split="val", width=W, height=H, predictor=predictor,
                                       max_steps=max_steps))
    agent = make_agent(name, AgentConfig(num_categories=21, width=W, height=H, observation_points=256))
    obs = world.reset(seed=seed)
    agent.reset(obs, seed=seed)
    actions, done = [], False
    while not done:
        a = agent.act(obs)
        actions.append(a)
        obs, done, info = world.step(a)
    world.close()
    return info["metrics"], actions, agent


@pytest.mark.parametrize("name", ["random", "fbe", "corners", "corners+fixed2d", "fbe+fixed2d"])
def test_each_agent_finishes_an_episode(name):
    metrics, actions, agent = run_episode(name, seed=2)
    assert set(metrics) >= {"success", "spl", "soft_spl", "dts"}
    assert len(actions) <= 60 and (actions[-1] == STOP or len(actions) == 60)
    assert len(agent.point_map) > 0 and agent.map.explored_area_m2 > 0
    obs = agent.policy_observation(seed=0)
    assert obs["points"].shape == (256, 3 + 21 + 1) and obs["map"].shape == (23, 240, 240)


def test_same_seed_same_episode():
    m1, a1, _ = run_episode("random", seed=1, max_steps=40)
    m2, a2, _ = run_episode("random", seed=1, max_steps=40)
    assert a1 == a2 and m1 == m2


def test_agent_finds_a_close_target_and_stops():
    # Schedule entry 2 of val is a short episode (a chest of drawers ~3.5 m away) that the
    # corner agent solves with the oracle predictor.
    metrics, actions, _ = run_episode("corners", seed=2, max_steps=200)
    assert actions[-1] == STOP and metrics["success"] == 1.0


def test_bad_target_category_raises():
    agent = make_agent("corners", AgentConfig(num_categories=6, width=W, height=H))
    with pytest.raises(ValueError):
        agent.reset({"target": 7, "pose": np.zeros(3)})
