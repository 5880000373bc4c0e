"""`navfusion-eval`: run an agent on ObjectNav episodes in parallel and report the metrics.

    navfusion-eval agent=corners split=val episodes=200 seed=0 workers=2 \\
        sim.predictor=noisy sim.renderer=embree noise=redwood out=results/corners_redwood
    navfusion-eval -m noise=none,pose,gaussian,redwood,gaussian_pose,redwood_pose   # a sweep
    navfusion-eval episodes_file=results/corners_redwood/episodes.json agent=fbe    # same episodes

The config is `conf/eval.yaml` (groups sim/, agent/, noise/). Episode k (k = 0 .. episodes-1)
is schedule entry k of the split, or entry k of `episodes_file`; its world and agent streams
are seeded by k, so the results do not depend on the number of workers. Episodes go to the
workers in runs of consecutive entries of one house (houses are cached per world), at most
about n / (4 * workers) long so that the workers finish together.

Writes into `out` (default: the Hydra run dir): episodes.jsonl (one record per episode),
episodes.json (the episodes played, loadable with `navfusion.sim.episodes.load_episodes`),
summary.json, summary.md and config.yaml; prints the table at the end.
"""
from __future__ import annotations

from collections.abc import Mapping
import concurrent.futures as futures
import copy
import logging
import math
import multiprocessing as mp
import os
from pathlib import Path
import queue as queue_module
import time

from navfusion.evaluation import report
from navfusion.evaluation.rollout import build_agent, make_world, run_episode, world_config

log = logging.getLogger(__name__)
_TOP_KEYS = ("sim", "agent", "noise", "split", "episodes", "episodes_file", "seed", "workers", "checkpoint",
             "bootstrap", "progress", "out")
# Worker threads for BLAS / OpenMP: small matmuls slow 10-60x when workers oversubscribe the cores.
_THREAD_ENV = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


# ------------------------------------------------------------------------------ config
def plain_config(cfg) -> dict:
    """A resolved plain-dict copy of an eval config (a DictConfig or a mapping)."""
    from omegaconf import DictConfig, OmegaConf
    from omegaconf.errors import MissingMandatoryValue, OmegaConfBaseException

    if isinstance(cfg, DictConfig):
        try:
            return OmegaConf.to_container(cfg, resolve=True, throw_on_missing=True)
        except MissingMandatoryValue as e:
            raise ValueError(f"the eval config leaves {e.full_key} unset (agent.name: pick a named agent, "
                             f"agent=corners, ...)") from None
        except OmegaConfBaseException as e:
            raise ValueError(f"cannot resolve the eval config: {e} (outside a Hydra run, e.g. with the "
                             f"compose API, give out=PATH)") from None
    if isinstance(cfg, Mapping):
        return copy.deepcopy(dict(cfg))
    raise TypeError(f"the eval config must be a mapping or a DictConfig, got {type(cfg).__name__}")


def _int(cfg: Mapping, key: str, low: int, allow_none: bool = False):
    v = cfg.get(key)
    if v is None and allow_none:
        return None
    if isinstance(v, bool) or not isinstance(v, int) or v < low:
        raise ValueError(f"{key} must be an int >= {low}{' or null' if allow_none else ''}, got {v!r}")
    return v


def check_config(cfg: Mapping) -> dict:
    """Validate a plain eval config; return it. Bad values raise ValueError naming them."""
    missing = [k for k in _TOP_KEYS if k not in cfg]
    if missing:
        raise ValueError(f"the eval config lacks {missing}; it needs {list(_TOP_KEYS)}")
    unknown = sorted(set(cfg) - set(_TOP_KEYS))
    if unknown:
        raise ValueError(f"unknown eval config keys {unknown}; expected {list(_TOP_KEYS)}")
    _int(cfg, "workers", 1)
    _int(cfg, "bootstrap", 0)
    _int(cfg, "episodes", 1, allow_none=True)
    if cfg["episodes"] is None and not cfg["episodes_file"]:
        raise ValueError("episodes=null plays a whole episodes_file; give episodes=N or episodes_file=PATH")
    if not cfg["out"]:
        raise ValueError("out must name an output folder")
    for group in ("sim", "agent", "noise"):
        if not isinstance(cfg[group], Mapping):
            raise ValueError(f"{group} must be a config group (a mapping), got {cfg[group]!r}")
    world_config(cfg)  # raises on unknown renderer, predictor, noise model, split, ...
    return cfg


