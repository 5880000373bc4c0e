"""Agents by name: the paper's baselines and the learned policies' plug.

A name is `<explorer>+<identifier>` or a shortcut:

    explorers     random (a random corner goal every decision), fbe (nearest frontier),
                  corners (Stubborn's fixed corner rotation), policy (actions from outside)
    identifiers   fixed3d (fused 3D map, tau = 0.85, 2-ring check), fixed2d (2D semantic map,
                  tau = 0.85, SemExp-style), policy (tau from an identification action)
    shortcuts     random = random+fixed3d, fbe = fbe+fixed3d, corners = corners+fixed3d,
                  fixed2d = corners+fixed2d, fixed3d = corners+fixed3d
"""
from __future__ import annotations

from navfusion.agent.goals import CornerRotation, FrontierExplorer, PolicyExplorer, RandomExplorer
from navfusion.agent.identification import FixedThreshold2D, FixedThreshold3D, PolicyIdentifier
from navfusion.agent.pipeline import AgentConfig, ObjectNavAgent

SHORTCUTS = {"random": "random+fixed3d", "fbe": "fbe+fixed3d", "corners": "corners+fixed3d",
             "fixed2d": "corners+fixed2d", "fixed3d": "corners+fixed3d"}
EXPLORERS = ("random", "fbe", "corners", "policy")
IDENTIFIERS = ("fixed3d", "fixed2d", "policy")
BASELINES = ("random", "fbe", "corners", "fbe+fixed2d", "corners+fixed2d", "random+fixed2d")


def parse_agent_name(name: str) -> tuple[str, str]:
    """(explorer, identifier) of an agent name; unknown names raise ValueError."""
    full = SHORTCUTS.get(name, name)
    parts = full.split("+")
    if len(parts) != 2 or parts[0] not in EXPLORERS or parts[1] not in IDENTIFIERS:
        raise ValueError(f"unknown agent {name!r}: expected one of {sorted(SHORTCUTS)} or "
                         f"'<explorer>+<identifier>' with explorer in {EXPLORERS}, identifier in {IDENTIFIERS}")
    return parts[0], parts[1]


def make_explorer(name: str, goal_set: str = "corners4", seed: int = 0):
    if name == "random":
        return RandomExplorer(goal_set, seed=seed)
    if name == "fbe":
        return FrontierExplorer()
    if name == "corners":
        return CornerRotation()
    if name == "policy":
        return PolicyExplorer(goal_set)
    raise ValueError(f"unknown explorer {name!r}; expected one of {EXPLORERS}")


def make_identifier(name: str, threshold: float = 0.85, rule: str = "two_ring", threshold_set: str = "paper"):
    if name == "fixed3d":
        return FixedThreshold3D(threshold, rule)
    if name == "fixed2d":
        return FixedThreshold2D(threshold)
    if name == "policy":
        return PolicyIdentifier(threshold_set, rule)
    raise ValueError(f"unknown identifier {name!r}; expected one of {IDENTIFIERS}")


def make_agent(name: str, config: AgentConfig | None = None, seed: int = 0, threshold: float = 0.85,
               goal_set: str = "corners4", threshold_set: str = "paper") -> ObjectNavAgent:
    """The agent called `name` (see the module docstring). Policy-driven parts make the agent
    wait for `decide(...)` calls (auto_decide=False) unless both parts are fixed."""
    explorer, identifier = parse_agent_name(name)
    config = config or AgentConfig()
    return ObjectNavAgent(config, make_explorer(explorer, goal_set, seed),
                          make_identifier(identifier, threshold, config.identify_rule, threshold_set),
                          auto_decide="policy" not in (explorer, identifier))
