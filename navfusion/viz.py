"""Episode videos and pictures: what the agent sees, maps and fuses, frame by frame.

    navfusion-video agent=corners episode=3 out=docs/episode_3.gif
    navfusion-video agent=fbe noise=redwood episode=0 out=episode_0.mp4 sim.max_steps=200

Each frame (680 x 418 px at scale 1) shows
  - the RGB view (upscaled to 320 x 240),
  - the top-down 2D map M_2D over the house: unknown white, explored light grey, obstacles
    dark grey, cells whose category value exceeds 0.85 in the category's colour; the local
    window (dashed), the trajectory (red; the true one in orange under pose noise), the
    agent, the exploration goal g_e (blue) and the target goal g_f (magenta),
  - the fused 3D point map seen obliquely from the -y side, coloured by class (argmax;
    background grey) and by consistency (max KL to the octant neighbours, inferno scale).
Panels are drawn with numpy (rasters) and Pillow (lines, text), not one matplotlib figure
per frame. Frames are kept at steps 0, every, 2 * every, ... and at the end, so an episode of
T steps gives ceil(T / every) + 1 frames. Writes a GIF (Pillow) or an mp4 (OpenCV; GIF when
cv2 is missing), a still PNG of the last frame and, optionally, the final point map as PLY.
The config is `conf/video.yaml` (the sim/, agent/, noise/ groups of navfusion-eval).
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
import math
from pathlib import Path
import warnings

import numpy as np

from navfusion.palette import class_colors, heat_colors

UNKNOWN = (255, 255, 255)
EXPLORED = (226, 226, 226)
OBSTACLE = (96, 96, 96)
BACKGROUND_POINT = (175, 175, 175)
PATH = (214, 39, 40)
TRUE_PATH = (255, 150, 0)
GOAL_E = (31, 90, 220)
GOAL_F = (230, 0, 200)
PANEL_BG = (246, 246, 246)
CATEGORY_SHOWN = 0.85         # map cells with a category value above this (fixed2d's tau) are coloured
CONSISTENCY_VMAX = 2.0        # nats; KL above it saturates the heat colours
ACTIONS = ("STOP", "MOVE_FORWARD", "TURN_LEFT", "TURN_RIGHT")
# Layout at scale 1, pixels.
RGB_SIZE = (320, 240)
CLOUD_SIZE = (160, 120)
MAP_SIZE = (360, 360)
HEADER_H, LEGEND_H = 22, 36


def category_palette(num_categories: int) -> np.ndarray:
    """(M + 1, 3) uint8: the M category colours (navfusion.palette) and grey for background."""
    return np.vstack([class_colors(num_categories), np.array(BACKGROUND_POINT, np.uint8)])


def _font(size: int):
    from PIL import ImageFont

    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # Pillow < 10.1: a fixed bitmap font
        return ImageFont.load_default()


def resize_nearest(img: np.ndarray, height: int, width: int) -> np.ndarray:
    """(height, width, ...) nearest-neighbour resize of an (h, w, ...) image."""
    if height < 1 or width < 1:
        raise ValueError(f"resize target must be at least 1 x 1 px, got {height} x {width}")
    rows = np.minimum((np.arange(height) + 0.5) * img.shape[0] / height, img.shape[0] - 1).astype(np.intp)
    cols = np.minimum((np.arange(width) + 0.5) * img.shape[1] / width, img.shape[1] - 1).astype(np.intp)
    return img[rows[:, None], cols[None, :]]


# ---------------------------------------------------------------------------- 2D map panel
@dataclass(frozen=True)
class MapCrop:
    """The part of the full 2D map a panel shows: rows r0:r1, cols c0:c1, drawn at `scale`
    panel pixels per cell, +y (rows) up, centred in a panel of `size` (width, height)."""

    r0: int
    r1: int
    c0: int
    c1: int
    scale: float
    size: tuple[int, int]

    @property
    def offset(self) -> tuple[float, float]:
        w, h = self.size
        return ((w - (self.c1 - self.c0) * self.scale) / 2, (h - (self.r1 - self.r0) * self.scale) / 2)

    def to_pixels(self, rc: np.ndarray) -> np.ndarray:
        """(N, 2) continuous map (row, col) -> (N, 2) panel (x, y) pixels."""
        rc = np.asarray(rc, np.float64).reshape(-1, 2)
        ox, oy = self.offset
        x = ox + (rc[:, 1] - self.c0 + 0.5) * self.scale
        y = oy + (self.r1 - 1 - rc[:, 0] + 0.5) * self.scale
        return np.stack([x, y], axis=1)


def house_extent(house, episode_to_world: np.ndarray, margin_m: float = 0.5) -> tuple[float, float, float, float]:
    """(xmin, ymin, xmax, ymax) of the house's rooms in the episode frame, metres."""
    rects = np.array([r.rect for r in house.rooms], np.float64)
    corners = np.concatenate([rects[:, [0, 1]], rects[:, [2, 1]], rects[:, [0, 3]], rects[:, [2, 3]]])
    R, t = episode_to_world[:2, :2], episode_to_world[:2, 3]
    local = (corners - t) @ R  # world -> episode frame (R is a rotation)
    lo, hi = local.min(axis=0) - margin_m, local.max(axis=0) + margin_m
    return float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])


