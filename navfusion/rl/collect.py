"""The TorchRL collector of a training run: in-process, in worker processes or on Ray.

    make_collector({"backend": "process", "num_collectors": 16, "sync": False,
                    "decisions_per_batch": 60, "policy_device": "cuda"}, env_cfg, policy)

Each worker process builds its own `NavMacroEnv` (`make_worker_env`: its share of the houses,
one thread) from the plain env config, so nothing but that config and the policy's structure
travels to it.

Worker start-up. TorchRL starts the workers one after the other, and a spawned child imports
the parent's main module before it reads the rest of its start-up message (the policy's
structure, queues, the env factory: ~40 KB here). Where that message does not fit the pipe,
each start waits for the child's imports of torch, torchrl and navfusion: on the GPU machine
(64 KB pipes) 16 workers began building their envs 7.8 s apart, ~125 s in all (reproduced
here with a one-page pipe). `make_collector` therefore hides the main module while it starts
process workers: the children read their message at once and import in parallel (there, 16
workers then started in 21 s). The workers need nothing from the main module: the env factory and the
policy's classes live in navfusion modules (which is also why this is a module of its own —
`python -m navfusion.rl.train` makes that module `__main__`).

A process worker's policy on a GPU (`policy_device: cuda`) runs as a `DevicePolicy`: TorchRL
shares the weights in CPU memory and each worker copies them to its GPU copy at every call.
With TorchRL's own CUDA weight sharing, 16 workers took ~159 s to start on the GPU machine.

Set NAVFUSION_TRACE_STARTUP=1 to see how long each worker's start took in the trainer, and
when each worker starts building its env, has built it, and has done its first reset
(wall-clock seconds on stderr).
"""
from __future__ import annotations

import contextlib
import gc
from functools import partial
import os
import sys
import time
import warnings

import torch

with warnings.catch_warnings():
    warnings.simplefilter("ignore", DeprecationWarning)  # torchrl's import-time notices
    from torchrl.collectors import Collector

from navfusion.rl.device_policy import DevicePolicy
from navfusion.rl.env import make_env
from navfusion.rl.profiling import start_worker_profile
from navfusion.rl.startup import trace_startup, tracing

BACKENDS = ("direct", "process", "ray")


def make_collector(collector_cfg: dict, env_cfg: dict, policy):
    """The TorchRL Collector of `collector_cfg` (backend direct | process | ray).

    collector_cfg: backend, num_collectors (process, ray), sync (process, ray; default True),
    decisions_per_batch, policy_device, ray (ray: address, num_cpus, actor_cpus,
    actor_memory_gb). A synchronous batch is split over the workers; an asynchronous one is
    one worker's, as soon as it is ready."""
    backend = collector_cfg["backend"]
    if backend not in BACKENDS:
        raise ValueError(f"collector.backend={backend!r} is unknown; expected 'direct', 'process' or 'ray'")
    workers = 1 if backend == "direct" else int(collector_cfg["num_collectors"])
    per_batch, worlds = int(collector_cfg["decisions_per_batch"]), int(env_cfg["num_worlds"])
    sync = backend == "direct" or bool(collector_cfg.get("sync", True))
    share = workers * worlds if sync else worlds
    if workers < 1 or per_batch < 1 or per_batch % share:
        raise ValueError(f"collector.decisions_per_batch={per_batch} must be a positive multiple of "
                         + (f"num_collectors x env.num_worlds = {workers} x {worlds}" if sync else
                            f"env.num_worlds = {worlds} (sync=false: each batch is one worker's)"))
    policy_device = _policy_device(collector_cfg["policy_device"])
    kwargs = dict(frames_per_batch=per_batch, total_frames=-1, policy_device=policy_device,
                  env_device="cpu", storing_device="cpu", auto_register_policy_transforms=False, trust_policy=True)
    if backend == "direct":
        return Collector(partial(make_env, env_cfg), policy, backend="direct", **kwargs)
    factories = [partial(make_worker_env, env_cfg, w, workers) for w in range(workers)]
    if backend == "process":
        if policy_device.type != "cpu":  # weights through CPU shared memory (see DevicePolicy)
            policy, kwargs["policy_device"] = DevicePolicy(policy, policy_device), torch.device("cpu")
        with _main_module_hidden(), _traced_process_starts():
            return Collector(factories, policy, backend="process", sync=sync, **kwargs)
    import ray

    rc = collector_cfg.get("ray") or {}
    if not ray.is_initialized():
        init = {"address": rc["address"]} if rc.get("address") else {"num_cpus": rc.get("num_cpus")}
        ray.init(include_dashboard=False, log_to_driver=False,
                 runtime_env={"env_vars": {"OPENBLAS_NUM_THREADS": "1"}}, **init)
    remote = {"num_cpus": float(rc.get("actor_cpus", 1)), "memory": int(float(rc.get("actor_memory_gb", 1.0)) * 2**30)}
    inner = {k: kwargs.pop(k) for k in ("auto_register_policy_transforms", "trust_policy")}
    kwargs["total_frames"] = 2**62  # RayCollector stops at once on -1 ("endless" elsewhere)
    collector = Collector(factories, policy, backend="ray", sync=sync,
                          backend_options={"remote_configs": remote, "collector_kwargs": inner}, **kwargs)
    collector.update_policy_weights_(policy)  # Ray's weight sync starts with a first explicit push
    return collector


