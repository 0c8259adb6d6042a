"""PyBullet heterogeneous team (E5): world, robot, coupling and the per-robot control stack."""
