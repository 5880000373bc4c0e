"""Tests of navfusion.viz: frames of a short episode, the video writers and their frame counts,
the z-buffer of the point panels against brute force, the 2D map raster, and the command."""
from __future__ import annotations

import math
import sys

import numpy as np
import pytest
from hydra import compose, initialize_config_dir

from navfusion._conf import conf_dir
from navfusion.evaluation.rollout import build_agent, make_world
from navfusion.evaluation.run import plain_config
from navfusion.viz import (EXPLORED, OBSTACLE, UNKNOWN, CloudView, MapCrop, category_palette, count_frames,
                           main, map_raster, nearest_points, record_episode, resize_nearest, write_video)

SMALL = ["sim.width=64", "sim.height=48", "sim.episodes_per_house=2", "agent.config.full_size_m=12.0"]


def video_config(overrides) -> dict:
    with initialize_config_dir(config_dir=str(conf_dir("video.yaml")), version_base=None):
        return plain_config(compose("video", overrides=list(overrides)))


@pytest.fixture(scope="module")
def short_episode():
    cfg = video_config([*SMALL, "sim.max_steps=13"])
    world = make_world(cfg)
    agent = build_agent(cfg["agent"], world.config)
    frames, record = record_episode(world, agent, 0, "corners", every=5, fit="explored")
    yield frames, record, agent
    world.close()


def test_frame_count_follows_every(short_episode):
    frames, record, _ = short_episode
    T = record["steps"]
    assert 1 <= T <= 13
    assert len(frames) == math.ceil(T / 5) + 1
    shape = frames[0].shape
    assert shape[2] == 3 and all(f.shape == shape and f.dtype == np.uint8 for f in frames)
    assert not np.array_equal(frames[0], frames[-1])  # the map and the view change


def test_gif_and_mp4_hold_every_frame(short_episode, tmp_path):
    frames = short_episode[0]
    gif = write_video(tmp_path / "e.gif", frames, fps=5)
    assert gif.suffix == ".gif" and count_frames(gif) == len(frames)
    pytest.importorskip("cv2")
    mp4 = write_video(tmp_path / "e.mp4", frames, fps=5)
    assert mp4.suffix == ".mp4" and count_frames(mp4) == len(frames)


def test_mp4_falls_back_to_gif_without_cv2(short_episode, tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "cv2", None)  # import cv2 -> ImportError
    with pytest.warns(UserWarning, match="GIF instead"):
        path = write_video(tmp_path / "e.mp4", short_episode[0][:2])
    assert path.suffix == ".gif" and path.is_file() and count_frames(path) == 2


@pytest.mark.parametrize("frames, kwargs, match", [
    ([], {}, "no frames"),
    ([np.zeros((4, 4, 3), np.float32)], {}, "uint8"),
    ([np.zeros((4, 4, 3), np.uint8), np.zeros((4, 5, 3), np.uint8)], {}, "frame 1"),
    ([np.zeros((4, 4, 3), np.uint8)], {"fps": 0}, "fps"),
])
def test_write_video_rejects_bad_input(tmp_path, frames, kwargs, match):
    with pytest.raises(ValueError, match=match):
        write_video(tmp_path / "x.gif", frames, **kwargs)


def test_write_video_rejects_unknown_format(tmp_path):
    with pytest.raises(ValueError, match=".gif or .mp4"):
        write_video(tmp_path / "x.avi", [np.zeros((4, 4, 3), np.uint8)])


def test_point_panel_zbuffer_matches_brute_force():
    rng = np.random.default_rng(3)
    view = CloudView.fit((-2.0, -2.0, 2.0, 2.0), z_max=2.0, size=(40, 30))
    xyz = rng.uniform([-2, -2, 0], [2, 2, 2.5], size=(3000, 3))
    pixel, depth, keep = view.project(xyz)
    pix, idx = nearest_points(pixel, depth, keep, view.size, splat=2)
    W, H = view.size
    best = {}
    for i in np.flatnonzero(keep):
        u0, v0 = pixel[i] % W, pixel[i] // W
        for dv in range(2):
            for du in range(2):
                u, v = u0 + du, v0 + dv
                if u < W and v < H:
                    p = v * W + u
                    if p not in best or depth[i] < depth[best[p]]:
                        best[p] = i
    assert dict(zip(pix.tolist(), idx.tolist())) == best
    assert not keep[xyz[:, 2] > 2.0].any()  # above z_max (the ceiling) never drawn


def test_map_raster_colours_and_keeps_thin_walls():
    full = np.zeros((5, 80, 80), np.float32)
    full[1, 10:70, 10:70] = 1          # explored
    full[0, 40, 10:70] = 1             # a one-cell wall along a row
    full[2 + 2, 20:24, 20:24] = 0.9    # category 2, above the display threshold
    full[2 + 0, 50:54, 50:54] = 0.3      # category 0, below it
    palette = category_palette(3)
    crop = MapCrop(0, 80, 0, 80, scale=0.5, size=(40, 40))  # 2 x 2 cells per pixel
    img = map_raster(full, crop, palette)
    assert img.shape == (40, 40, 3)
    # row r of the map is panel row (80 - 1 - r) * 0.5: +y up
    assert tuple(img[39 - 20, 30]) == OBSTACLE  # the wall survives the downscaling
    assert tuple(img[39 - 11, 11]) == tuple(palette[2])
    assert tuple(img[39 - 26, 26]) == EXPLORED
    assert tuple(img[1, 1]) == UNKNOWN


def test_resize_nearest():
    img = np.arange(12).reshape(3, 4)
    assert np.array_equal(resize_nearest(img, 6, 8), np.repeat(np.repeat(img, 2, 0), 2, 1))
    with pytest.raises(ValueError, match="at least 1 x 1"):
        resize_nearest(img, 0, 4)


def test_video_command_writes_gif_png_and_ply(tmp_path, capsys):
    out = tmp_path / "episode_1.gif"
    main([*SMALL, "episode=1", "sim.max_steps=8", "every=4", f"out={out}"])
    said = capsys.readouterr().out
    assert "frames" in said and out.is_file() and out.with_suffix(".png").is_file()
    n = count_frames(out)
    assert n == int(said.split(" frames")[0].rsplit(" ", 1)[1])
    header = out.with_suffix(".ply").read_bytes().split(b"end_header\n")[0].decode()
    assert "element vertex" in header and int(header.split("element vertex ")[1].split()[0]) > 0


@pytest.mark.parametrize("overrides, match", [
    (["every=0"], "every"), (["episode=-1"], "episode"), (["out=x.avi"], ".gif or .mp4"),
    (["scale=0"], "scale"), (["fit=room"], "fit"),
])
def test_video_config_errors(overrides, match):
    from navfusion.viz import make_video

    with pytest.raises(ValueError, match=match):
        make_video(video_config([*SMALL, "sim.max_steps=3", *overrides]))
