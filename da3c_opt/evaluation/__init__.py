"""Controller evaluation: the same metrics for every controller, an optimal-control lower bound
(the oracle), presets and position feedback into the reference."""
