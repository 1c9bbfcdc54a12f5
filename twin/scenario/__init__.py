"""Scenarios: data files (validated on load) that say what to simulate and what to report."""
