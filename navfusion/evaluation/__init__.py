"""Evaluation: the `navfusion-eval` command (`run`), its reports (`report`) and the
config-to-world/agent glue shared with `navfusion-video` (`rollout`)."""
from navfusion.evaluation.report import summarise, sweep_table
from navfusion.evaluation.rollout import build_agent, build_learned_agent, run_episode, world_config

__all__ = ["build_agent", "build_learned_agent", "run_episode", "summarise", "sweep_table", "world_config"]
