"""conav.perception."""
