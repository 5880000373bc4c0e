"""Tests for navfusion.planning: the FMM planner driving a simple grid motion model."""
import math

import numpy as np
import pytest
import skfmm
from scipy.ndimage import distance_transform_edt

from navfusion.planning import (MOVE_FORWARD, STOP, TURN_LEFT, TURN_RIGHT, FMMPlanner,
                                PlannerOutput)

CELL = 0.05
RADIUS = 0.18
STEP_CELLS = 0.25 / CELL


# ------------------------------------------------------------------ the world
def inflate(obstacles):
    """Traversable cells as SemanticMap2D computes them: farther than radius + half a cell."""
    if not obstacles.any():
        return np.ones_like(obstacles)
    return distance_transform_edt(~obstacles) > (RADIUS + CELL / 2) / CELL + 1e-9


def collides(obstacles, p):
    """Whether the agent's disc at continuous cell `p` overlaps an obstacle cell centre."""
    r = RADIUS / CELL
    k = int(math.ceil(r)) + 1
    i, j = int(round(p[0])), int(round(p[1]))
    if not (0 <= i < obstacles.shape[0] and 0 <= j < obstacles.shape[1]):
        return True
    r0, c0 = max(0, i - k), max(0, j - k)
    rr, cc = np.nonzero(obstacles[r0:i + k + 1, c0:j + k + 1])
    return bool(np.any((rr + r0 - p[0]) ** 2 + (cc + c0 - p[1]) ** 2 <= r * r))


def move(obstacles, pos, heading, action):
    """Habitat-like discrete motion without sliding: a forward move stops at first contact."""
    if action == TURN_LEFT:
        return pos, heading + math.radians(30)
    if action == TURN_RIGHT:
        return pos, heading - math.radians(30)
    if action == MOVE_FORWARD:
        e = np.array([math.sin(heading), math.cos(heading)])
        reached = pos
        for k in range(1, 11):
            nxt = pos + e * STEP_CELLS * k / 10
            if collides(obstacles, nxt):
                break
            reached = nxt
        return reached, heading
    return pos, heading


def drive(true_obstacles, start, heading, goal, known=None, planner=None, budget=400,
          stop_at_goal=True, sense_cells=None):
    """Run the planner until STOP or the budget; the map is `known` obstacles (default: the
    true ones), or the true obstacles revealed within `sense_cells` of the agent."""
    planner = planner or FMMPlanner()
    known = true_obstacles if known is None else known
    pos = np.asarray(start, dtype=np.float64)
    n = true_obstacles.shape[0]
    rr, cc = np.mgrid[0:n, 0:true_obstacles.shape[1]]
    seen = np.zeros_like(true_obstacles)
    trav = inflate(known)
    outs = []
    for _ in range(budget):
        if sense_cells is not None:
            seen |= true_obstacles & ((rr - pos[0]) ** 2 + (cc - pos[1]) ** 2 <= sense_cells ** 2)
            trav = inflate(seen)
        out = planner.act(trav, pos, heading, goal, stop_at_goal)
        outs.append(out)
        if out.action == STOP:
            break
        pos, heading = move(true_obstacles, pos, heading, out.action)
    return pos, outs


def room(n=160):
    obstacles = np.zeros((n, n), dtype=bool)
    obstacles[0, :] = obstacles[-1, :] = obstacles[:, 0] = obstacles[:, -1] = True
    return obstacles


def geodesic_m(obstacles, start, goal):
    trav = inflate(obstacles)
    phi = np.ma.MaskedArray(np.ones(trav.shape), ~trav)
    phi[tuple(goal)] = 0
    d = skfmm.distance(phi, dx=1.0)
    d = d[tuple(np.round(start).astype(int))]
    return math.inf if np.ma.is_masked(d) else float(d) * CELL


def assert_reached(pos, outs, goal, budget_steps):
    assert outs[-1].action == STOP and outs[-1].reached, [o.action for o in outs[-30:]]
    # The agent's cell is within the tolerance; its position within half a cell more.
    assert math.hypot(*(pos - goal)) * CELL <= 0.5 + CELL
    assert len(outs) <= budget_steps


