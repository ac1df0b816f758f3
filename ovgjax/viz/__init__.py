"""Pictures and recordings: top-down maps (OpenCV) and rerun logging."""
