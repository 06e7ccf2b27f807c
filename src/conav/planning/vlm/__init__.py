"""conav.planning.vlm."""
