"""Path feedback on the generated team engine: what it needs from Python.

A run whose only hook is one :class:`~da3c_opt.evaluation.path_feedback.PathFeedback` runs on
the generated engine (:mod:`da3c_opt.symbolic.path_feedback_step` mirrors its reference input);
any other hook keeps the run on the Python loop. Here:

* :func:`split_hooks` — (the path feedback the engine takes over, the hooks left);
* :func:`fill_params` — K_p, v_max, ρ (validated by the hook), the controllers' nominal m*,
  µ_l* and the team's initial per-axis capability Σ_k F_kmax(0);
* :func:`fill_inputs` — the desired pose and velocity (x, y) of each step of a chunk.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from da3c_opt._validate import FloatArray


def _is_path_feedback(hook: Any) -> bool:
    """``hook`` is a :class:`PathFeedback` itself (not a subclass, which may do more); by name,
    since that module imports the team loop."""
    cls = type(hook)
    return cls.__module__ == "da3c_opt.evaluation.path_feedback" and cls.__name__ == "PathFeedback"


def split_hooks(hooks: Sequence[Any]) -> tuple[Any, list[Any]]:
    """(the one :class:`PathFeedback` of ``hooks`` with K_p > 0 or ``None``, the other hooks).

    A path feedback with K_p = 0 leaves the reference unchanged and is dropped; two or more
    path feedbacks compose, which the engine does not express: they stay hooks.
    """
    pfs = [h for h in hooks if _is_path_feedback(h)]
    rest = [h for h in hooks if not _is_path_feedback(h)]
    if len(pfs) > 1:
        return None, list(hooks)
    live = [h for h in pfs if h.gain > 0.0]
    return (live[0] if live else None), rest


def fill_params(pf: Any, setup: Any, layout: Any, p_in: FloatArray) -> None:
    """The path feedback's constants (validated by the hook) into the end of p
    (:mod:`da3c_opt.symbolic.path_feedback_step`)."""
    from da3c_opt.symbolic.path_feedback_step import N_PARAMS

    nominal = setup.scenario.nominal_object
    cap = np.sum(setup.F_lim0, axis=0)
    o = layout.n_param - N_PARAMS
    p_in[o : o + 5] = (pf.gain, pf.v_max, pf.rho, nominal.mass, nominal.mu_l)
    p_in[o + 5 : o + 7] = cap


def fill_inputs(setup: Any, layout: Any, U: FloatArray, k: int, n: int) -> None:
    """x_des, ẋ_des (x, y) of steps k … k + n − 1 into U (≥ n, n_input) (row per step)."""
    from da3c_opt.symbolic.bus_step import bus_input_size

    o = 3 + bus_input_size(layout)
    ref = setup.ref
    U[:n, o : o + 2] = ref.pos_des[k : k + n, :2]
    U[:n, o + 2 : o + 4] = ref.xdot_des[k : k + n, :2]


__all__ = ["fill_inputs", "fill_params", "split_hooks"]
