"""Runs of scenarios: one run for every robot and behaviour, and their summaries."""