# ------------------------------------------------------------------ reaching
@pytest.mark.parametrize("heading", [0.0, 2.0, -2.5])
def test_reaches_a_goal_across_an_empty_room(heading):
    obstacles = room()
    start, goal = np.array([20.0, 20.0]), np.array([140, 135])
    pos, outs = drive(obstacles, start, heading, goal)
    steps = geodesic_m(obstacles, start, goal) / 0.25
    assert_reached(pos, outs, goal, int(steps) + 12)
    assert not any(o.collided for o in outs)


def test_follows_an_l_shaped_corridor():
    obstacles = np.ones((160, 160), dtype=bool)
    obstacles[20:40, 10:150] = False    # 1 m wide, along the columns
    obstacles[20:150, 130:150] = False  # then along the rows
    start, goal = np.array([30.0, 15.0]), np.array([140, 140])
    pos, outs = drive(obstacles, start, 0.0, goal)
    assert_reached(pos, outs, goal, int(geodesic_m(obstacles, start, goal) / 0.25) + 20)
    assert not any(o.collided for o in outs)


def test_passes_doors_between_rooms():
    obstacles = room(200)
    obstacles[:, 70:73] = True
    obstacles[120:138, 70:73] = False   # 0.9 m door
    obstacles[:, 140:143] = True
    obstacles[30:48, 140:143] = False   # another one, far from the first
    start, goal = np.array([30.0, 20.0]), np.array([170, 180])
    pos, outs = drive(obstacles, start, math.pi / 2, goal)
    assert_reached(pos, outs, goal, int(geodesic_m(obstacles, start, goal) / 0.25) + 30)
    assert sum(o.collided for o in outs) <= 1


def test_escapes_a_u_shaped_obstacle():
    obstacles = room()
    obstacles[40:120, 110:113] = True   # the bottom of the U, between agent and goal
    obstacles[40:43, 60:113] = True
    obstacles[117:120, 60:113] = True
    start, goal = np.array([80.0, 95.0]), np.array([80, 145])
    pos, outs = drive(obstacles, start, 0.0, goal)
    assert_reached(pos, outs, goal, int(geodesic_m(obstacles, start, goal) / 0.25) + 30)


@pytest.mark.parametrize("backend", ["native", "skfmm"])
@pytest.mark.parametrize("seed", range(6))
def test_reaches_random_goals_in_random_rooms(seed, backend):
    rng = np.random.default_rng(seed)
    obstacles = room()
    wall = rng.integers(50, 110)
    obstacles[:, wall:wall + 3] = True
    width = rng.integers(16, 25)
    door = rng.integers(10, 150 - width)
    obstacles[door:door + width, wall:wall + 3] = False
    for _ in range(6):
        r0, c0 = rng.integers(5, 130, 2)
        h, w = rng.integers(4, 25, 2)
        obstacles[r0:r0 + h, c0:c0 + w] = True
    free = np.argwhere(inflate(obstacles))
    for _ in range(100):
        start, goal = free[rng.integers(len(free))].astype(float), free[rng.integers(len(free))]
        if 1.0 < geodesic_m(obstacles, start, goal) < math.inf:
            break
    pos, outs = drive(obstacles, start, rng.uniform(-3, 3), goal, planner=FMMPlanner(fmm_backend=backend))
    assert_reached(pos, outs, goal, int(geodesic_m(obstacles, start, goal) / 0.25) + 40)


def test_object_goal_on_obstacle_cells_is_approached_and_stopped_at():
    obstacles = room()
    obstacles[78:84, 118:126] = True            # the object, seen by the map
    goal = np.argwhere(obstacles[78:84, 118:126]) + (78, 118)
    pos, outs = drive(obstacles, np.array([80.0, 30.0]), 0.0, goal)
    assert outs[-1].action == STOP and outs[-1].reached
    nearest = np.min(np.hypot(*(goal - pos).T)) * CELL
    assert RADIUS <= nearest <= 0.5 + 1e-9


def test_exploration_goal_never_stops():
    obstacles = room()
    goal = np.array([80, 120])
    pos, outs = drive(obstacles, np.array([80.0, 30.0]), 0.0, goal, stop_at_goal=False, budget=60)
    assert all(o.action != STOP for o in outs)
    reached = [o.reached for o in outs]
    assert any(reached) and all(reached[reached.index(True):])
    assert all(o.action == TURN_LEFT for o in outs if o.reached)


def test_bool_mask_goal_equals_cell_list():
    obstacles = room()
    mask = np.zeros_like(obstacles)
    mask[100:103, 120:125] = True
    a = drive(obstacles, np.array([30.0, 30.0]), 0.0, mask)[1]
    b = drive(obstacles, np.array([30.0, 30.0]), 0.0, np.argwhere(mask))[1]
    assert [o.action for o in a] == [o.action for o in b] and a[-1].reached