def _policy_device(name) -> torch.device:
    """collector.policy_device as a torch.device that this machine has."""
    try:
        device = torch.device(name)
    except (RuntimeError, TypeError):
        raise ValueError(f"collector.policy_device={name!r} is not a torch device; expected 'cpu' or 'cuda[:k]'") from None
    if device.type == "cuda" and not torch.cuda.is_available():
        raise ValueError(f"collector.policy_device={name!r}, but CUDA is not available on this machine")
    if device.type not in ("cpu", "cuda"):
        raise ValueError(f"collector.policy_device={name!r}: only 'cpu' and 'cuda[:k]' are supported")
    return device


def make_worker_env(env_cfg: dict, worker: int, num_workers: int):
    """A collector worker's env: one thread for numpy and torch (the workers share the cores),
    its own houses and its own torch seed for the policy's samples."""
    os.environ["OPENBLAS_NUM_THREADS"] = "1"
    start_worker_profile(worker)
    trace_startup(f"worker {worker}: building its env")
    torch.set_num_threads(1)
    torch.manual_seed(int(env_cfg.get("seed", 0)) * 1009 + worker)
    env = make_env(env_cfg, worker=worker, num_workers=num_workers)
    trace_startup(f"worker {worker}: env built")
    # Everything made so far (torch, torchrl, the env) lives as long as the worker: out of the
    # cyclic collector's reach, its collections no longer walk those objects (perf of the
    # paper-size agent loop with torch and torchrl imported: gc_collect_main 5.1 % -> 2.6 %).
    gc.freeze()
    return env


@contextlib.contextmanager
def _traced_process_starts():
    """With NAVFUSION_TRACE_STARTUP=1, how long each worker's `Process.start()` took: it returns
    only once the child has read enough of its start-up message, so long starts mean that the
    children are started one at a time (see the module docstring)."""
    if not tracing():
        yield
        return
    from multiprocessing import process

    original = process.BaseProcess.start

    def start(self):
        t = time.perf_counter()
        original(self)
        trace_startup(f"trainer: {self.name} started in {time.perf_counter() - t:.2f} s")

    process.BaseProcess.start = start
    try:
        yield
    finally:
        process.BaseProcess.start = original


@contextlib.contextmanager
def _main_module_hidden():
    """Spawned children started meanwhile do not import the parent's main module (see the
    module docstring); it is restored afterwards, also on errors."""
    main = sys.modules.get("__main__")
    saved = {k: main.__dict__[k] for k in ("__spec__", "__file__") if main is not None and k in main.__dict__}
    try:
        if main is not None:
            main.__dict__.pop("__file__", None)
            main.__spec__ = None
        yield
    finally:
        if main is not None:
            main.__dict__.update(saved)
            if "__spec__" not in saved:
                main.__dict__.pop("__spec__", None)
