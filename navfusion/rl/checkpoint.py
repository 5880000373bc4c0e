"""Training checkpoints: both policies, the optimiser, the run's config and where it stood.

A checkpoint is one `torch.save` file (read back with `weights_only=True`, so loading runs no
pickled code) holding a dict:

    format      "navfusion-ppo-1"
    model       state dict of the two heads (`navfusion.rl.networks.make_heads`)
    optimizer   state dict of the Adam over both heads
    config      the resolved training config (plain dict: env, model, ppo, ...)
    iteration   training iterations done; frames: low-level frames collected;
    decisions   decision steps collected; episodes: episodes finished
    rng         torch, numpy and python RNG states
    metrics     the last logged values (float per name)

Files are written to a temporary name and renamed, so a run killed while saving leaves the
previous checkpoint intact.

`export_policy(checkpoint, out)` writes the policies alone (format "navfusion-policy-1": the
same dict without the optimiser and RNG states, about a third of the size): enough for
`navfusion-eval agent=learned checkpoint=...`, not for `resume=`. From the shell:
`python -m navfusion.rl.checkpoint CHECKPOINT OUT`.
"""
from __future__ import annotations

import os
from pathlib import Path
import random
import zipfile

import numpy as np
import torch

FORMAT = "navfusion-ppo-1"
POLICY_FORMAT = "navfusion-policy-1"
POLICY_REQUIRED = ("format", "model", "config", "iteration", "frames", "decisions", "episodes")
REQUIRED = POLICY_REQUIRED + ("optimizer", "rng")  # a training checkpoint: the policies + what resume needs


def rng_state() -> dict:
    """Torch, numpy and python RNG states as tensors / plain values (weights_only-safe)."""
    name, keys, pos, has_gauss, cached = np.random.get_state()
    return {"torch": torch.get_rng_state(), "numpy": {"name": name, "keys": torch.from_numpy(keys.astype(np.int64)),
                                                      "pos": int(pos), "has_gauss": int(has_gauss),
                                                      "cached": float(cached)},
            "python": random.getstate()}


def set_rng_state(state: dict) -> None:
    torch.set_rng_state(state["torch"])
    n = state["numpy"]
    np.random.set_state((n["name"], n["keys"].numpy().astype(np.uint32), n["pos"], n["has_gauss"], n["cached"]))
    py = state["python"]
    random.setstate((py[0], tuple(py[1]), py[2]))


def save_checkpoint(path: str | os.PathLike, *, model: torch.nn.Module, optimizer: torch.optim.Optimizer,
                    config: dict, iteration: int, frames: int, decisions: int, episodes: int,
                    metrics: dict | None = None) -> Path:
    """Write a checkpoint to `path` (atomically) and return the path."""
    path = Path(path)
    if not isinstance(config, dict):
        raise TypeError(f"config must be a plain dict (resolve hydra configs first), got {type(config).__name__}")
    state = {"format": FORMAT, "model": model.state_dict(), "optimizer": optimizer.state_dict(),
             "config": config, "iteration": int(iteration), "frames": int(frames), "decisions": int(decisions),
             "episodes": int(episodes), "rng": rng_state(),
             "metrics": {k: float(v) for k, v in (metrics or {}).items()}}
    return _write(state, path)


def _write(state: dict, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    torch.save(state, tmp)
    os.replace(tmp, path)
    return path


def export_policy(checkpoint: str | os.PathLike, out: str | os.PathLike) -> Path:
    """Write the policies of a training checkpoint (or of an exported file) to `out`: the model
    weights, the config and the counters, without the optimiser and RNG states."""
    state = load_checkpoint(checkpoint, resumable=False)
    keep = {k: state[k] for k in POLICY_REQUIRED if k != "format"}
    keep["metrics"] = dict(state.get("metrics") or {})
    return _write({"format": POLICY_FORMAT, **keep}, Path(out))


def load_checkpoint(path: str | os.PathLike, map_location: str | torch.device = "cpu",
                    resumable: bool = True) -> dict:
    """Read a checkpoint written by `save_checkpoint` (or, with resumable=False, also the
    policies-only file of `export_policy`). A missing file raises FileNotFoundError; a
    truncated, corrupt or foreign file raises ValueError naming it, as does a policies-only
    file where resumable=True."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no checkpoint at {path}")
    if not zipfile.is_zipfile(path):
        # `save_checkpoint` writes torch's zip format; anything else (a truncated file has lost
        # its central directory) would go to the legacy unpickler, which fails on random bytes
        # with arbitrary exception types.
        raise ValueError(f"{path}: not a readable navfusion checkpoint (not a zip archive: "
                         f"truncated, corrupt or written by something else)")
    try:
        with zipfile.ZipFile(path) as archive:  # torch.load does not check the records' CRCs
            bad = archive.testzip()
        if bad is not None:
            raise ValueError(f"record {bad} fails its CRC check")
        state = torch.load(path, map_location=map_location, weights_only=True)
    except Exception as e:  # any failure to parse means the file is unreadable
        raise ValueError(f"{path}: not a readable navfusion checkpoint ({type(e).__name__}: "
                         f"{str(e).splitlines()[0] if str(e) else ''})") from None
    found = state.get("format") if isinstance(state, dict) else type(state).__name__
    if found == POLICY_FORMAT and resumable:
        raise ValueError(f"{path}: holds the policies only (format {POLICY_FORMAT!r}, written by export_policy): "
                         f"it can be evaluated, not resumed; resume from the training checkpoint")
    if found not in (FORMAT, POLICY_FORMAT):
        raise ValueError(f"{path}: not a navfusion checkpoint (format {found!r}, expected {FORMAT!r})")
    missing = [k for k in (REQUIRED if found == FORMAT else POLICY_REQUIRED) if k not in state]
    if missing:
        raise ValueError(f"{path}: checkpoint lacks {missing}")
    if not isinstance(state["config"], dict):
        raise ValueError(f"{path}: checkpoint config is a {type(state['config']).__name__}, expected a dict")
    return state


def main(argv: list[str] | None = None) -> None:
    """`python -m navfusion.rl.checkpoint CHECKPOINT OUT`: export_policy from the shell."""
    import argparse
    parser = argparse.ArgumentParser(prog="python -m navfusion.rl.checkpoint",
                                     description="Write the policies of a navfusion-train checkpoint alone "
                                                 "(no optimiser state): for evaluation, not for resume.")
    parser.add_argument("checkpoint")
    parser.add_argument("out")
    args = parser.parse_args(argv)
    out = export_policy(args.checkpoint, args.out)
    print(f"wrote {out} ({out.stat().st_size / 1e6:.1f} MB)")


if __name__ == "__main__":
    main()
