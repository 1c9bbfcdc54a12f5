"""Benchmarks: figures come from commands that print them, never from timed test assertions."""
