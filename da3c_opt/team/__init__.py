"""Simulation: numeric team simulator, paper scenarios, PyBullet team, metrics and plots."""
