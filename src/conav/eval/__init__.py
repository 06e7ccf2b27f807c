"""conav.eval."""
