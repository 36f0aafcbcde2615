"""Offline analysis on top of the closed loop: occupancy conformance (Tables I/II), fitting the
human model to recordings, plots and campaigns of runs."""
