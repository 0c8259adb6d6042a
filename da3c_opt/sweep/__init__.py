"""Parameter sweeps: Monte-Carlo campaigns of a registered target on a local process pool or
on Ray.

    from da3c_opt.sweep import load_spec, run_sweep
    summary = run_sweep(load_spec("sweeps/capability_planar.toml"), "out/cap", workers=2)

See ``docs/sweeps.md``. Modules: :mod:`~da3c_opt.sweep.spec` (TOML spec, sampling),
:mod:`~da3c_opt.sweep.targets` (registry), :mod:`~da3c_opt.sweep.execute` (one run),
:mod:`~da3c_opt.sweep.local` / :mod:`~da3c_opt.sweep.ray_backend` (executors),
:mod:`~da3c_opt.sweep.store` (results table), :mod:`~da3c_opt.sweep.runner` (orchestration,
summary), :mod:`~da3c_opt.sweep.plots` (figure).
"""

from da3c_opt.sweep.execute import RunRecord, RunTask, SweepBackendError, execute_run
from da3c_opt.sweep.runner import BACKENDS, MetricStats, SweepSummary, run_sweep
from da3c_opt.sweep.spec import (
    ParameterSpec,
    RunSpec,
    SweepSpec,
    expand,
    load_spec,
    make_run,
    spec_from_dict,
)
from da3c_opt.sweep.store import ResultsTable, read_table
from da3c_opt.sweep.targets import (
    Param,
    SweepTarget,
    available_targets,
    get_target,
    register_target,
)

__all__ = [
    "BACKENDS",
    "MetricStats",
    "Param",
    "ParameterSpec",
    "ResultsTable",
    "RunRecord",
    "RunSpec",
    "RunTask",
    "SweepBackendError",
    "SweepSpec",
    "SweepSummary",
    "SweepTarget",
    "available_targets",
    "execute_run",
    "expand",
    "get_target",
    "load_spec",
    "make_run",
    "read_table",
    "register_target",
    "run_sweep",
    "spec_from_dict",
]
