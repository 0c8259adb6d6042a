"""Reliability campaigns: perturbation hooks on the team loop, safety check, random teams,
faults."""
