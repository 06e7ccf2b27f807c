"""conav.real."""
