"""Top views, episode videos and summary images."""
