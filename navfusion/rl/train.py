"""navfusion-train: PPO for the exploration and identification policies (paper Sec. 3.5).

    navfusion-train                                    laptop default: 2 workers x 1 world, 40k frames
    navfusion-train preset=release                     the public release's goals, rewards, PPO
    navfusion-train collector=process collector.num_collectors=16 env=full   a many-core machine
    navfusion-train resume=outputs/train/<date>_<time>/checkpoint.pt        continue a killed run

The loop, as in TorchRL's sota PPO: the collector plays decision steps in `NavMacroEnv` →
GAE per head (each head has its own reward and critic) → both heads' ClipPPOLoss summed on
minibatches of the flattened batch, one Adam over both, gradient clipping per head, LR annealing →
`collector.update_policy_weights_()`. Frames are low-level (simulator) steps, what the paper
and the release count; a TorchRL "frame" here is a decision step.

Writes into the output directory: checkpoint.pt (every `checkpoint.every` iterations and at the
end), metrics.csv (one row per iteration), the logger's files under logs/, and prints a summary.
"""
from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # small numpy matmuls slow down a lot with threads

from collections import deque  # noqa: E402
import copy  # noqa: E402
import csv  # noqa: E402
import math  # noqa: E402
from pathlib import Path  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402

import numpy as np  # noqa: E402
import torch  # noqa: E402

with warnings.catch_warnings():
    warnings.simplefilter("ignore", DeprecationWarning)  # torchrl's import-time notices
    from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
    from torchrl.data.replay_buffers.samplers import SamplerWithoutReplacement
    from torchrl.objectives import ClipPPOLoss
    from torchrl.objectives.value import GAE
    from torchrl.record.loggers import get_logger

from navfusion.rl.checkpoint import load_checkpoint, save_checkpoint, set_rng_state  # noqa: E402
from navfusion.rl.collect import make_collector  # noqa: E402
from navfusion.rl.env import EPISODE_METRICS, HEADS, make_env, run_episodes  # noqa: E402
from navfusion.rl.networks import ModelConfig, make_heads, make_policy, value_layer  # noqa: E402
from navfusion.rl.startup import trace_startup  # noqa: E402

# Keys of the config that define a run: a resumed run must match them.
RUN_KEYS = ("env", "model", "ppo", "seed")
CSV_COLUMNS = ("iteration", "frames", "decisions", "episodes", "wall_s", "frames_per_s", "collect_s", "update_s",
               "to_device_s", "gae_s", "ppo_s", "sync_s", "ppo_steps", "lr",
               "success_recent", "spl_recent", "reward_explore", "reward_identify", "loss_explore",
               "loss_identify", "entropy_explore", "entropy_identify", "eval_success", "eval_spl",
               "eval_soft_spl", "eval_dts")


def make_losses(heads, ppo, device, shared_trunk: bool = True) -> tuple[dict, dict]:
    """Per head h: GAE (with the full critic, once per batch) and ClipPPOLoss on the nested
    keys (h, ...). With shared_trunk the loss's critic is `value_layer`, the value layer
    alone: it reads the (h, "hidden") that the actor's forward has just written into the
    same minibatch (ClipPPOLoss runs the actor before the critic), so each head's trunk runs
    once per minibatch instead of twice, with the same losses and gradients (test_rl_train
    checks both against shared_trunk=False). Minibatches must not carry a collected hidden
    (`drop_hidden`), so that a stale one can never be read: the critic then fails loudly."""
    advantages, losses = {}, {}
    for h in HEADS:
        keys = dict(value=(h, "state_value"), reward=(h, "reward"), advantage=(h, "advantage"),
                    value_target=(h, "value_target"))
        advantages[h] = GAE(gamma=ppo["gamma"], lmbda=ppo["lmbda"], value_network=heads[h]["critic"],
                            average_gae=False, device=device)
        advantages[h].set_keys(**keys)
        critic = value_layer(heads, h) if shared_trunk else heads[h]["critic"]
        losses[h] = ClipPPOLoss(heads[h]["actor"], critic, clip_epsilon=ppo["clip_epsilon"],
                                entropy_coeff=float(ppo["entropy_coeff"][h]), critic_coeff=ppo["critic_coeff"],
                                loss_critic_type=ppo["loss_critic_type"],
                                normalize_advantage=ppo["normalize_advantage"])
        losses[h].set_keys(action=(h, "action"), sample_log_prob=(h, "action_log_prob"), **keys)
    return advantages, losses


def drop_hidden(data):
    """data without the heads' hidden features (computed at collection or by GAE)."""
    return data.exclude(*[(h, "hidden") for h in HEADS])


