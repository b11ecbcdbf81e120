"""Per-frame observations from multi-camera video: silhouettes, foreground samples, skin blobs."""
