"""Episode metrics against hand-computed cases, and the aggregation / table."""
import math

import numpy as np
import pytest

from navfusion.sim.metrics import METRICS, aggregate, episode_metrics, format_table


def test_success_with_double_path_has_spl_half():
    m = episode_metrics(True, shortest_path=4.0, path_length=8.0, start_distance=4.0, final_distance=0.0)
    assert m == {"success": 1.0, "spl": 0.5, "soft_spl": 0.5, "dts": 0.0, "path_length": 8.0,
                 "shortest_path": 4.0}


def test_failure_has_zero_spl_but_soft_credit():
    m = episode_metrics(False, shortest_path=5.0, path_length=8.0, start_distance=5.0, final_distance=2.0)
    assert m["success"] == 0.0 and m["spl"] == 0.0
    assert m["soft_spl"] == pytest.approx((1 - 2.0 / 5.0) * 5.0 / 8.0)  # 0.375
    assert m["dts"] == 2.0


def test_ending_farther_than_start_gives_zero_soft_spl():
    m = episode_metrics(False, 3.0, 10.0, start_distance=3.0, final_distance=4.5)
    assert m["soft_spl"] == 0.0


def test_optimal_path_and_shorter_than_optimal_path_cap_at_one():
    assert episode_metrics(True, 6.0, 6.0, 6.0, 0.0)["spl"] == 1.0
    # Noise can make the measured path shorter than the geodesic; the ratio stays at 1.
    assert episode_metrics(True, 6.0, 5.5, 6.0, 0.0)["spl"] == 1.0


def test_zero_shortest_path_edge_cases():
    # Start inside the success region and stop at once: an optimal episode.
    m = episode_metrics(True, 0.0, 0.0, 0.0, 0.0)
    assert m["spl"] == 1.0 and m["soft_spl"] == 1.0
    # Start inside it but wander off before stopping: any walking is wasted.
    m = episode_metrics(True, 0.0, 3.0, 0.0, 0.0)
    assert m["spl"] == 0.0 and m["soft_spl"] == 0.0
    # Start inside, walk out, fail: no progress credit either.
    assert episode_metrics(False, 0.0, 3.0, 0.0, 1.0)["soft_spl"] == 0.0


@pytest.mark.parametrize("bad", [math.nan, -0.1, math.inf])
@pytest.mark.parametrize("field", ["shortest_path", "path_length", "start_distance", "final_distance"])
def test_bad_distances_raise(field, bad):
    kw = dict(success=True, shortest_path=1.0, path_length=1.0, start_distance=1.0, final_distance=0.0)
    kw[field] = bad
    with pytest.raises(ValueError, match=field):
        episode_metrics(**kw)


def test_bad_success_and_types_raise():
    with pytest.raises(TypeError, match="success"):
        episode_metrics("yes", 1.0, 1.0, 1.0, 0.0)
    with pytest.raises(TypeError, match="success"):
        episode_metrics(2, 1.0, 1.0, 1.0, 0.0)
    with pytest.raises(TypeError, match="path_length"):
        episode_metrics(True, 1.0, "far", 1.0, 0.0)
    assert episode_metrics(np.bool_(True), 1.0, 1.0, 1.0, 0.0)["success"] == 1.0
    assert episode_metrics(0, 1.0, 1.0, 1.0, 0.5)["success"] == 0.0


def _episodes():
    eps = []
    for cat, success, l, p, dT in [("chair", True, 4, 8, 0), ("chair", False, 5, 8, 2),
                                   ("chair", True, 3, 3, 0), ("bed", True, 2, 4, 0)]:
        m = episode_metrics(success, l, p, l, dT)
        m["category"] = cat
        eps.append(m)
    return eps


def test_aggregate_means_and_normal_interval():
    s = aggregate(_episodes())
    assert s["count"] == 4 and set(s["metrics"]) == set(METRICS)
    succ = s["metrics"]["success"]
    assert succ["mean"] == 0.75
    assert succ["std"] == pytest.approx(0.5)
    assert succ["half_width"] == pytest.approx(1.959964 * 0.5 / 2.0, rel=1e-6)
    assert succ["ci95"] == pytest.approx((0.75 - succ["half_width"], 0.75 + succ["half_width"]))
    assert s["metrics"]["spl"]["mean"] == pytest.approx((0.5 + 0 + 1 + 0.5) / 4)
    assert list(s["groups"]) == ["bed", "chair"]
    assert s["groups"]["chair"]["count"] == 3
    assert s["groups"]["chair"]["metrics"]["dts"]["mean"] == pytest.approx(2 / 3)
    # A group of one has no interval.
    assert math.isnan(s["groups"]["bed"]["metrics"]["spl"]["half_width"])


def test_aggregate_bootstrap_is_seeded_and_brackets_the_mean():
    rng = np.random.default_rng(3)
    eps = [episode_metrics(bool(rng.random() < 0.6), 5.0, float(rng.uniform(5, 15)), 5.0, 0.0)
           for _ in range(200)]
    a = aggregate(eps, by=None, bootstrap=500, seed=1)
    b = aggregate(eps, by=None, bootstrap=500, seed=1)
    assert a == b and a["groups"] == {}
    lo, hi = a["metrics"]["success"]["ci95"]
    assert lo < a["metrics"]["success"]["mean"] < hi
    # The bootstrap and the normal interval agree for a mean of 200 values.
    normal = aggregate(eps, by=None)["metrics"]["success"]["half_width"]
    assert a["metrics"]["success"]["half_width"] == pytest.approx(normal, rel=0.25)


def test_aggregate_rejects_bad_input():
    with pytest.raises(ValueError, match="non-empty"):
        aggregate([])
    eps = _episodes()
    del eps[2]["spl"]
    with pytest.raises(ValueError, match="episode 2 lacks metric 'spl'"):
        aggregate(eps)
    with pytest.raises(ValueError, match="group key 'room'"):
        aggregate(_episodes(), by="room")
    eps = _episodes()
    eps[1]["dts"] = math.nan
    with pytest.raises(ValueError, match="finite"):
        aggregate(eps)
    with pytest.raises(ValueError, match="bootstrap"):
        aggregate(_episodes(), bootstrap=-1)


def test_format_table_rows_and_units():
    table = format_table(aggregate(_episodes()))
    lines = table.splitlines()
    assert lines[0].startswith("| category | episodes | Success (%) | SPL (%) | SoftSPL (%) | DTS (m)")
    assert len(lines) == 2 + 1 + 2  # header, rule, overall, bed, chair
    assert lines[2].startswith("| **all** | 4 | 75.0 ± 49.0 |")
    assert lines[3] == "| bed | 1 | 100.0 | 50.0 | 50.0 | 0.00 |"
    with pytest.raises(ValueError, match="unknown metric"):
        format_table(aggregate(_episodes()), metrics=("spl", "fps"))
    with pytest.raises(ValueError, match="aggregate"):
        format_table({"spl": 1.0})


def test_format_cell_units():
    from navfusion.sim.metrics import format_cell

    s = aggregate(_episodes())["metrics"]
    assert format_cell(s["spl"], "spl") == f"{100 * s['spl']['mean']:.1f} ± {100 * s['spl']['half_width']:.1f}"
    assert format_cell(s["dts"], "dts").startswith(f"{s['dts']['mean']:.2f} ± ")