# ------------------------------------------------------------- unreachable goals
def test_unreachable_goal_leads_to_the_nearest_reachable_cell_and_never_stops():
    obstacles = room()
    obstacles[:, 100:103] = True  # a closed wall between the agent and the goal
    goal = np.array([80, 140])
    pos, outs = drive(obstacles, np.array([80.0, 20.0]), 0.0, goal, budget=80)
    assert all(o.action != STOP and not o.reached for o in outs)
    assert outs[-1].unreachable
    # It ends at the wall, as close to the goal as it can get.
    assert pos[1] * CELL >= (100 - (RADIUS + CELL / 2) / CELL - 1) * CELL - 0.5
    assert abs(pos[0] - 80) * CELL <= 0.5


@pytest.mark.parametrize("goal", [np.zeros((0, 2), np.int64), np.array([[-5, 3], [500, 10]]),
                                  np.zeros((160, 160), bool)])
def test_empty_or_off_map_goals_do_not_crash(goal):
    planner = FMMPlanner()
    out = planner.act(inflate(room()), (80.0, 80.0), 0.0, goal, True)
    assert isinstance(out, PlannerOutput)
    assert out.unreachable and not out.reached and out.action == TURN_LEFT
    assert out.distance_m == math.inf


def test_goal_surrounded_by_obstacles_is_unreachable():
    obstacles = room()
    obstacles[60:100, 100:140] = True  # a solid block: its centre is far from any free cell
    pos, outs = drive(obstacles, np.array([80.0, 20.0]), 0.0, np.array([80, 120]), budget=60)
    assert all(o.action != STOP for o in outs) and outs[-1].unreachable


def test_goal_deep_in_an_obstacle_is_reached_from_the_nearest_cell():
    obstacles = room()
    obstacles[60:100, 100:140] = True  # a large object seen only on its top
    goal = np.array([[80, 108], [81, 108]])  # 0.65 m from the nearest free cell
    pos, outs = drive(obstacles, np.array([80.0, 20.0]), 0.0, goal, budget=80)
    assert outs[-1].action == STOP and outs[-1].reached and outs[-1].unreachable
    assert np.min(np.hypot(*(goal - pos).T)) * CELL <= 0.9
    # A stricter tolerance leaves it unreachable: it waits next to the object, turning.
    pos, outs = drive(obstacles, np.array([80.0, 20.0]), 0.0, goal, budget=80,
                      planner=FMMPlanner(unreachable_tolerance_m=0.5))
    assert all(o.action != STOP for o in outs) and outs[-1].unreachable
    assert np.min(np.hypot(*(goal - pos).T)) * CELL <= 0.9


# ------------------------------------------------------------------ collisions
def test_recovers_from_an_obstacle_missing_from_the_map():
    obstacles = room()
    hidden = obstacles.copy()
    hidden[70:90, 78:82] = True  # 1 m wide, across the straight path, never mapped
    start, goal = np.array([80.0, 20.0]), np.array([80, 140])
    planner = FMMPlanner()
    pos, outs = drive(hidden, start, 0.0, goal, known=obstacles, planner=planner)
    assert_reached(pos, outs, goal, 120)
    assert 1 <= planner.stats["collisions"] <= 10
    assert outs[next(i for i, o in enumerate(outs) if o.collided)].replanned


def test_untraps_after_three_blocked_moves():
    planner = FMMPlanner()
    trav = inflate(room())
    goal = np.array([80, 140])
    heading, actions = 0.0, []
    for _ in range(30):  # the agent turns, but every forward move is blocked
        action = planner.act(trav, (80.0, 40.0), heading, goal, True).action
        actions.append(action)
        heading += {TURN_LEFT: math.radians(30), TURN_RIGHT: -math.radians(30)}.get(action, 0.0)
    assert planner.stats["untraps"] >= 1
    forwards = [i for i, a in enumerate(actions) if a == MOVE_FORWARD]
    # After the third blocked forward move: a 90 degree turn and a forward step.
    script = actions[forwards[2] + 1:forwards[2] + 5]
    assert script[:3] in ([TURN_LEFT] * 3, [TURN_RIGHT] * 3) and script[3] == MOVE_FORWARD
    # Boxed in by its own collision marks, it forgets them rather than spin in place.
    assert any(a == MOVE_FORWARD for a in actions[forwards[3] + 1:])