def episode_plan(cfg: Mapping):
    """(indices, house of each index, the episode list or None) of an eval config."""
    episodes = None
    if cfg["episodes_file"]:
        from navfusion.sim.episodes import load_episodes

        episodes = load_episodes(cfg["episodes_file"])
        if not episodes:
            raise ValueError(f"episodes_file {cfg['episodes_file']!r} holds no episodes")
        n = len(episodes) if cfg["episodes"] is None else cfg["episodes"]
        if n > len(episodes):
            raise ValueError(f"episodes={n} but {cfg['episodes_file']!r} holds {len(episodes)}; "
                             f"give episodes<={len(episodes)} or episodes=null for all")
        houses = [e.house_seed for e in episodes[:n]]
    else:
        n = cfg["episodes"]
        per_house = int(cfg["sim"].get("episodes_per_house", 50))
        houses = [k // per_house for k in range(n)]  # the schedule's house of entry k
    return list(range(n)), houses, episodes


def chunks_by_house(houses: list, workers: int) -> list[list[int]]:
    """Runs of consecutive indices of one house, each at most ceil(n / (4 * workers)) long."""
    n = len(houses)
    size = max(1, math.ceil(n / (4 * workers)))
    chunks: list[list[int]] = []
    for k in range(n):
        if not chunks or len(chunks[-1]) >= size or houses[chunks[-1][-1]] != houses[k]:
            chunks.append([])
        chunks[-1].append(k)
    return chunks


# ------------------------------------------------------------------------------ workers
_WORKER: dict = {}


def _make_player(cfg: Mapping, episodes):
    world = make_world(cfg, episodes)
    agent = build_agent(cfg["agent"], world.config, seed=cfg["seed"], checkpoint=cfg["checkpoint"])
    return world, agent


def _play(world, agent, index: int) -> dict:
    try:
        return run_episode(world, agent, index)
    except Exception as e:
        raise RuntimeError(f"episode {index} failed: {type(e).__name__}: {e}") from e


def _init_worker(cfg: Mapping, episodes, progress) -> None:
    _WORKER["world"], _WORKER["agent"] = _make_player(cfg, episodes)
    _WORKER["progress"] = progress


def _run_chunk(indices: list[int]) -> list[dict]:
    out = []
    for k in indices:
        record = _play(_WORKER["world"], _WORKER["agent"], k)
        _WORKER["progress"].put((record["metrics"]["success"], record["metrics"]["spl"]))
        out.append(record)
    return out


class _Progress:
    """The tqdm bar with the running Success and SPL."""

    def __init__(self, total: int, name: str, enabled: bool):
        from tqdm import tqdm

        self.bar = tqdm(total=total, desc=f"eval {name}", unit="ep", disable=not enabled, dynamic_ncols=True)
        self.n = self.success = self.spl = 0.0

    def add(self, success: float, spl: float) -> None:
        self.n += 1
        self.success += success
        self.spl += spl
        self.bar.set_postfix_str(f"Success {100 * self.success / self.n:.1f}%  SPL {100 * self.spl / self.n:.1f}%",
                                 refresh=False)
        self.bar.update(1)

    def close(self) -> None:
        self.bar.close()


def _run_serial(cfg, episodes, chunks, bar: _Progress, player=None) -> list[dict]:
    world, agent = player or _make_player(cfg, episodes)
    records = []
    try:
        for chunk in chunks:
            for k in chunk:
                records.append(_play(world, agent, k))
                bar.add(records[-1]["metrics"]["success"], records[-1]["metrics"]["spl"])
    finally:
        world.close()
    return records


def _run_parallel(cfg, episodes, chunks, workers: int, bar: _Progress) -> list[dict]:
    ctx = mp.get_context("spawn")  # no inherited renderer / BLAS state; workers import afresh
    progress = ctx.Queue()
    saved = {k: os.environ.get(k) for k in _THREAD_ENV}
    os.environ.update({k: "1" for k in _THREAD_ENV})  # inherited by the spawned workers only
    records: list[dict] = []
    try:
        with futures.ProcessPoolExecutor(workers, mp_context=ctx, initializer=_init_worker,
                                         initargs=(cfg, episodes, progress)) as pool:
            pending = {pool.submit(_run_chunk, c) for c in chunks}
            try:
                while pending:
                    done, pending = futures.wait(pending, timeout=0.25, return_when=futures.FIRST_COMPLETED)
                    _drain(progress, bar)
                    for f in done:
                        records.extend(f.result())  # re-raises a worker's exception here
            except BaseException:
                for f in pending:  # chunks not started yet; running ones end with their chunk
                    f.cancel()
                raise
            _drain(progress, bar)
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    return records


def _drain(progress, bar: _Progress) -> None:
    while True:
        try:
            success, spl = progress.get_nowait()
        except queue_module.Empty:
            return
        bar.add(success, spl)


# ------------------------------------------------------------------------------ the run
def evaluate(cfg) -> dict:
    """Run the evaluation described by `cfg` (the eval config: a DictConfig or a mapping),
    write its files into cfg.out and return the summary document (see `report`).

    With workers > 1 the workers are spawned processes, so a script calling this must guard
    its entry point with `if __name__ == "__main__":` (the spawned workers import it)."""
    cfg = check_config(plain_config(cfg))
    indices, houses, episodes = episode_plan(cfg)
    # Build one agent and world here first: a bad agent or world config fails before any
    # worker starts; the serial path then uses them.
    player = _make_player(cfg, episodes)
    out = Path(cfg["out"])
    out.mkdir(parents=True, exist_ok=True)
    workers = cfg["workers"]
    chunks = chunks_by_house(houses, workers)
    workers = min(workers, len(chunks))
    name = cfg["agent"]["name"]
    log.info("eval %s: %d episode(s) (%s, %d house(s)), %d worker(s) -> %s", name, len(indices),
             cfg["episodes_file"] or f"split {cfg['split']}", len(set(houses)), workers, out)
    bar = _Progress(len(indices), name, bool(cfg["progress"]))
    t0 = time.perf_counter()
    try:
        if workers == 1:
            records = _run_serial(cfg, episodes, chunks, bar, player)
        else:
            player[0].close()
            del player  # the workers build their own; free this agent's maps
            records = _run_parallel(cfg, episodes, chunks, workers, bar)
    finally:
        bar.close()
    wall = time.perf_counter() - t0
    records.sort(key=lambda r: r["index"])
    if [r["index"] for r in records] != indices:
        raise RuntimeError(f"expected records of episodes {indices[0]}..{indices[-1]}, got "
                           f"{[r['index'] for r in records]}")
    _write(out, cfg, records, wall)
    doc = report.load_summary(out)
    print(f"\n{report.summary_markdown(doc)}\nwrote {out}")
    return doc


def _write(out: Path, cfg: Mapping, records: list[dict], wall: float) -> None:
    from navfusion.sim.episodes import Episode, save_episodes

    played = [Episode(**{**r["episode"], "start_position": tuple(r["episode"]["start_position"])})
              for r in records]
    save_episodes(out / report.EPISODES_LIST, played)
    report.write_episodes_jsonl(out / report.EPISODES_JSONL, records)
    report.write_summary(out, records, cfg, wall, bootstrap=cfg["bootstrap"], seed=cfg["seed"])
    try:
        from omegaconf import OmegaConf

        OmegaConf.save(OmegaConf.create(cfg), out / "config.yaml")
    except ImportError:  # pragma: no cover - hydra-core is a dependency
        pass


def _hydra_task(cfg) -> None:
    evaluate(cfg)


def main(argv: list[str] | None = None) -> int:
    """The `navfusion-eval` command. argv: Hydra overrides (and flags such as -m); None
    reads sys.argv. Configs come from `navfusion._conf.conf_dir()`."""
    from navfusion._conf import run_hydra

    return run_hydra(_hydra_task, "eval", argv, "navfusion-eval")


if __name__ == "__main__":
    raise SystemExit(main())
