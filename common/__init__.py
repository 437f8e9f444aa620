"""What the app, inference and the renderer all use: image files in and out (image_io), atomic file writes
(atomic_files). No GL and no torch."""
