"""Multicamera colour-marker motion capture (thesis §3.1): calibration, labels, tracking,
triangulation, Kalman filtering, C3D/CSV output and review videos.  See docs/capture.md."""
