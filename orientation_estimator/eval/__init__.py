"""Evaluation harness: metrics, BROAD scoring, the live player (not needed at run time)."""
