"""Null-space force-manipulability tracking (paper Sec. III)."""
