"""conav.mapping."""
