"""Acceptance-test pipelines: from a scenario (in-memory events) or a bag to the numbers."""
