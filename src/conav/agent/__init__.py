"""conav.agent."""
