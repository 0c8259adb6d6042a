"""The DA3C controller (paper Sec. IV)."""
