"""The 3D-aware agent (Algorithm 1), its goals, identification rules and baselines."""
from navfusion.agent.baselines import BASELINES, make_agent, parse_agent_name
from navfusion.agent.pipeline import AgentConfig, ObjectNavAgent

__all__ = ["AgentConfig", "ObjectNavAgent", "make_agent", "parse_agent_name", "BASELINES"]