def train(cfg) -> dict:
    """Run the training of `cfg` (the hydra config of conf/train.yaml, or a plain dict of the
    same shape) and return its summary (frames, iterations, eval metrics, paths)."""
    cfg = _plain(cfg)
    t_start = time.perf_counter()

    # ---------------------------------------------------------------- setup
    device = _device(cfg["device"])
    if cfg.get("torch_threads"):
        torch.set_num_threads(int(cfg["torch_threads"]))
    out = Path(cfg["output_dir"] or _hydra_output_dir() or "outputs/train").resolve()
    out.mkdir(parents=True, exist_ok=True)
    env_cfg, ppo = dict(cfg["env"]), cfg["ppo"]
    state = None
    if cfg.get("resume"):
        state = load_checkpoint(cfg["resume"])
        _check_same_run(state["config"], cfg, cfg["resume"])
    torch.manual_seed(cfg["seed"])
    np.random.seed(cfg["seed"])
    iteration = frames = decisions = episodes = 0
    if state is not None:
        iteration, frames, decisions, episodes = (state[k] for k in ("iteration", "frames", "decisions", "episodes"))
        # New episodes after a resume: every world starts past the episodes played so far.
        env_cfg["seed"] = int(env_cfg.get("seed", 0)) + episodes

    # ---------------------------------------------------------------- networks
    probe = make_env(env_cfg)
    heads = make_heads(probe.num_categories, probe.num_explore_actions, probe.num_identify_actions,
                       ModelConfig(**cfg["model"])).to(device)
    probe.close()
    # Collection runs the policy next to the envs (CPU); updates run on `device`.
    collect_heads = heads if device.type == "cpu" else copy.deepcopy(heads).to("cpu")
    trace_startup("trainer: starting the collector")
    collector = make_collector(cfg["collector"], env_cfg, make_policy(collect_heads))
    print(f"collector ready after {time.perf_counter() - t_start:.1f} s", file=sys.stderr, flush=True)

    # ---------------------------------------------------------------- losses
    advantages, losses = make_losses(heads, ppo, device)
    # foreach: one kernel per operation over all parameters (the default only on CUDA), the
    # same update; the per-parameter loop cost 1-4 ms more per step on a CPU (benchmarks/README.md).
    optimizer = torch.optim.Adam(heads.parameters(), lr=ppo["lr"], eps=ppo["eps"], foreach=True)
    batch = int(cfg["collector"]["decisions_per_batch"])
    buffer = TensorDictReplayBuffer(storage=LazyTensorStorage(batch, device=device),
                                    sampler=SamplerWithoutReplacement(), batch_size=int(ppo["minibatch_size"]))
    if state is not None:
        heads.load_state_dict(state["model"])
        optimizer.load_state_dict(state["optimizer"])
        set_rng_state(state["rng"])
        _sync_weights(heads, collect_heads, collector)

    # ---------------------------------------------------------------- logging
    logger = get_logger(cfg["logger"]["backend"], logger_name=str(out / "logs"),
                        experiment_name=cfg["logger"]["exp_name"])
    metrics_csv = out / "metrics.csv"
    recent = deque(maxlen=20)  # the last finished training episodes
    total = int(cfg["collector"]["total_frames"])
    bar = _progress(total, frames)
    checkpoint_path = out / "checkpoint.pt"
    eval_results: list[dict] = []
    row: dict = {}

    # ---------------------------------------------------------------- the loop
    t_iter = time.perf_counter()
    batches = iter(collector) if frames < total else iter(())  # a resumed run may be done already
    for data in batches:
        t_collected = time.perf_counter()
        nxt = data.get("next")
        new_frames = int(nxt.get("low_level_steps").sum())
        frames, decisions, iteration = frames + new_frames, decisions + data.numel(), iteration + 1
        done = nxt.get("done").squeeze(-1)
        episodes += int(done.sum())
        for i in done.nonzero().tolist():
            recent.append({k: float(nxt.get(("episode", k))[tuple(i)]) for k in EPISODE_METRICS})

        lr = ppo["lr"] * (max(0.0, 1.0 - frames / total) if ppo["anneal_lr"] else 1.0)
        for group in optimizer.param_groups:
            group["lr"] = lr
        data = data.to(device)
        t_moved = _synchronized(device)
        with torch.no_grad():  # advantages once per batch, as in CleanRL
            for h in HEADS:
                advantages[h](data)
        t_gae = _synchronized(device)
        buffer.empty()
        buffer.extend(drop_hidden(data).reshape(-1))  # see make_losses
        # Summed on the device and read once per iteration: a float() per minibatch would make
        # the CPU wait for the GPU at every step instead of queueing the next one.
        sums = {f"{k}_{h}": torch.zeros((), dtype=torch.float64, device=device) for h in HEADS
                for k in ("loss", "entropy")}
        steps = 0
        for _ in range(int(ppo["epochs"])):
            for minibatch in buffer:
                loss = 0.0
                for h in HEADS:
                    terms = losses[h](minibatch)
                    head_loss = terms["loss_objective"] + terms["loss_critic"] + terms["loss_entropy"]
                    loss = loss + head_loss
                    sums[f"loss_{h}"] += head_loss.detach()
                    sums[f"entropy_{h}"] += terms["entropy"].detach()
                optimizer.zero_grad()
                loss.backward()
                for h in HEADS:  # per head: one head's large value gradients must not shrink the other's
                    torch.nn.utils.clip_grad_norm_(heads[h].parameters(), ppo["max_grad_norm"])
                optimizer.step()
                steps += 1
        t_ppo = _synchronized(device)
        _sync_weights(heads, collect_heads, collector)

        # ------------------------------------------------------------ log, eval, checkpoint
        t_updated = time.perf_counter()
        row = {"iteration": iteration, "frames": frames, "decisions": decisions, "episodes": episodes,
               "wall_s": t_updated - t_start, "frames_per_s": new_frames / (t_updated - t_iter),
               "collect_s": t_collected - t_iter, "update_s": t_updated - t_collected,
               # the update's parts: batch to the device, GAE, the PPO steps, the weight sync
               "to_device_s": t_moved - t_collected, "gae_s": t_gae - t_moved, "ppo_s": t_ppo - t_gae,
               "sync_s": t_updated - t_ppo, "ppo_steps": steps, "lr": lr,
               "success_recent": _mean(recent, "success"), "spl_recent": _mean(recent, "spl"),
               **{f"reward_{h}": float(nxt.get((h, "reward")).mean()) for h in HEADS},
               **{k: float(v) / max(steps, 1) for k, v in sums.items()}}
        every = int(cfg["eval"]["every"])
        if every > 0 and iteration % every == 0 and int(cfg["eval"]["episodes"]) > 0:
            eval_results = evaluate(heads, env_cfg, cfg["eval"], cfg["seed"], device)
            row.update(_eval_row(eval_results))
        _log(logger, metrics_csv, row, frames)
        bar.update(new_frames)
        bar.set_postfix(fps=f"{row['frames_per_s']:.0f}", success=f"{row['success_recent']:.2f}",
                        spl=f"{row['spl_recent']:.3f}", refresh=False)
        finished = frames >= total
        if iteration % int(cfg["checkpoint"]["every"]) == 0 or finished:
            save_checkpoint(checkpoint_path, model=heads, optimizer=optimizer, config=_run_config(cfg),
                            iteration=iteration, frames=frames, decisions=decisions, episodes=episodes,
                            metrics=_numbers(row))
        t_iter = time.perf_counter()
        if finished:
            break
    bar.close()
    collector.shutdown()

    # ---------------------------------------------------------------- final evaluation
    if int(cfg["eval"]["episodes"]) > 0:
        eval_results = evaluate(heads, env_cfg, cfg["eval"], cfg["seed"], device)
        row = {**row, **_eval_row(eval_results)}
        _log(logger, metrics_csv, {"iteration": iteration, "frames": frames, "decisions": decisions,
                                   "episodes": episodes, "wall_s": time.perf_counter() - t_start,
                                   **_eval_row(eval_results)}, frames)
    save_checkpoint(checkpoint_path, model=heads, optimizer=optimizer, config=_run_config(cfg),
                    iteration=iteration, frames=frames, decisions=decisions, episodes=episodes,
                    metrics=_numbers(row))
    summary = {"iterations": iteration, "frames": frames, "decisions": decisions, "episodes": episodes,
               "wall_s": time.perf_counter() - t_start, "train_success_recent": _mean(recent, "success"),
               "train_spl_recent": _mean(recent, "spl"), "eval": _eval_row(eval_results),
               "eval_episodes": len(eval_results), "checkpoint": str(checkpoint_path),
               "metrics_csv": str(metrics_csv), "output_dir": str(out), "device": str(device)}
    print(_summary_text(summary))
    return summary


