"""Metrics and scores: pure functions of recorded arrays."""
