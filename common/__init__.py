"""Small helpers that the app, inference and the renderer all use: atomic file writes."""
