"""Pictures of generated houses: a top-down plan and the agent's view at an episode start.

    python -m navfusion.sim.pictures --seed 100000 --out docs/

writes `house_top_down_<seed>.png` (rooms coloured by type, walls, objects coloured by goal
category with a legend, the navigable area, an episode's start and heading, its goal instances
and success region) and `agent_view_<seed>.png` (RGB, depth and goal-category semantics from
the agent's camera at that start, rendered with the Embree renderer). Matplotlib runs headless
(Agg).
"""
from __future__ import annotations

import argparse
import math
from pathlib import Path
import time

import numpy as np

from navfusion.sim.categories import CategorySet, get_category_set

ROOM_COLORS = {"living_room": "#f6e3b4", "kitchen": "#d5ecc2", "dining_room": "#f9d4b8", "bedroom": "#d6e4f5",
               "bathroom": "#c9ece9", "office": "#e6d8f0", "corridor": "#e8e8e8"}
CLUTTER_COLOR = (0.55, 0.55, 0.55)
SUCCESS_RGBA = (0.86, 0.08, 0.24, 0.35)  # one colour for every target, unlike any category's


def category_colors(category_set: CategorySet) -> np.ndarray:
    """(M, 3) float RGB in [0, 1], a distinct colour per goal category."""
    import matplotlib

    cmap = matplotlib.colormaps["tab20"]
    extra = [(0.1, 0.1, 0.1), (0.75, 0.75, 0.1), (0.3, 0.0, 0.5)]
    cols = [cmap(i % 20)[:3] for i in range(min(category_set.num_categories, 20))]
    cols += extra[:max(0, category_set.num_categories - 20)]
    return np.array(cols, dtype=np.float64)


def _mpl():
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def draw_top_down(ax, house, grid=None, category_set="mp3d21", episode=None, region=None) -> None:
    """Draw the plan of `house` into matplotlib axes `ax` (see the module docstring).

    grid: its NavGrid (navigable area and walls are drawn from it); episode / region: an
    Episode and its GoalRegion to mark (both optional)."""
    from matplotlib.patches import FancyArrow, Patch, Rectangle

    cs = get_category_set(category_set) if isinstance(category_set, str) else category_set
    colors = category_colors(cs)
    for r in house.rooms:
        x0, y0, x1, y1 = r.rect
        ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, facecolor=ROOM_COLORS[r.type], edgecolor="none",
                               zorder=0))
        ax.text((x0 + x1) / 2, (y0 + y1) / 2, r.type.replace("_", " "), ha="center", va="center", fontsize=8,
                color="#333333", zorder=8,
                bbox=dict(boxstyle="round,pad=0.2", facecolor="white", alpha=0.7, linewidth=0))
    if grid is not None:
        R, C = grid.shape
        (ox, oy), cs_m = grid.origin, grid.cell_size
        extent = (ox, ox + C * cs_m, oy, oy + R * cs_m)
        nav = np.zeros((R, C, 4))
        nav[grid.navigable] = (1.0, 1.0, 1.0, 0.55)
        ax.imshow(nav, origin="lower", extent=extent, interpolation="nearest", zorder=1)
        if region is not None:
            over = np.zeros((R, C, 4))
            over[region.success_mask] = SUCCESS_RGBA
            ax.imshow(over, origin="lower", extent=extent, interpolation="nearest", zorder=2)
        if grid.structure is not None:
            walls = np.zeros((R, C, 4))
            walls[grid.structure] = (0.15, 0.15, 0.15, 1.0)
            ax.imshow(walls, origin="lower", extent=extent, interpolation="nearest", zorder=5)
    inst_cat = house.instance_category(cs)
    goals = set(episode.goal_instances) if episode is not None else set()
    # Big footprints first so that small objects and things resting on others stay visible.
    area = {o.instance_id: np.prod(o.bounds[1, :2] - o.bounds[0, :2]) for o in house.objects}
    for o in sorted(house.objects, key=lambda o: (o.support >= 0, -area[o.instance_id])):
        c = inst_cat[o.instance_id]
        face = colors[c] if c >= 0 else CLUTTER_COLOR
        (x0, y0, _), (x1, y1, _) = o.bounds
        is_goal = o.instance_id in goals
        ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, facecolor=face,
                               edgecolor="red" if is_goal else "black", linewidth=2.0 if is_goal else 0.4,
                               alpha=0.95 if c >= 0 else 0.6, zorder=4 + 0.5 * (o.support >= 0) + 2 * is_goal))
    if episode is not None:
        x, y = episode.start_position
        L = 0.8
        dx, dy = L * math.cos(episode.start_heading), L * math.sin(episode.start_heading)
        ax.add_patch(FancyArrow(x, y, dx, dy, width=0.08, head_width=0.35, head_length=0.3, color="crimson",
                                zorder=9))
        ax.plot([x], [y], "o", color="crimson", markersize=7, markeredgecolor="white", zorder=10)
        ax.set_title(f"house {house.seed}: find a {episode.target_name} "
                     f"(geodesic {episode.geodesic_distance:.1f} m, {len(episode.goal_instances)} goal instance(s))",
                     fontsize=10)
    else:
        ax.set_title(f"house {house.seed}", fontsize=10)
    present = sorted(set(inst_cat[inst_cat >= 0].tolist()))
    handles = [Patch(facecolor=colors[c], edgecolor="black", linewidth=0.4, label=cs.names[c])
               for c in present]
    handles.append(Patch(facecolor=CLUTTER_COLOR, alpha=0.6, label="other objects"))
    if region is not None:
        handles.append(Patch(facecolor=SUCCESS_RGBA, label=f"success region ({region.mode})"))
        handles.append(Patch(facecolor="white", edgecolor="red", linewidth=2.0, label="goal instances"))
    handles.append(Patch(facecolor="white", edgecolor="#999999", label="navigable"))
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7, frameon=False)
    b = np.array([r.rect for r in house.rooms])
    ax.set_xlim(b[:, 0].min() - 0.3, b[:, 2].max() + 0.3)
    ax.set_ylim(b[:, 1].min() - 0.3, b[:, 3].max() + 0.3)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")


