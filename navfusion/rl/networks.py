"""The two policies' networks (paper appendix, "corner-guided exploration policy" and
"category-aware identification policy").

Encoders:
    PointNet      (B, K, 3 + M + 1) points -> (B, 256): a shared per-point MLP 3+M+1 -> 64 ->
                  128 -> 256 and a max pool over the points; all-zero padding rows are left out.
    MapEncoder    (B, 2 + M, S, S) map -> (B, 256): a fully convolutional stack of strided 3x3
                  convolutions and a global max + average pool, so any S works.
    ExtraEncoder  (B, 5) pose/step + (B,) int64 target id -> (B, 24): a linear embedding of the
                  pose/step (16) beside an embedding of the target category (8).

Heads: the exploration actor-critic sees all three features (256 + 256 + 24), the
identification actor-critic points + extra (256 + 24); each has a hidden layer shared by its
logits and its value (as in TorchRL's Atari PPO). The two heads share no weights, so their two
PPO losses stay independent.

TensorDict keys: a head's trunk writes (head, "hidden"); its actor reads it into
(head, "logits") and samples (head, "action") with log-prob (head, "action_log_prob"); its
critic writes (head, "state_value") (B, 1); `value_layer` is the critic without its trunk.
"""
from __future__ import annotations

from dataclasses import dataclass, fields

import torch
from tensordict.nn import TensorDictModule, TensorDictSequential
from torch import nn
from torchrl.modules import ProbabilisticActor
from torch.distributions import Categorical

POINT_WIDTHS = (64, 128, 256)
MAP_WIDTHS = (32, 64, 128, 256)
EXTRA_DIM, TARGET_DIM = 16, 8  # 16 + 8 = the paper's 24-D extra feature


@dataclass
class ModelConfig:
    """Sizes of the networks. hidden: width of each head's shared hidden layer (256 in the
    release). feature: width of the point and map features (256 in the paper)."""

    hidden: int = 256
    feature: int = 256

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"ModelConfig.{f.name} must be a positive int, got {v!r}")


class PointNet(nn.Module):
    """(B, K, C) float32 points -> (B, feature) global feature (max over the valid points)."""

    def __init__(self, in_channels: int, feature: int = 256):
        super().__init__()
        widths = (*POINT_WIDTHS[:-1], feature)
        layers, c = [], in_channels
        for w in widths:
            layers += [nn.Linear(c, w), nn.ReLU()]
            c = w
        self.mlp = nn.Sequential(*layers)
        self.in_channels = in_channels

    def forward(self, points: torch.Tensor) -> torch.Tensor:
        if points.shape[-1] != self.in_channels:
            raise ValueError(f"points must be (..., K, {self.in_channels}), got {tuple(points.shape)}")
        feat = self.mlp(points)
        # Padding rows are exact zeros; a real point never is (its probabilities and position
        # are not all zero). With no valid point at all the feature is zero. Features are
        # finite and >= 0 after the ReLU, so multiplying by the mask zeroes exactly the padding
        # rows (the same values as masked_fill, ~3x faster on a CPU) and 0 never wins the max.
        valid = (points != 0).any(-1, keepdim=True)
        feat = feat * valid
        if torch.is_grad_enabled() and feat.requires_grad:
            # max(dim).values routes each gradient to one point; amax's backward (a tie mask
            # over the whole tensor) is ~3x slower on a CPU for (32, 1024, 256).
            return feat.max(dim=-2).values
        # No gradient (collection, evaluation): amax, the same values without the indices,
        # ~25x faster on a CPU for (1, 4096, 256) (7 ms of a 15 ms forward otherwise).
        return feat.amax(dim=-2)


class MapEncoder(nn.Module):
    """(B, C, S, S) map -> (B, feature): strided convolutions, global max + mean. A uint8 map
    (the env's default, round(255 * value)) is read as value = byte / 255."""

    def __init__(self, in_channels: int, feature: int = 256):
        super().__init__()
        widths = (*MAP_WIDTHS[:-1], feature)
        layers, c = [], in_channels
        for w in widths:
            layers += [nn.Conv2d(c, w, 3, stride=2, padding=1), nn.ReLU()]
            c = w
        self.convs = nn.Sequential(*layers)
        self.project = nn.Sequential(nn.Linear(2 * feature, feature), nn.ReLU())
        self.in_channels = in_channels

    def forward(self, grid: torch.Tensor) -> torch.Tensor:
        if grid.ndim < 4 or grid.shape[-3] != self.in_channels:
            raise ValueError(f"map must be (..., {self.in_channels}, S, S), got {tuple(grid.shape)}")
        batch = grid.shape[:-3]
        if grid.dtype == torch.uint8:
            grid = grid.to(self.project[0].weight.dtype) * (1.0 / 255.0)
        x = self.convs(grid.reshape(-1, *grid.shape[-3:]))
        x = torch.cat([x.amax(dim=(-2, -1)), x.mean(dim=(-2, -1))], dim=-1)
        return self.project(x).reshape(*batch, -1)


