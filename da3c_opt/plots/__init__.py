"""Figures (matplotlib is imported inside the plotting functions, never at package import)."""
