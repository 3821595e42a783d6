"""Command-line tools: replay, simulate, calibrate, tune, demo."""
