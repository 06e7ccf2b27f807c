"""conav.planning."""
