"""Evaluation loops and metrics that write JSON."""
