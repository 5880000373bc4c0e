"""A collector worker's policy on a GPU whose weights travel through CPU shared memory.

    collector = Collector(factories, DevicePolicy(policy, "cuda"), backend="process",
                          policy_device="cpu", ...)

With `policy_device="cuda"` TorchRL's process collector shares the weights as CUDA tensors:
each worker then sets up CUDA while it is being started, and on the GPU machine 16 workers
took ~159 s to start against ~21 s with the policy on the CPU; with this wrapper, 17-19 s
(benchmarks/README.md, 2026-12-12 22:20). Here
TorchRL keeps its CPU path (weights in CPU shared memory, synced in place), and each worker
runs a copy of the policy on `device`, made at its first call, with the CPU weights copied
into it before every call (~0.8M parameters: ~3 MB per call, against ~3.4 MB of
observations for two worlds at the paper's sizes).

The inputs go to `device` and the policy's outputs come back to the CPU; what the policy
computes is what it computes on `device` directly.
"""
from __future__ import annotations

import copy

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase


class DevicePolicy(TensorDictModuleBase):
    """`policy` (a TensorDictModule with in_keys/out_keys) run on `device`, its parameters and
    buffers kept on the CPU (where the collector's weight sync writes them)."""

    def __init__(self, policy: TensorDictModuleBase, device: str | torch.device):
        super().__init__()
        self.policy = policy
        self.in_keys = list(policy.in_keys)
        self.out_keys = list(policy.out_keys)
        self.device = torch.device(device)
        self._mirror = None  # the copy on `device`, made in the process that calls it

    def __getstate__(self):  # a worker makes its own copy: never pickle one
        state = self.__dict__.copy()
        state["_mirror"] = None
        return state

    def _tensors(self, module) -> list[torch.Tensor]:
        return [*module.parameters(), *module.buffers()]

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        if self._mirror is None:
            # object.__setattr__: the copy is not a submodule, so its weights are not the
            # collector's weights (nor pickled, nor in state_dict).
            object.__setattr__(self, "_mirror", copy.deepcopy(self.policy).to(self.device))
        # The weight sync may have replaced the CPU tensors: read them at every call.
        src, dst = self._tensors(self.policy), self._tensors(self._mirror)
        with torch.no_grad():
            torch._foreach_copy_(dst, src, non_blocking=True)
        out = self._mirror(tensordict.select(*self.in_keys, strict=False).to(self.device, non_blocking=True))
        tensordict.update(out.select(*self.out_keys).to(tensordict.device or "cpu"))
        return tensordict