def render_start_view(house, episode, category_set="mp3d21", width=320, height=240, hfov_deg=79.0,
                      camera_height=0.88):
    """The Frame the agent sees at `episode`'s start (Embree renderer)."""
    from navfusion.camera import Intrinsics, camera_to_world
    from navfusion.sim.render import EmbreeRenderer

    cs = get_category_set(category_set) if isinstance(category_set, str) else category_set
    renderer = EmbreeRenderer(house, Intrinsics.from_hfov(width, height, hfov_deg), cs)
    x, y = episode.start_position
    return renderer.render(camera_to_world(x, y, episode.start_heading, camera_height))


def draw_agent_view(fig, frame, category_set="mp3d21", title=None) -> None:
    """Three panels in `fig`: RGB, depth (metres) and goal-category semantics of `frame`."""
    from matplotlib.patches import Patch

    cs = get_category_set(category_set) if isinstance(category_set, str) else category_set
    colors = category_colors(cs)
    axes = fig.subplots(1, 3)
    axes[0].imshow(frame.rgb)
    axes[0].set_title("RGB", fontsize=9)
    depth = np.where(frame.depth > 0, frame.depth, np.nan)
    im = axes[1].imshow(depth, cmap="viridis", vmin=0.0, vmax=5.0)
    axes[1].set_title("depth (m; white: outside 0.5-5 m)", fontsize=9)
    fig.colorbar(im, ax=axes[1], fraction=0.035, pad=0.02)
    sem = np.full(frame.category.shape + (3,), 0.85)
    seen = sorted(set(np.unique(frame.category).tolist()) - {-1})
    for c in seen:
        sem[frame.category == c] = colors[c]
    axes[2].imshow(sem)
    axes[2].set_title("goal-category semantics", fontsize=9)
    axes[2].legend(handles=[Patch(facecolor=colors[c], label=cs.names[c]) for c in seen] +
                   [Patch(facecolor=(0.85, 0.85, 0.85), label="background")],
                   loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7, frameon=False)
    for a in axes:
        a.set_xticks([])
        a.set_yticks([])
    if title:
        fig.suptitle(title, fontsize=10)


