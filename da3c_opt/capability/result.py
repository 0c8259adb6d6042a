"""The one result type of every capability backend."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from da3c_opt._validate import FloatArray


@dataclass(frozen=True)
class CapabilityResult:
    """Maximum force along a task direction (paper ``eq:maximum_force``).

    Attributes:
        force: (m,) the maximal force α·d [N] (α >= 0, or signed with ``two_sided``).
        magnitude: ‖force‖ [N].
        limiting_joint: index of the joint whose torque limit is active at the optimum
            (``None`` when the backend cannot tell).
        status: ``"optimal"`` on success (failures raise instead).
        backend: ``"closed_form"``, ``"cvxpy"``, ``"casadi"`` ...
        solver: the solver used within the backend (``None`` for the closed form).
        solve_time: wall-clock time of the solve [s] (problem set-up excluded where the
            backend caches its problem).
    """

    force: FloatArray
    magnitude: float
    limiting_joint: int | None
    status: str
    backend: str
    solver: str | None
    solve_time: float

    @classmethod
    def fast(
        cls,
        force: FloatArray,
        magnitude: float,
        limiting_joint: int | None,
        backend: str,
        solver: str | None,
        solve_time: float,
    ) -> CapabilityResult:
        """An optimal result built without the frozen dataclass's per-field ``__setattr__``
        (≈ 1 µs of a ≈ 10 µs closed-form call); the same object as the constructor's."""
        out = object.__new__(cls)
        d = out.__dict__
        d["force"] = force
        d["magnitude"] = magnitude
        d["limiting_joint"] = limiting_joint
        d["status"] = "optimal"
        d["backend"] = backend
        d["solver"] = solver
        d["solve_time"] = solve_time
        return out

    def to_dict(self) -> dict[str, object]:
        """JSON-ready dictionary."""
        return {
            "force": np.asarray(self.force).tolist(),
            "magnitude": self.magnitude,
            "limiting_joint": self.limiting_joint,
            "status": self.status,
            "backend": self.backend,
            "solver": self.solver,
            "solve_time": self.solve_time,
        }
