"""Rendering of the body model into camera images (tests, debug overlays, synthetic scenes)."""