def _pick_episode(house, episodes, category_set, candidates=10):
    """The episode (of the first `candidates`) whose start view shows the most goal pixels, so
    the example picture is informative; ties go to the earliest."""
    best, best_score = 0, -1
    for i, ep in enumerate(episodes[:candidates]):
        frame = render_start_view(house, ep, category_set, 160, 120)
        cats = frame.category[frame.category >= 0]
        score = len(np.unique(cats)) * 1000 + min(len(cats), 999)  # variety first, then coverage
        if score > best_score:
            best, best_score = i, score
    return best


def save_house_pictures(seed: int, out_dir, category_set="mp3d21", episode_index: int | None = None,
                        split: str = "val", mode: str = "paper") -> list[Path]:
    """Generate house `seed`, its navgrid and episodes; write the two pictures into `out_dir`.
    episode_index None picks an informative one. Returns the written paths."""
    from navfusion.sim.episodes import generate_episodes, goal_region
    from navfusion.sim.houses import generate_house
    from navfusion.sim.navgrid import build_navgrid

    plt = _mpl()
    cs = get_category_set(category_set) if isinstance(category_set, str) else category_set
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    house = generate_house(seed)
    grid = build_navgrid(house)
    episodes = generate_episodes(house, grid, 10, cs, split, seed=0, mode=mode)
    if not episodes:
        raise ValueError(f"house {seed} has no valid episode for {cs.name!r}")
    if episode_index is None:
        episode_index = _pick_episode(house, episodes, cs)
    if not 0 <= episode_index < len(episodes):
        raise ValueError(f"episode_index must be in [0, {len(episodes)}), got {episode_index}")
    ep = episodes[episode_index]
    region = goal_region(house, grid, ep.target_category, cs, mode)
    size = np.ptp(np.array([r.rect for r in house.rooms]).reshape(-1, 2), axis=0)
    fig = plt.figure(figsize=(min(14.0, 3.0 + size[0] * 0.55), min(12.0, 1.2 + size[1] * 0.55)), dpi=120)
    ax = fig.add_subplot(1, 1, 1)
    draw_top_down(ax, house, grid, cs, ep, region)
    fig.tight_layout()
    top = out / f"house_top_down_{seed}.png"
    fig.savefig(top)
    plt.close(fig)
    frame = render_start_view(house, ep, cs, 320, 240)
    fig = plt.figure(figsize=(13.0, 3.6), dpi=120)
    draw_agent_view(fig, frame, cs, title=f"house {seed}, episode {ep.episode_id}: agent view at the start "
                                          f"(target: {ep.target_name})")
    fig.tight_layout()
    view = out / f"agent_view_{seed}.png"
    fig.savefig(view)
    plt.close(fig)
    return [top, view]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(
        description="Write top-down and agent-view pictures of a generated house.")
    parser.add_argument("--seed", type=int, default=100_000, help="house seed (val split starts at 100000)")
    parser.add_argument("--out", default="docs", help="output folder")
    parser.add_argument("--category-set", default="mp3d21", choices=["mp3d21", "gibson6"])
    parser.add_argument("--episode", type=int, default=None,
                        help="episode index (default: an informative one)")
    parser.add_argument("--mode", default="paper", choices=["paper", "habitat"], help="success mode")
    args = parser.parse_args(argv)
    t = time.perf_counter()
    paths = save_house_pictures(args.seed, args.out, args.category_set, args.episode, mode=args.mode)
    for p in paths:
        print(f"wrote {p}")
    print(f"done in {time.perf_counter() - t:.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
