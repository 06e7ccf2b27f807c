"""Detectors: observations to object detections (the ground-truth oracle, with optional noise)."""
