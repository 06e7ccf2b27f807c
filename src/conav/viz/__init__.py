"""conav.viz."""