def map_crop(semantic_map, extent, size=MAP_SIZE) -> MapCrop:
    """The MapCrop of episode-frame `extent` (xmin, ymin, xmax, ymax) fitted into `size`."""
    (r0, c0), (r1, c1) = semantic_map.cell_index(np.array([[extent[0], extent[1]], [extent[2], extent[3]]]))
    R, C = semantic_map.shape
    r0, c0 = max(int(r0), 0), max(int(c0), 0)
    r1, c1 = min(int(r1) + 1, R), min(int(c1) + 1, C)
    if r1 <= r0 or c1 <= c0:
        raise ValueError(f"extent {extent} does not overlap the 2D map")
    scale = min(size[0] / (c1 - c0), size[1] / (r1 - r0))
    return MapCrop(r0, r1, c0, c1, scale, tuple(size))


def map_raster(full: np.ndarray, crop: MapCrop, palette: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8 panel of the map channels `full` (2 + M, R, C) inside `crop`.

    A panel pixel covering several cells shows the most telling of them (a category, then an
    obstacle, then explored, then unknown), so that thin walls survive the downscaling."""
    sub = full[:, crop.r0:crop.r1, crop.c0:crop.c1]
    M = sub.shape[0] - 2
    # Labels in priority order: 0 unknown, 1 explored, 2 obstacle, 3 + c category c.
    label = (sub[1] > 0).astype(np.int16)
    # Obstacles are one 5 cm cell thin; drawn a cell thicker so that walls read as lines.
    from scipy import ndimage

    label[ndimage.binary_dilation(sub[0] > 0)] = 2
    cats = sub[2:]
    best = cats.argmax(axis=0)
    shown = np.take_along_axis(cats, best[None], 0)[0] > CATEGORY_SHOWN
    label[shown] = 3 + best[shown]
    label = label[::-1]  # rows grow with y: +y up on screen
    h = max(1, int(round((crop.r1 - crop.r0) * crop.scale)))
    w = max(1, int(round((crop.c1 - crop.c0) * crop.scale)))
    if crop.scale < 1.0:  # several cells per pixel: keep the highest label
        rows = np.minimum((np.arange(label.shape[0]) * crop.scale).astype(np.intp), h - 1)
        cols = np.minimum((np.arange(label.shape[1]) * crop.scale).astype(np.intp), w - 1)
        pooled = np.zeros((h, w), np.int16)
        np.maximum.at(pooled, (rows[:, None], cols[None, :]), label)
        label = pooled
    else:
        label = resize_nearest(label, h, w)
    colors = np.vstack([np.array([UNKNOWN, EXPLORED, OBSTACLE], np.uint8), palette[:M]])
    panel = np.empty((crop.size[1], crop.size[0], 3), np.uint8)
    panel[:] = PANEL_BG
    ox, oy = (int(round(v)) for v in crop.offset)
    panel[oy:oy + h, ox:ox + w] = colors[label][:crop.size[1] - oy, :crop.size[0] - ox]
    return panel


# ---------------------------------------------------------------------------- 3D point panels
@dataclass(frozen=True)
class CloudView:
    """Orthographic view from the -y side, `elevation_deg` above the horizon: screen x = x,
    screen up = y sin(e) + z cos(e); depth (away from the viewer) = y cos(e) - z sin(e).
    Fitted once per episode to the house so that the view does not jump."""

    x0: float
    up0: float
    scale: float          # pixels per metre
    size: tuple[int, int]
    elevation_deg: float = 55.0
    z_max: float = 2.2    # points above are dropped (the ceiling would hide the rooms)

    @classmethod
    def fit(cls, extent, z_max: float, size=CLOUD_SIZE, elevation_deg: float = 55.0) -> "CloudView":
        e = math.radians(elevation_deg)
        xs = [extent[0], extent[2]]
        ups = [y * math.sin(e) + z * math.cos(e) for y in (extent[1], extent[3]) for z in (0.0, z_max)]
        scale = min(size[0] / (xs[1] - xs[0]), size[1] / (max(ups) - min(ups)))
        pad_x = (size[0] / scale - (xs[1] - xs[0])) / 2
        pad_up = (size[1] / scale - (max(ups) - min(ups))) / 2
        return cls(xs[0] - pad_x, min(ups) - pad_up, scale, tuple(size), elevation_deg, z_max)

    def project(self, xyz: np.ndarray):
        """(pixel index (N,) int64 into the H*W panel, depth (N,), kept mask (N,))."""
        e = math.radians(self.elevation_deg)
        x, y, z = xyz[:, 0], xyz[:, 1], xyz[:, 2]
        u = (x - self.x0) * self.scale
        v = self.size[1] - (y * math.sin(e) + z * math.cos(e) - self.up0) * self.scale
        iu, iv = np.floor(u).astype(np.int64), np.floor(v).astype(np.int64)
        keep = (iu >= 0) & (iu < self.size[0]) & (iv >= 0) & (iv < self.size[1]) & (z <= self.z_max)
        return iv * self.size[0] + iu, y * math.cos(e) - z * math.sin(e), keep


def nearest_points(pixel: np.ndarray, depth: np.ndarray, keep: np.ndarray, size, splat: int = 2):
    """Z-buffer: (pixels, point index) of the nearest point at every covered pixel, each point
    covering a splat x splat block (so sparse clouds read as surfaces)."""
    W, H = size
    idx = np.flatnonzero(keep)
    pix, d = pixel[idx], depth[idx]
    cand_pix, cand_idx, cand_d = [], [], []
    for dv in range(splat):
        for du in range(splat):
            u, v = pix % W + du, pix // W + dv
            ok = (u < W) & (v < H)
            cand_pix.append((v * W + u)[ok])
            cand_idx.append(idx[ok])
            cand_d.append(d[ok])
    cp, ci, cd = (np.concatenate(a) for a in (cand_pix, cand_idx, cand_d))
    order = np.lexsort((cd, cp))  # by pixel, nearest first
    cp, ci = cp[order], ci[order]
    first = np.ones(len(cp), bool)
    first[1:] = cp[1:] != cp[:-1]
    return cp[first], ci[first]


def cloud_panels(positions, probs, consistency, view: CloudView, palette: np.ndarray):
    """Two (H, W, 3) uint8 panels of the point map: by class and by consistency, shaded by
    height (darker low) so the oblique view reads in depth."""
    W, H = view.size
    by_class = np.empty((H * W, 3), np.uint8)
    by_class[:] = PANEL_BG
    by_kl = by_class.copy()
    if len(positions):
        pixel, depth, keep = view.project(positions)
        pix, idx = nearest_points(pixel, depth, keep, view.size)
        shade = (0.7 + 0.3 * np.clip(positions[idx, 2] / view.z_max, 0, 1))[:, None]
        by_class[pix] = (palette[np.argmax(probs[idx], axis=1)] * shade).astype(np.uint8)
        by_kl[pix] = (heat_colors(consistency[idx], CONSISTENCY_VMAX) * shade).astype(np.uint8)
    return by_class.reshape(H, W, 3), by_kl.reshape(H, W, 3)


# ---------------------------------------------------------------------------- frames
class FrameRecorder:
    """Collects the frames of one episode; pass `on_act` / `on_end` to `run_episode`.

    world: the ObjectNavWorld playing it (reset already); pipeline: the agent's
    ObjectNavAgent; every: keep the frame of every `every`-th step; scale: frame size factor;
    extent: (xmin, ymin, xmax, ymax) episode-frame metres the panels show (default: the house).
    """

    def __init__(self, world, pipeline, agent_name: str, every: int = 2, scale: float = 1.0, extent=None):
        if isinstance(every, bool) or not isinstance(every, int) or every < 1:
            raise ValueError(f"every must be an int >= 1, got {every!r}")
        if not (isinstance(scale, (int, float)) and 0.1 <= scale <= 4.0):
            raise ValueError(f"scale must lie in [0.1, 4], got {scale!r}")
        self.world, self.pipe, self.agent_name = world, pipeline, agent_name
        self.every, self.scale = every, float(scale)
        self.frames: list[np.ndarray] = []
        self.path: list[np.ndarray] = []
        self.true_path: list[np.ndarray] = []
        cs = world.category_set
        self.names = cs.names
        self.palette = category_palette(cs.num_categories)
        if extent is None:
            extent = house_extent(world.house, world.episode_to_world)
        self.crop = map_crop(pipeline.map, extent)
        self.view = CloudView.fit(extent, min(2.2, world.house.ceiling_height - 0.2))
        self.fonts = (_font(12), _font(10))

    def _track(self, obs: dict) -> None:
        from navfusion.sim.motion import relative_pose

        self.path.append(np.asarray(obs["pose"][:2], np.float64))
        self.heading = float(obs["pose"][2])
        self.true_path.append(relative_pose(self.world.start_pose, self.world.true_pose)[:2])

    def on_act(self, step: int, obs: dict, action: int) -> None:
        self._track(obs)
        if step % self.every == 0:
            self.frames.append(self.frame(obs, step, f"{ACTIONS[action]}"))

    def on_end(self, obs: dict, info: dict) -> None:
        self._track(obs)
        m = info["metrics"]
        verdict = "SUCCESS" if m["success"] else "FAILED"
        self.frames.append(self.frame(obs, int(obs["step"]),
                                      f"{verdict}  SPL {100 * m['spl']:.0f}%  DTS {m['dts']:.2f} m", final=True))

    def frame(self, obs: dict, step: int, status: str, final: bool = False) -> np.ndarray:
        """(H, W, 3) uint8 frame of the current state."""
        from PIL import Image, ImageDraw

        pipe = self.pipe
        W = RGB_SIZE[0] + MAP_SIZE[0]
        H = HEADER_H + MAP_SIZE[1] + LEGEND_H
        canvas = np.empty((H, W, 3), np.uint8)
        canvas[:] = 255
        y0 = HEADER_H
        canvas[y0:y0 + RGB_SIZE[1], :RGB_SIZE[0]] = resize_nearest(obs["rgb"], RGB_SIZE[1], RGB_SIZE[0])
        cls, kl = cloud_panels(pipe.point_map.positions, pipe.point_map.probs, pipe.point_map.consistency,
                               self.view, self.palette)
        yc = y0 + RGB_SIZE[1]
        canvas[yc:yc + CLOUD_SIZE[1], :CLOUD_SIZE[0]] = cls
        canvas[yc:yc + CLOUD_SIZE[1], CLOUD_SIZE[0]:2 * CLOUD_SIZE[0]] = kl
        panel = Image.fromarray(map_raster(pipe.map.full, self.crop, self.palette))
        self._draw_map_overlay(ImageDraw.Draw(panel), final)  # drawn on the panel: clipped to it
        canvas[y0:y0 + MAP_SIZE[1], RGB_SIZE[0]:] = np.asarray(panel)
        img = Image.fromarray(canvas)
        draw = ImageDraw.Draw(img)
        big, small = self.fonts
        ep = self.world.episode
        draw.text((4, 4), f"{ep.episode_id}  find: {ep.target_name}  step {step}  agent {self.agent_name}",
                  fill=(0, 0, 0), font=big)
        draw.text((W - 4, 4), status, fill=(0, 110, 0) if status.startswith("SUCCESS") else (0, 0, 0),
                  font=big, anchor="ra")
        for xy, title in (((2, yc + 1), "3D map: class"),
                          ((CLOUD_SIZE[0] + 2, yc + 1), f"consistency: KL 0-{CONSISTENCY_VMAX:g} nats"),
                          ((RGB_SIZE[0] + 3, y0 + 2), "2D map")):
            draw.rectangle(draw.textbbox(xy, title, font=small), fill=PANEL_BG)  # legible over points
            draw.text(xy, title, fill=(0, 0, 0), font=small)
        draw.line([(RGB_SIZE[0], y0), (RGB_SIZE[0], y0 + MAP_SIZE[1])], fill=(200, 200, 200))
        draw.line([(CLOUD_SIZE[0], yc), (CLOUD_SIZE[0], yc + CLOUD_SIZE[1])], fill=(200, 200, 200))
        self._draw_legend(draw, y0 + MAP_SIZE[1] + 2)
        frame = np.asarray(img)
        if self.scale != 1.0:
            frame = resize_nearest(frame, int(round(H * self.scale)), int(round(W * self.scale)))
        return frame

    def _draw_map_overlay(self, draw, final: bool) -> None:
        pipe, crop = self.pipe, self.crop

        def px(xy) -> list[tuple[float, float]]:
            p = crop.to_pixels(pipe.map.world_to_cell(np.asarray(xy, np.float64).reshape(-1, 2)))
            return [(float(a), float(b)) for a, b in p]

        r_loc, c_loc = pipe.local_origin()
        L = pipe.local_size
        corners = crop.to_pixels(np.array([[r_loc - 0.5, c_loc - 0.5], [r_loc + L - 0.5, c_loc + L - 0.5]]))
        (xa, yb), (xb, ya) = corners
        _dashed_rect(draw, (xa, ya, xb, yb), (150, 150, 150))
        if len(pipe.goal_f):
            for x, y in crop.to_pixels(pipe.goal_f):
                draw.rectangle([x - 1.5, y - 1.5, x + 1.5, y + 1.5], fill=GOAL_F)
        if pipe.goal_e is not None and len(pipe.goal_e) and not len(pipe.goal_f):
            for x, y in crop.to_pixels(pipe.goal_e[:1]):
                draw.ellipse([x - 5, y - 5, x + 5, y + 5], fill=GOAL_E, outline=(255, 255, 255))
        if self.world.config.pose_noise and len(self.true_path) > 1:
            draw.line(px(np.array(self.true_path)), fill=TRUE_PATH, width=1)
        if len(self.path) > 1:
            draw.line(px(np.array(self.path)), fill=PATH, width=2)
        (x, y), = px(self.path[-1])
        h = self.heading
        draw.ellipse([x - 4, y - 4, x + 4, y + 4], fill=PATH if not final else (0, 0, 0))
        draw.line([(x, y), (x + 9 * math.cos(h), y - 9 * math.sin(h))], fill=(0, 0, 0), width=2)

    def _draw_legend(self, draw, y: int) -> None:
        big, small = self.fonts
        x = 4
        items = [(GOAL_E, "g_e exploration goal"), (GOAL_F, "g_f target goal"), (PATH, "path"),
                 (OBSTACLE, "obstacle"), (EXPLORED, "explored")]
        if self.world.config.pose_noise:
            items.insert(3, (TRUE_PATH, "true path"))
        for color, label in items:
            x = _swatch(draw, x, y, color, label, small)
        target = self.world.episode.target_category
        probs = self.pipe.point_map.probs
        counts = np.bincount(np.argmax(probs, axis=1), minlength=len(self.palette)) if len(probs) else []
        seen = [c for c in range(len(self.palette) - 1) if len(counts) and counts[c] >= 30 and c != target]
        x = 4
        for c in [target] + sorted(seen, key=lambda c: -counts[c]):
            label = f"{self.names[c]} (target)" if c == target else self.names[c]
            if x + 23 + draw.textlength(label, font=small) > RGB_SIZE[0] + MAP_SIZE[0]:
                break
            x = _swatch(draw, x, y + 16, tuple(int(v) for v in self.palette[c]), label, small)


def _swatch(draw, x: int, y: int, color, label: str, font) -> int:
    draw.rectangle([x, y + 2, x + 9, y + 11], fill=tuple(color), outline=(80, 80, 80))
    draw.text((x + 13, y + 1), label, fill=(0, 0, 0), font=font)
    return x + 13 + int(draw.textlength(label, font=font)) + 10


def _dashed_rect(draw, box, color, dash: float = 4.0) -> None:
    x0, y0, x1, y1 = box
    for (a, b), (c, d) in (((x0, y0), (x1, y0)), ((x1, y0), (x1, y1)), ((x1, y1), (x0, y1)), ((x0, y1), (x0, y0))):
        n = max(1, int(math.hypot(c - a, d - b) / dash))
        for i in range(0, n, 2):
            t0, t1 = i / n, min(1.0, (i + 1) / n)
            draw.line([(a + (c - a) * t0, b + (d - b) * t0), (a + (c - a) * t1, b + (d - b) * t1)], fill=color)


# ---------------------------------------------------------------------------- files
def write_video(path, frames: list[np.ndarray], fps: float = 8.0) -> Path:
    """Write (H, W, 3) uint8 frames as .gif (Pillow) or .mp4 (OpenCV, or a GIF beside it when
    cv2 is missing). Returns the path written."""
    path = Path(path)
    if not frames:
        raise ValueError("no frames to write")
    if not (isinstance(fps, (int, float)) and 0 < fps <= 60):
        raise ValueError(f"fps must lie in (0, 60], got {fps!r}")
    shape = frames[0].shape
    for i, f in enumerate(frames):
        if f.shape != shape or f.dtype != np.uint8 or f.ndim != 3 or f.shape[2] != 3:
            raise ValueError(f"frame {i} must be (H, W, 3) uint8 like frame 0 {shape}, got {f.shape} {f.dtype}")
    suffix = path.suffix.lower()
    if suffix not in (".gif", ".mp4"):
        raise ValueError(f"video path must end with .gif or .mp4, got {str(path)!r}")
    path.parent.mkdir(parents=True, exist_ok=True)
    if suffix == ".mp4":
        try:
            import cv2
        except ImportError:
            path = path.with_suffix(".gif")
            warnings.warn(f"OpenCV (cv2) is not installed; writing a GIF instead: {path}")
        else:
            writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), float(fps), (shape[1], shape[0]))
            if not writer.isOpened():
                raise RuntimeError(f"OpenCV cannot write {str(path)!r} (no mp4v encoder?)")
            for f in frames:
                writer.write(np.ascontiguousarray(f[:, :, ::-1]))  # OpenCV wants BGR
            writer.release()
            return path
    from PIL import Image

    # Flat panels: an adaptive palette per frame without dithering keeps the GIF small and crisp.
    images = [Image.fromarray(f).quantize(colors=255, method=Image.Quantize.FASTOCTREE, dither=Image.Dither.NONE)
              for f in frames]
    images[0].save(path, save_all=True, append_images=images[1:], duration=int(round(1000 / fps)), loop=0,
                   optimize=False)
    return path


def count_frames(path) -> int:
    """Number of frames in a GIF or mp4 written by `write_video`."""
    path = Path(path)
    if path.suffix.lower() == ".gif":
        from PIL import Image

        with Image.open(path) as im:
            return int(im.n_frames)
    import cv2

    cap = cv2.VideoCapture(str(path))
    n = 0
    while cap.read()[0]:
        n += 1
    cap.release()
    return n


def record_episode(world, agent, index: int, agent_name: str = "", every: int = 2, scale: float = 1.0,
                   fit: str = "explored"):
    """Play episode `index` with pictures. Returns (frames, record) with the record of
    `navfusion.evaluation.rollout.run_episode`.

    fit: "explored" plays the episode twice (it is deterministic) so that the map and point
    panels frame the area the episode explores; "house" frames the whole house at once.
    """
    from navfusion.evaluation.rollout import pipeline_of, run_episode

    if fit not in ("explored", "house"):
        raise ValueError(f"fit must be 'explored' or 'house', got {fit!r}")
    pipe = pipeline_of(agent)
    extent = None
    if fit == "explored":
        first = run_episode(world, agent, index)
        extent = explored_extent(pipe.map)
    holder: dict = {}

    def on_act(step, obs, action):
        if "rec" not in holder:  # the house is known once the world has reset
            holder["rec"] = FrameRecorder(world, pipe, agent_name, every, scale, extent)
        holder["rec"].on_act(step, obs, action)

    def on_end(obs, info):
        holder["rec"].on_end(obs, info)

    record = run_episode(world, agent, index, on_act=on_act, on_end=on_end)
    if fit == "explored" and first["metrics"] != record["metrics"]:
        warnings.warn(f"episode {index} did not replay identically: {first['metrics']} vs {record['metrics']}")
    return holder["rec"].frames, record


def explored_extent(semantic_map, margin_m: float = 0.6) -> tuple[float, float, float, float]:
    """(xmin, ymin, xmax, ymax) episode-frame metres of the cells the map has written."""
    bounds = semantic_map.known_bounds()
    if bounds is None:
        raise ValueError("the 2D map is empty: nothing explored to frame")
    r0, r1, c0, c1 = bounds
    (x0, y0), (x1, y1) = semantic_map.cell_to_world(np.array([[r0, c0], [r1 - 1, c1 - 1]]))
    return x0 - margin_m, y0 - margin_m, x1 + margin_m, y1 + margin_m


def make_video(cfg: Mapping) -> dict:
    """Run the episode of a video config (conf/video.yaml as a mapping); write the video, the
    still PNG and the PLY. Returns the episode record plus "video", "png", "ply", "frames"."""
    from navfusion.evaluation.rollout import build_agent, make_world, pipeline_of

    for key, low in (("episode", 0), ("every", 1)):
        v = cfg.get(key)
        if isinstance(v, bool) or not isinstance(v, int) or v < low:
            raise ValueError(f"{key} must be an int >= {low}, got {v!r}")
    out = Path(str(cfg["out"]))
    if out.suffix.lower() not in (".gif", ".mp4"):
        raise ValueError(f"out must end with .gif or .mp4, got {str(out)!r}")
    scale, fps, fit = cfg.get("scale", 1.0), cfg.get("fps", 8), cfg.get("fit", "explored")
    if isinstance(scale, bool) or not isinstance(scale, (int, float)) or not 0.1 <= scale <= 4.0:
        raise ValueError(f"scale must lie in [0.1, 4], got {scale!r}")
    if isinstance(fps, bool) or not isinstance(fps, (int, float)) or not 0 < fps <= 60:
        raise ValueError(f"fps must lie in (0, 60], got {fps!r}")
    if fit not in ("explored", "house"):
        raise ValueError(f"fit must be 'explored' or 'house', got {fit!r}")
    episodes = None
    if cfg.get("episodes_file"):
        from navfusion.sim.episodes import load_episodes

        episodes = load_episodes(cfg["episodes_file"])
    world = make_world(cfg, episodes)
    agent = build_agent(cfg["agent"], world.config, seed=cfg["seed"], checkpoint=cfg.get("checkpoint"))
    try:
        frames, record = record_episode(world, agent, cfg["episode"], cfg["agent"]["name"], cfg["every"],
                                        float(scale), fit)
    finally:
        world.close()
    video = write_video(out, frames, float(fps))
    from PIL import Image

    png = out.with_suffix(".png")
    Image.fromarray(frames[-1]).save(png, optimize=True)
    ply = None
    if cfg.get("ply", True):
        ply = out.with_suffix(".ply")
        pipe = pipeline_of(agent)
        pipe.point_map.export_ply(ply, palette=category_palette(world.category_set.num_categories))
    return {**record, "video": str(video), "png": str(png), "ply": None if ply is None else str(ply),
            "frames": len(frames)}


def _hydra_task(cfg) -> None:
    from navfusion.evaluation.run import plain_config

    result = make_video(plain_config(cfg))
    m = result["metrics"]
    print(f"episode {result['index']} ({result['episode_id']}, find {result['category']}): "
          f"success {m['success']:.0f}, SPL {m['spl']:.3f}, DTS {m['dts']:.2f} m, {result['steps']} steps; "
          f"{result['frames']} frames -> {result['video']}, {result['png']}"
          + (f", {result['ply']}" if result["ply"] else ""))


def main(argv: list[str] | None = None) -> int:
    """The `navfusion-video` command (Hydra overrides in argv, or sys.argv)."""
    from navfusion._conf import run_hydra

    return run_hydra(_hydra_task, "video", argv, "navfusion-video")


if __name__ == "__main__":
    raise SystemExit(main())
