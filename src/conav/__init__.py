"""conav: multi-robot cooperative object-goal navigation with a VLM as the team's global planner."""

__version__ = "0.1.0"