# -------------------------------------------------------------------- the parts
def evaluate(heads, env_cfg: dict, eval_cfg: dict, seed: int, device) -> list[dict]:
    """Greedy episodes on one world of the eval split (the same episodes every time). One
    torch thread meanwhile: batch-of-one forward passes are fastest on one (and up to ~50x
    slower on two when the other core is busy)."""
    world = {**env_cfg["world"], "split": eval_cfg["split"], "episodes_per_house": int(eval_cfg["episodes_per_house"])}
    env = make_env({**env_cfg, "world": world, "num_worlds": 1, "seed": int(seed)})
    was_training, threads = heads.training, torch.get_num_threads()
    heads.eval()
    torch.set_num_threads(1)
    try:
        return run_episodes(env, make_policy(heads), int(eval_cfg["episodes"]), device=device)
    finally:
        torch.set_num_threads(threads)
        heads.train(was_training)
        env.close()


def _synchronized(device: torch.device) -> float:
    """time.perf_counter() once the work queued on `device` is done (for the update's parts)."""
    if device.type == "cuda":
        torch.cuda.synchronize(device)
    return time.perf_counter()


def _sync_weights(heads, collect_heads, collector) -> None:
    if collect_heads is not heads:
        collect_heads.load_state_dict(heads.state_dict())
    collector.update_policy_weights_()


