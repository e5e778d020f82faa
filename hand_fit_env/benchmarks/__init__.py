"""Benchmark commands (speed of the objective)."""