def test_redeciding_a_step_is_not_a_collision():
    planner = FMMPlanner()
    trav = inflate(room())
    first = planner.act(trav, (80.0, 40.0), 0.0, np.array([80, 140]), True)
    assert first.action == MOVE_FORWARD
    # The caller changes its mind before moving: same pose, new goal, same step.
    again = planner.act(trav, (80.0, 40.0), 0.0, np.array([80, 100]), True, new_step=False)
    assert not again.collided and planner.stats["collisions"] == 0
    assert planner.stats["steps"] == 1
    # Not moving after that forward decision is a collision.
    assert planner.act(trav, (80.0, 40.0), 0.0, np.array([80, 100]), True).collided


def test_collision_marks_expire():
    planner = FMMPlanner(collision_memory_steps=3)
    trav = inflate(room())
    goal = np.array([80, 140])
    planner.act(trav, (80.0, 40.0), 0.0, goal, True)
    out = planner.act(trav, (80.0, 40.0), 0.0, goal, True)  # blocked: a mark
    assert out.collided and out.replanned
    for _ in range(3):
        out = planner.act(trav, (80.0, 40.0), 0.0, goal, True)
    assert planner._marks == [] or all(planner._step - s < 3 for _, s in planner._marks)


def test_agent_inside_an_inflated_zone_still_plans():
    obstacles = room()
    obstacles[70:90, 60] = True
    trav = inflate(obstacles)
    start = (80.0, 56.3)  # 3.7 cells from the wall: clear of it, inside its 4.1-cell inflation
    assert not trav[80, 56] and not collides(obstacles, np.array(start))
    pos, outs = drive(obstacles, np.array(start), math.pi, np.array([80, 20]))
    assert outs[-1].reached


# ------------------------------------------------------------------ replanning
def revealing_house(seed, n=240):
    rng = np.random.default_rng(seed)
    obstacles = room(n)
    for c in (80, 160):
        obstacles[:, c:c + 3] = True
        width = rng.integers(16, 25)
        door = rng.integers(10, n - 10 - width)
        obstacles[door:door + width, c:c + 3] = False
    for _ in range(10):
        r0, c0 = rng.integers(5, n - 30, 2)
        h, w = rng.integers(4, 25, 2)
        obstacles[r0:r0 + h, c0:c0 + w] = True
    free = np.argwhere(inflate(obstacles))
    while True:
        start, goal = free[rng.integers(len(free))].astype(float), free[rng.integers(len(free))]
        if math.isfinite(geodesic_m(obstacles, start, goal)):
            return obstacles, start, goal


@pytest.mark.parametrize("seed", [5, 6])
def test_replanning_rule_matches_replanning_every_step(seed):
    obstacles, start, goal = revealing_house(seed)
    lazy, eager = FMMPlanner(replan=True), FMMPlanner(replan=False)
    _, a = drive(obstacles, start, 0.0, goal, planner=lazy, sense_cells=60, budget=600)
    _, b = drive(obstacles, start, 0.0, goal, planner=eager, sense_cells=60, budget=600)
    assert a[-1].reached and b[-1].reached
    assert [o.action for o in a] == [o.action for o in b]
    assert eager.stats["replans"] == len(b)
    assert lazy.stats["replans"] < 0.5 * len(a)


def test_replans_on_goal_change_and_path_change_only():
    # The agent faces away from the goal and (the test does not turn it) keeps turning, so
    # no move is ever blocked.
    trav = inflate(room())
    planner = FMMPlanner()
    goal = np.array([80, 140])
    agent, away = (80.0, 20.0), math.pi
    assert planner.act(trav, agent, away, goal, True).replanned
    assert not planner.act(trav, agent, away, goal, True).replanned
    # An obstacle far from the path: the field stays.
    far = trav.copy()
    far[140:150, 20:30] = False
    assert not planner.act(far, agent, away, goal, True).replanned
    # An obstacle on the path: replan.
    near = far.copy()
    near[78:83, 60:65] = False
    assert planner.act(near, agent, away, goal, True).replanned
    # A new goal: replan.
    assert planner.act(near, agent, away, np.array([20, 140]), True).replanned
    assert planner.stats["collisions"] == 0
    # Age: with replan_every the field is recomputed after that many steps.
    ageing = FMMPlanner(replan_every=3)
    flags = [ageing.act(trav, agent, away, goal, True).replanned for _ in range(7)]
    assert flags == [True, False, False, True, False, False, True]


