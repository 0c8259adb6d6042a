"""Numeric planar team simulator: scenario, plant, desired signals, arms, setup, the loop and
its engines, metrics, logs."""