# -------------------------------------------------------------------- config and output helpers
def _plain(cfg) -> dict:
    try:
        from omegaconf import DictConfig, OmegaConf

        if isinstance(cfg, DictConfig):
            return OmegaConf.to_container(cfg, resolve=True)
    except ImportError:  # pragma: no cover - hydra-core is a dependency
        pass
    if not isinstance(cfg, dict):
        raise TypeError(f"cfg must be a hydra DictConfig or a dict, got {type(cfg).__name__}")
    return copy.deepcopy(cfg)


def _run_config(cfg: dict) -> dict:
    return {k: v for k, v in cfg.items() if k != "resume"}


def _check_same_run(saved: dict, cfg: dict, path) -> None:
    diff = [k for k in RUN_KEYS if saved.get(k) != cfg.get(k)]
    if diff:
        raise ValueError(f"resume={path}: the checkpoint was written with other {diff} settings; resume with "
                         f"the same config (saved {({k: saved.get(k) for k in diff})})")


def _device(name: str) -> torch.device:
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    try:
        return torch.device(name)
    except RuntimeError:
        raise ValueError(f"device={name!r} is not a torch device; expected 'auto', 'cpu' or 'cuda[:k]'") from None


def _hydra_output_dir() -> str | None:
    try:
        from hydra.core.hydra_config import HydraConfig

        return HydraConfig.get().runtime.output_dir if HydraConfig.initialized() else None
    except ImportError:  # pragma: no cover
        return None


def _progress(total: int, initial: int):
    from tqdm import tqdm

    return tqdm(total=total, initial=min(initial, total), unit="frame", unit_scale=True, dynamic_ncols=True,
                desc="navfusion-train", disable=None)


def _mean(rows, key: str) -> float:
    return float(np.mean([r[key] for r in rows])) if rows else math.nan


def _eval_row(results: list[dict]) -> dict:
    return {f"eval_{k}": _mean(results, k) for k in EPISODE_METRICS} if results else {}


def _numbers(row: dict) -> dict:
    return {k: float(v) for k, v in row.items() if isinstance(v, (int, float))}


def _log(logger, path: Path, row: dict, frames: int) -> None:
    if logger is not None:
        for k, v in _numbers(row).items():
            if k not in ("iteration", "frames") and math.isfinite(v):
                logger.log_scalar(k, v, step=frames)
    new = not path.exists()
    columns = CSV_COLUMNS
    if not new:  # a resumed run keeps the file's columns (an older version may have written fewer)
        with open(path, newline="") as f:
            columns = next(csv.reader(f), None) or CSV_COLUMNS
    with open(path, "a", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=columns, extrasaction="ignore")
        if new:
            writer.writeheader()
        writer.writerow({k: row.get(k, "") for k in columns})


def _summary_text(s: dict) -> str:
    ev = s["eval"]
    lines = [f"navfusion-train: {s['frames']} frames ({s['decisions']} decisions, {s['episodes']} episodes) in "
             f"{s['iterations']} iterations, {s['wall_s'] / 60:.1f} min on {s['device']}",
             f"  train (last {min(s['episodes'], 20)} episodes): success {s['train_success_recent']:.3f}, "
             f"SPL {s['train_spl_recent']:.3f}"]
    if ev:
        lines.append(f"  eval ({s['eval_episodes']} val episodes): success {ev['eval_success']:.3f}, SPL "
                     f"{ev['eval_spl']:.3f}, SoftSPL {ev['eval_soft_spl']:.3f}, DTS {ev['eval_dts']:.2f} m")
    lines += [f"  checkpoint {s['checkpoint']}", f"  metrics    {s['metrics_csv']}"]
    return "\n".join(lines)


# -------------------------------------------------------------------- entry point
def _hydra_task(cfg) -> None:
    train(cfg)


def main(argv: list[str] | None = None) -> int:
    """The `navfusion-train` command. argv: Hydra overrides (None reads sys.argv)."""
    from navfusion._conf import run_hydra

    return run_hydra(_hydra_task, "train", argv, "navfusion-train")


if __name__ == "__main__":
    sys.exit(main())
