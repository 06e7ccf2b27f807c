"""conav.sim."""
