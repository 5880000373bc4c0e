# The agent pipeline (navfusion.agent): which explorer and identifier, and AgentConfig fields.
# Pick a named agent (agent=corners, ...) or any `<explorer>+<identifier>` with agent.name=...
name: ???                # a name navfusion.agent.parse_agent_name accepts, or "learned" (checkpoint=...)
threshold: 0.85          # tau of the fixed identifiers
goal_set: corners4       # goals of the random explorer: corners4 | release8 | continuous
threshold_set: paper     # identification actions of a learned identifier: paper (10) | release (11)
config:                  # navfusion.agent.AgentConfig (the camera and category count come from sim)
  decision_interval: 25  # low-level steps between policy decisions
  points_per_frame: 512
  identify_every: 5
  observation_points: 4096
  block_size_m: 0.10
  merge_radius_m: 0.04
  link_radius_m: [0.04, 0.15]
  identify_rule: two_ring   # two_ring (paper) | release (majority of octant neighbours)
  cell_size_m: 0.05
  full_size_m: 48.0
  local_size: 240
  goal_tolerance_m: 0.5
