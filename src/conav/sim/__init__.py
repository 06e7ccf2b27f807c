"""The embedded simulator: scenes, renderers, navigability, N-robot stepping, ObjectNav episodes."""