def test_planner_is_deterministic():
    obstacles, start, goal = revealing_house(7)
    runs = [drive(obstacles, start, 0.3, goal, sense_cells=60, budget=300)[1] for _ in range(2)]
    assert [o.action for o in runs[0]] == [o.action for o in runs[1]]
    assert [o.subgoal for o in runs[0]] == [o.subgoal for o in runs[1]]


def test_reset_forgets_plan_and_marks():
    planner = FMMPlanner()
    trav = inflate(room())
    goal = np.array([80, 140])
    planner.act(trav, (80.0, 40.0), 0.0, goal, True)
    planner.act(trav, (80.0, 40.0), 0.0, goal, True)
    assert planner._marks
    planner.reset()
    assert not planner._marks and planner.stats["steps"] == 2  # stats keep counting
    assert planner.act(trav, (80.0, 40.0), 0.0, goal, True).replanned


# ------------------------------------------------------------------ validation
def test_bad_inputs_raise():
    planner = FMMPlanner()
    trav = inflate(room())
    goal = np.array([80, 140])
    with pytest.raises(TypeError, match="bool"):
        planner.act(trav.astype(np.uint8), (80.0, 20.0), 0.0, goal, True)
    with pytest.raises(TypeError, match="numpy"):
        planner.act(trav.tolist(), (80.0, 20.0), 0.0, goal, True)
    with pytest.raises(ValueError, match="outside"):
        planner.act(trav, (500.0, 20.0), 0.0, goal, True)
    with pytest.raises(ValueError, match="agent_cell"):
        planner.act(trav, (np.nan, 20.0), 0.0, goal, True)
    with pytest.raises(ValueError, match="agent_heading"):
        planner.act(trav, (80.0, 20.0), math.inf, goal, True)
    with pytest.raises(TypeError, match="integer"):
        planner.act(trav, (80.0, 20.0), 0.0, goal.astype(float), True)
    with pytest.raises(ValueError, match=r"\(K, 2\)"):
        planner.act(trav, (80.0, 20.0), 0.0, np.zeros((3, 3), np.int64), True)
    with pytest.raises(ValueError, match="mask"):
        planner.act(trav, (80.0, 20.0), 0.0, np.zeros((5, 5), bool), True)


@pytest.mark.parametrize("kwargs, match", [
    (dict(step_size_m=0.0), "step_size_m"),
    (dict(turn_angle_deg=200.0), "turn_angle_deg"),
    (dict(goal_tolerance_m=-1.0), "goal_tolerance_m"),
    (dict(replan_every=0), "replan_every"),
    (dict(collision_threshold_m=1.0), "collision_threshold_m"),
    (dict(untrap_after=0), "untrap_after"),
    (dict(fmm_backend="scipy"), "fmm_backend"),
])
def test_bad_config_raises(kwargs, match):
    with pytest.raises(ValueError, match=match):
        FMMPlanner(**kwargs)


def test_path_changed_in_cpp_equals_the_numpy_reference():
    from navfusion.planning import FMMPlanner, _Plan

    rng = np.random.default_rng(4)
    for trial in range(200):
        R, C = rng.integers(5, 40, 2)
        h, w = rng.integers(1, R + 1), rng.integers(1, C + 1)
        r0, c0 = rng.integers(0, R - h + 1), rng.integers(0, C - w + 1)
        then = rng.random((h, w)) < 0.8
        now = rng.random((R, C)) < 0.8
        now[r0:r0 + h, c0:c0 + w] = then
        if trial % 2:  # a few changes, some next to the path only
            k = rng.integers(0, h * w, 2)
            now[r0 + k // w, c0 + k % w] ^= True
        path = rng.choice(h * w, size=rng.integers(1, min(h * w, 12) + 1), replace=False).astype(np.int64)
        plan = _Plan(int(r0), int(c0), np.zeros((h, w)), then.copy(), then, np.zeros((0, 2), np.int64),
                     np.zeros((h, w), bool), False, 0, 0, 0)
        want = FMMPlanner._path_changed_numpy(plan, now, path)
        assert FMMPlanner(cell_size_m=0.05)._path_changed(plan, now, path) == want, trial