class ExtraEncoder(nn.Module):
    """(B, 5) pose/step and (B,) int64 target -> (B, 24)."""

    def __init__(self, num_categories: int, extra_channels: int = 5):
        super().__init__()
        self.pose = nn.Sequential(nn.Linear(extra_channels, EXTRA_DIM), nn.ReLU())
        self.target = nn.Embedding(num_categories, TARGET_DIM)
        self.num_categories = num_categories

    def forward(self, extra: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        if target.dtype not in (torch.int64, torch.int32):
            raise TypeError(f"target must be an integer tensor, got {target.dtype}")
        return torch.cat([self.pose(extra), self.target(target.long())], dim=-1)


class ExplorationTrunk(nn.Module):
    """points, map, extra, target -> (B, hidden)."""

    def __init__(self, num_categories: int, config: ModelConfig):
        super().__init__()
        M = num_categories
        self.points = PointNet(3 + M + 1, config.feature)
        self.map = MapEncoder(2 + M, config.feature)
        self.extra = ExtraEncoder(M)
        self.hidden = nn.Sequential(nn.Linear(2 * config.feature + EXTRA_DIM + TARGET_DIM, config.hidden), nn.ReLU())

    def forward(self, points, grid, extra, target):
        return self.hidden(torch.cat([self.points(points), self.map(grid), self.extra(extra, target)], dim=-1))


class IdentificationTrunk(nn.Module):
    """points, extra, target -> (B, hidden)."""

    def __init__(self, num_categories: int, config: ModelConfig):
        super().__init__()
        M = num_categories
        self.points = PointNet(3 + M + 1, config.feature)
        self.extra = ExtraEncoder(M)
        self.hidden = nn.Sequential(nn.Linear(config.feature + EXTRA_DIM + TARGET_DIM, config.hidden), nn.ReLU())

    def forward(self, points, extra, target):
        return self.hidden(torch.cat([self.points(points), self.extra(extra, target)], dim=-1))


def _head(name: str, trunk: nn.Module, in_keys: list, hidden: int, num_actions: int) -> nn.ModuleDict:
    trunk_module = TensorDictModule(trunk, in_keys=in_keys, out_keys=[(name, "hidden")])
    logits = TensorDictModule(nn.Linear(hidden, num_actions), in_keys=[(name, "hidden")], out_keys=[(name, "logits")])
    value = TensorDictModule(nn.Linear(hidden, 1), in_keys=[(name, "hidden")], out_keys=[(name, "state_value")])
    # Small initial logits: both policies start close to uniform.
    nn.init.normal_(logits.module.weight, std=0.01)
    nn.init.zeros_(logits.module.bias)
    actor = ProbabilisticActor(TensorDictSequential(trunk_module, logits), in_keys={"logits": (name, "logits")},
                               out_keys=[(name, "action")], distribution_class=Categorical,
                               return_log_prob=True, log_prob_key=(name, "action_log_prob"))
    critic = TensorDictSequential(trunk_module, value)
    return nn.ModuleDict({"actor": actor, "critic": critic})


def make_heads(num_categories: int, num_explore_actions: int, num_identify_actions: int,
               config: ModelConfig | None = None) -> nn.ModuleDict:
    """The two policies for M = num_categories: heads[h]["actor"] (a ProbabilisticActor: trunk
    -> logits -> Categorical, for the collector and the PPO loss) and heads[h]["critic"] (trunk
    -> state value, for GAE and the loss), h in ("explore", "identify"). The actor and critic
    of a head share its trunk; `heads.parameters()` lists every parameter once."""
    if isinstance(num_categories, bool) or not isinstance(num_categories, int) or num_categories < 1:
        raise ValueError(f"num_categories must be a positive int, got {num_categories!r}")
    for name, n in (("num_explore_actions", num_explore_actions), ("num_identify_actions", num_identify_actions)):
        if isinstance(n, bool) or not isinstance(n, int) or n < 2:
            raise ValueError(f"{name} must be an int >= 2, got {n!r}")
    config = config or ModelConfig()
    return nn.ModuleDict({
        "explore": _head("explore", ExplorationTrunk(num_categories, config), ["points", "map", "extra", "target"],
                         config.hidden, num_explore_actions),
        "identify": _head("identify", IdentificationTrunk(num_categories, config), ["points", "extra", "target"],
                          config.hidden, num_identify_actions),
    })


def value_layer(heads: nn.ModuleDict, head: str) -> TensorDictModule:
    """The last module of heads[head]["critic"]: (head, "hidden") -> (head, "state_value"),
    without the trunk (for a loss that has just run the actor, which writes the hidden)."""
    return heads[head]["critic"].module[-1]


def make_policy(heads: nn.ModuleDict) -> TensorDictSequential:
    """Both actors in one module: what the collector runs at each decision step."""
    return TensorDictSequential(heads["explore"]["actor"], heads["identify"]["actor"])
