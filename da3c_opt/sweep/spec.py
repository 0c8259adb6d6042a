"""Sweep specs (TOML) → frozen :class:`SweepSpec`, and their deterministic expansion into runs.

A spec names a registered target (:mod:`da3c_opt.sweep.targets`), overrides some of the target's
defaults (``[base]``), and sweeps parameters over grids or distributions::

    name = "capability_planar"        # optional (default: the file stem)
    description = "..."               # optional
    target = "capability"             # a registered target (da3c_opt.sweep.available_targets())
    seed = 7                          # root seed of the sweep (integer >= 0)
    samples = 40                      # runs per grid point (default 1 when a grid exists)
    metrics = ["magnitude"]           # metrics to keep (default: all the target's metrics)
    imports = ["my_pkg.my_targets"]   # optional modules that register extra targets (runs
                                      #   their code: honoured only with allow_imports=True)

    [base]                            # fixed overrides of the target's defaults
    robot = "planar4_a"

    [parameters.tau_scale]            # one table per swept parameter, exactly one of:
    grid = [0.5, 1.0, 1.5]            #   grid: every value, Cartesian product over grid params
    # dist = "uniform", low = 0.5, high = 1.5          # [low, high), low < high
    # dist = "normal", mean = 1.0, std = 0.1           # optional low / high: truncated by
    #                                                  #   rejection (never clipped)
    # dist = "choice", values = [..], weights = [..]   # weights optional, >= 0, sum > 0

Expansion (:func:`expand`): the grid parameters form a Cartesian product of G points (in the
order the parameters are written, the last one varying fastest); each point is repeated
``samples`` times, so there are G × samples runs. Run ``i`` (grid point ``i // samples``) owns
the seed sequence ``SeedSequence(seed, spawn_key=(i,))`` — the i-th child of
``SeedSequence(seed).spawn(...)`` — from which its distribution parameters are drawn and its own
run seed is generated. Run i therefore gets the same parameters and seed whatever the backend,
the worker count, the order runs finish in, or the number of runs in the sweep.

Each run has a stable ``run_id``: the first 16 hex digits of the SHA-256 of the target name, the
base overrides, the run's parameters and its run seed (JSON, sorted keys). Including the base
overrides (the issue mentions target + parameters + seed) means that editing ``[base]`` never
lets a resumed sweep skip runs that were done under other settings.

The ``name`` names the default output directory, so it must be one plain path component
(:func:`da3c_opt.sweep.outdir.check_name`). ``imports`` executes the listed modules: a spec is
data, so it is refused unless the caller passes ``allow_imports=True`` (``--allow-imports``).

Every check runs here, before any run starts: unknown keys, target, parameter and metric names,
wrong types, empty grids and ranges, bad distributions, a non-positive sample count →
:class:`~da3c_opt.errors.ScenarioError` / :class:`~da3c_opt.errors.UnknownNameError` naming the
field (e.g. ``"parameters.tau_scale.low"``).
"""

from __future__ import annotations

import hashlib
import importlib
import json
import math
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from da3c_opt._toml import check_keys, tomllib
from da3c_opt.errors import Da3cError, ScenarioError, UnknownNameError
from da3c_opt.sweep.outdir import check_name
from da3c_opt.sweep.targets import SweepTarget, get_target

#: directory of the example specs shipped with the package
SPECS_DIR = Path(__file__).resolve().parent / "specs"

DISTRIBUTIONS = ("uniform", "normal", "choice")
_TOP_KEYS = {"name", "description", "target", "seed", "samples", "metrics", "imports", "base"}
_TOP_KEYS |= {"parameters"}
_DIST_KEYS = {
    "uniform": ({"low", "high"}, set()),
    "normal": ({"mean", "std"}, {"low", "high"}),
    "choice": ({"values"}, {"weights"}),
}
#: largest sweep (runs are expanded in memory and the table is one file)
MAX_RUNS = 10_000_000
#: attempts of the rejection sampler of a truncated normal before the spec is declared unusable
_MAX_REJECTIONS = 10_000


@dataclass(frozen=True)
class ParameterSpec:
    """How one parameter is swept.

    Attributes:
        name: the target's parameter name.
        kind: ``"grid"``, ``"uniform"``, ``"normal"`` or ``"choice"``.
        values: grid values or choice values (empty for uniform / normal).
        weights: choice probabilities (normalised; ``None`` = equal).
        low, high: uniform range, or optional truncation bounds of a normal.
        mean, std: normal distribution.
    """

    name: str
    kind: str
    values: tuple[Any, ...] = ()
    weights: tuple[float, ...] | None = None
    low: float | None = None
    high: float | None = None
    mean: float | None = None
    std: float | None = None

    def draw(self, rng: np.random.Generator) -> Any:
        """One value of a distribution parameter (grid parameters are not drawn)."""
        if self.kind == "uniform":
            assert self.low is not None and self.high is not None
            return float(rng.uniform(self.low, self.high))
        if self.kind == "normal":
            assert self.mean is not None and self.std is not None
            lo = -math.inf if self.low is None else self.low
            hi = math.inf if self.high is None else self.high
            for _ in range(_MAX_REJECTIONS):
                x = float(rng.normal(self.mean, self.std))
                if lo <= x <= hi:
                    return x
            raise ScenarioError(  # pragma: no cover - prevented by the acceptance check
                f"parameters.{self.name}", "a normal whose [low, high] has non-negligible mass"
            )
        if self.kind == "choice":
            k = int(rng.choice(len(self.values), p=self.weights))
            return self.values[k]
        raise AssertionError(f"grid parameter {self.name} is not drawn")  # pragma: no cover


@dataclass(frozen=True)
class RunSpec:
    """One run of a sweep.

    Attributes:
        index: position in the sweep (0 … n_runs − 1).
        run_id: stable 16-hex-digit id (see the module docstring).
        seed: the run's own seed (an integer in [0, 2**63)), for the target's randomness.
        params: the swept parameters of this run (name → value), in spec order.
    """

    index: int
    run_id: str
    seed: int
    params: dict[str, Any]


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep spec.

    Attributes:
        name: sweep name (file stem by default).
        target: registered target name.
        seed: root seed (>= 0).
        samples: runs per grid point (>= 1).
        parameters: swept parameters, in file order.
        base: fixed overrides of the target's defaults.
        metrics: metrics kept in the table, in order.
        imports: modules imported (in every worker too) before the target is looked up.
        description: free text.
        source: the file the spec was read from (``None`` when built from a dict).
    """

    name: str
    target: str
    seed: int
    samples: int
    parameters: tuple[ParameterSpec, ...]
    base: dict[str, Any] = field(default_factory=dict)
    metrics: tuple[str, ...] = ()
    imports: tuple[str, ...] = ()
    description: str = ""
    source: Path | None = None

    @property
    def grid_size(self) -> int:
        """Number of grid points G (1 without grid parameters)."""
        return math.prod(len(p.values) for p in self.parameters if p.kind == "grid")

    @property
    def n_runs(self) -> int:
        """Total number of runs, G × samples."""
        return self.grid_size * self.samples

    @property
    def parameter_names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.parameters)

    def config(self, run: RunSpec) -> dict[str, Any]:
        """The full configuration of a run: target defaults ← base ← run parameters."""
        target = get_target(self.target)
        cfg = dict(target.defaults)
        cfg.update(self.base)
        cfg.update(run.params)
        return cfg


# --------------------------------------------------------------------------- loading
def _fail(argument: str, expected: str, value: Any = None) -> ScenarioError:
    return ScenarioError(argument, expected, value)


def _is_number(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _number(raw: Any, name: str) -> float:
    if not _is_number(raw):
        raise _fail(name, f"a finite number, got {_short(raw)}", raw)
    try:
        value = float(raw)
    except OverflowError:  # an integer beyond the float range
        value = math.inf
    if not math.isfinite(value):
        raise _fail(name, f"a number within the float range, got {_short(raw)}", None)
    return value


def _short(value: Any) -> str:
    """``repr`` of a value, cut to 60 characters (a 400-digit integer stays readable)."""
    text = repr(value) if not isinstance(value, int) or abs(value) < 10**50 else "a huge integer"
    return text if len(text) <= 60 else text[:57] + "..."


def _integer(raw: Any, name: str, minimum: int, maximum: int = 2**63 - 1) -> int:
    if isinstance(raw, bool) or not isinstance(raw, int) or not minimum <= raw <= maximum:
        raise _fail(name, f"an integer in [{minimum}, {maximum}], got {_short(raw)}", None)
    return raw


def import_modules(modules: Sequence[str]) -> None:
    """Import target plug-in modules (they register targets when imported)."""
    for mod in modules:
        try:
            importlib.import_module(mod)
        except ImportError as exc:
            raise _fail("imports", f"importable modules; {mod!r} failed: {exc}", mod) from None


def _parameter(name: str, raw: Any, target: SweepTarget) -> ParameterSpec:
    where = f"parameters.{name}"
    if name not in target.parameters:
        raise UnknownNameError(where, name, sorted(target.parameters))
    if not isinstance(raw, Mapping):
        raise _fail(where, "a table with grid = [...] or dist = ...", raw)
    if ("grid" in raw) == ("dist" in raw):
        raise _fail(where, "exactly one of 'grid' or 'dist'", dict(raw))
    if "grid" in raw:
        check_keys(raw, {"grid"}, where, _fail)
        values = raw["grid"]
        if not isinstance(values, list) or not values:
            raise _fail(f"{where}.grid", "a non-empty list of values", values)
        vals = tuple(
            target.check_value(name, v, f"{where}.grid[{i}]") for i, v in enumerate(values)
        )
        return ParameterSpec(name, "grid", values=vals)
    dist = raw["dist"]
    if dist not in DISTRIBUTIONS:
        raise UnknownNameError(f"{where}.dist", str(dist), list(DISTRIBUTIONS))
    required, optional = _DIST_KEYS[dist]
    check_keys(raw, {"dist"} | required | optional, where, _fail)
    missing = sorted(required - set(raw))
    if missing:
        raise _fail(f"{where}.{missing[0]}", f"a value ({dist} needs {sorted(required)})")
    if dist == "choice":
        values = raw["values"]
        if not isinstance(values, list) or not values:
            raise _fail(f"{where}.values", "a non-empty list of values", values)
        vals = tuple(
            target.check_value(name, v, f"{where}.values[{i}]") for i, v in enumerate(values)
        )
        weights = None
        if "weights" in raw:
            w = raw["weights"]
            if not isinstance(w, list) or len(w) != len(vals):
                raise _fail(f"{where}.weights", f"a list of {len(vals)} numbers", w)
            wf = [_number(x, f"{where}.weights[{i}]") for i, x in enumerate(w)]
            if min(wf) < 0.0 or sum(wf) <= 0.0:
                raise _fail(f"{where}.weights", "non-negative numbers with a positive sum", w)
            weights = tuple(x / sum(wf) for x in wf)
        return ParameterSpec(name, "choice", values=vals, weights=weights)
    if target.parameters[name].type is not float:
        raise _fail(
            f"{where}.dist",
            f"grid or choice for a {target.parameters[name].type.__name__} parameter "
            f"({dist} draws real numbers)",
            dist,
        )
    if dist == "uniform":
        low = _number(raw["low"], f"{where}.low")
        high = _number(raw["high"], f"{where}.high")
        if not low < high:
            raise _fail(f"{where}.high", f"high > low (the range [{low}, {high}) is empty)", high)
        if not math.isfinite(high - low):
            raise _fail(f"{where}.high", "a range whose width high - low is a finite float", high)
        target.check_value(name, low, f"{where}.low")
        target.check_value(name, high, f"{where}.high")
        return ParameterSpec(name, "uniform", low=low, high=high)
    mean = _number(raw["mean"], f"{where}.mean")
    std = _number(raw["std"], f"{where}.std")
    if std <= 0.0:
        raise _fail(f"{where}.std", f"a positive standard deviation, got {std}", std)
    if not (math.isfinite(mean + 40.0 * std) and math.isfinite(mean - 40.0 * std)):
        raise _fail(f"{where}.std", "a normal whose draws stay finite (|mean| + 40 std < 1.8e308)")
    nlow = _number(raw["low"], f"{where}.low") if "low" in raw else None
    nhigh = _number(raw["high"], f"{where}.high") if "high" in raw else None
    return _normal(name, where, target, mean, std, nlow, nhigh)


def _normal(
    name: str,
    where: str,
    target: SweepTarget,
    mean: float,
    std: float,
    low: float | None,
    high: float | None,
) -> ParameterSpec:
    if low is not None and high is not None and not low < high:
        raise _fail(f"{where}.high", f"high > low (the range [{low}, {high}] is empty)", high)
    # the truncation must keep enough mass for the rejection sampler (>= 1e-3)
    lo_z = -math.inf if low is None else (low - mean) / std
    hi_z = math.inf if high is None else (high - mean) / std
    mass = 0.5 * (math.erf(hi_z / math.sqrt(2)) - math.erf(lo_z / math.sqrt(2)))
    if mass < 1e-3:
        raise _fail(where, f"[low, high] to hold >= 0.1 % of the normal (holds {mass:.2e})")
    if low is None or high is None:
        # an untruncated side may draw any value: the target's bounds must then be explicit
        target.check_value(name, mean, f"{where}.mean")
        par = target.parameters[name]
        if (low is None and par.low is not None) or (high is None and par.high is not None):
            raise _fail(
                where,
                f"low/high truncation within the parameter's range {par.describe()} "
                "(an untruncated normal would draw outside it)",
            )
    for key, v in (("low", low), ("high", high)):
        if v is not None:
            target.check_value(name, v, f"{where}.{key}")
    return ParameterSpec(name, "normal", low=low, high=high, mean=mean, std=std)


def spec_from_dict(
    data: Mapping[str, Any],
    name: str = "sweep",
    source: Path | None = None,
    allow_imports: bool = False,
) -> SweepSpec:
    """Validate a spec given as a dictionary (the parsed TOML); see the module docstring.

    Args:
        data: the parsed spec.
        name: default name (the file stem).
        source: the file it was read from.
        allow_imports: import the modules of ``imports`` (runs their code); without it a spec
            with ``imports`` is refused.

    Raises:
        ScenarioError, UnknownNameError: naming the field.
    """
    if not isinstance(data, Mapping):
        raise _fail("spec", "a table", data)
    check_keys(data, _TOP_KEYS, "", _fail)
    imports = data.get("imports", [])
    if not isinstance(imports, list) or not all(isinstance(m, str) for m in imports):
        raise _fail("imports", "a list of module names", imports)
    if imports and not allow_imports:
        raise _fail(
            "imports",
            "no imports: importing a module runs its code, so a spec's imports are honoured "
            "only with --allow-imports (allow_imports=True), never in a dry run",
            imports,
        )
    import_modules(imports)
    if "target" not in data:
        raise _fail("target", "a target name (see da3c_opt.sweep.available_targets())")
    target = get_target(data["target"])
    sweep_name = check_name(data.get("name", name))
    description = data.get("description", "")
    if not isinstance(description, str):
        raise _fail("description", "a string", description)
    seed = _integer(data.get("seed", 0), "seed", 0)

    base_raw = data.get("base", {})
    if not isinstance(base_raw, Mapping):
        raise _fail("base", "a table of parameter overrides", base_raw)
    base: dict[str, Any] = {}
    for key, value in base_raw.items():
        if key not in target.parameters:
            raise UnknownNameError(f"base.{key}", key, sorted(target.parameters))
        base[key] = target.check_value(key, value, f"base.{key}")

    params_raw = data.get("parameters", {})
    if not isinstance(params_raw, Mapping):
        raise _fail("parameters", "a table of [parameters.NAME] tables", params_raw)
    parameters = []
    for key, raw in params_raw.items():
        if key in base:
            raise _fail(f"parameters.{key}", "a parameter not also fixed in [base]", key)
        parameters.append(_parameter(key, raw, target))
    has_grid = any(p.kind == "grid" for p in parameters)
    has_dist = any(p.kind != "grid" for p in parameters)
    if "samples" in data:
        samples = _integer(data["samples"], "samples", 1)
    elif has_dist or not has_grid:
        raise _fail("samples", "the number of runs (an integer >= 1)")
    else:
        samples = 1

    metrics_raw = data.get("metrics", list(target.metrics))
    if not isinstance(metrics_raw, list) or not metrics_raw:
        raise _fail("metrics", "a non-empty list of metric names", metrics_raw)
    for m in metrics_raw:
        if m not in target.metrics:
            raise UnknownNameError("metrics", str(m), list(target.metrics))
    if len(set(metrics_raw)) != len(metrics_raw):
        raise _fail("metrics", "distinct metric names", metrics_raw)

    spec = SweepSpec(
        name=sweep_name,
        target=target.name,
        seed=seed,
        samples=samples,
        parameters=tuple(parameters),
        base=base,
        metrics=tuple(metrics_raw),
        imports=tuple(imports),
        description=description,
        source=source,
    )
    if spec.n_runs > MAX_RUNS:
        raise _fail(
            "samples",
            f"at most {MAX_RUNS} runs in one sweep (grid {spec.grid_size} × samples "
            f"{spec.samples} = {spec.n_runs}); split it into several specs",
            spec.samples,
        )
    if target.check is not None:
        _check_combinations(spec, target)
    return spec


#: a target's combination check runs on every run of sweeps up to this size (else on the first
#: run of every grid point)
MAX_CHECKED_RUNS = 5000


def _check_combinations(spec: SweepSpec, target: SweepTarget) -> None:
    """Run the target's combination check (e.g. δ < F_max) on the runs' configurations."""
    if spec.n_runs <= MAX_CHECKED_RUNS:
        indices: Sequence[int] = range(spec.n_runs)
    else:
        indices = range(0, spec.n_runs, spec.samples)[:MAX_CHECKED_RUNS]
    for i in indices:
        run = make_run(spec, i)
        try:
            target.check_config(spec.config(run))
        except ScenarioError as exc:
            raise ScenarioError(
                exc.argument,
                f"{exc.expected} — in run {i} with parameters {run.params}",
                exc.value,
            ) from None


def resolve_spec_path(spec: str | Path) -> Path:
    """A spec path, or the name of a spec shipped with the package (``da3c_opt/sweep/specs``)."""
    path = Path(spec)
    if path.is_file():
        return path
    shipped = SPECS_DIR / f"{spec}.toml"
    if not path.suffix and shipped.is_file():
        return shipped
    known = sorted(p.stem for p in SPECS_DIR.glob("*.toml"))
    raise ScenarioError("spec", f"an existing TOML file or a shipped spec {known}", str(spec))


def load_spec(spec: str | Path, allow_imports: bool = False) -> SweepSpec:
    """Read and validate a sweep spec file (or a shipped spec by name); ``allow_imports`` as in
    :func:`spec_from_dict`."""
    path = resolve_spec_path(spec)
    data = read_toml(path, "spec")
    return spec_from_dict(data, name=path.stem, source=path, allow_imports=allow_imports)


#: largest spec file read [bytes]
MAX_SPEC_BYTES = 1 << 24


def read_toml(path: Path, argument: str) -> dict[str, Any]:
    """Parse a TOML file; unreadable, oversized, undecodable, invalid or absurdly nested files
    raise :class:`ScenarioError` on ``argument``."""
    try:
        with open(path, "rb") as f:
            raw = f.read(MAX_SPEC_BYTES + 1)
    except OSError as exc:
        raise _fail(argument, f"a readable file; {path}: {exc.strerror}", str(path)) from None
    if len(raw) > MAX_SPEC_BYTES:
        raise _fail(argument, f"a file of at most {MAX_SPEC_BYTES} bytes", str(path))
    try:
        return tomllib.loads(raw.decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise _fail(argument, f"UTF-8 text in {path} ({exc.reason})", str(path)) from None
    except tomllib.TOMLDecodeError as exc:
        raise _fail(argument, f"valid TOML in {path} ({exc})", str(path)) from None
    except RecursionError:
        raise _fail(argument, f"TOML in {path} nested less deeply", str(path)) from None


# --------------------------------------------------------------------------- expansion
def _jsonable(value: Any) -> Any:
    if isinstance(value, (np.floating, np.integer, np.bool_)):
        return value.item()
    return value


def run_id_of(target: str, base: Mapping[str, Any], params: Mapping[str, Any], seed: int) -> str:
    """Stable id of a run: SHA-256 of (target, base, params, seed) as sorted JSON, 16 hex digits."""
    payload = json.dumps(
        {
            "target": target,
            "base": {k: _jsonable(v) for k, v in base.items()},
            "params": {k: _jsonable(v) for k, v in params.items()},
            "seed": int(seed),
        },
        sort_keys=True,
        separators=(",", ":"),
    )
    return hashlib.sha256(payload.encode("utf-8")).hexdigest()[:16]


def make_run(spec: SweepSpec, index: int) -> RunSpec:
    """Run ``index`` of the sweep (deterministic; independent of the other runs)."""
    if isinstance(index, bool) or not isinstance(index, int) or not 0 <= index < spec.n_runs:
        raise _fail("index", f"an integer in [0, {spec.n_runs})", index)
    grid = [p for p in spec.parameters if p.kind == "grid"]
    point = index // spec.samples
    grid_values: dict[str, Any] = {}
    for p in reversed(grid):  # last grid parameter varies fastest
        point, k = divmod(point, len(p.values))
        grid_values[p.name] = p.values[k]
    ss = np.random.SeedSequence(spec.seed, spawn_key=(index,))
    param_ss, run_ss = ss.spawn(2)
    rng = np.random.default_rng(param_ss)
    params: dict[str, Any] = {}
    for p in spec.parameters:  # draws in spec order, one stream per run
        params[p.name] = grid_values[p.name] if p.kind == "grid" else p.draw(rng)
    seed = int(run_ss.generate_state(1, dtype=np.uint64)[0] >> np.uint64(1))
    return RunSpec(index, run_id_of(spec.target, spec.base, params, seed), seed, params)


def iter_runs(spec: SweepSpec) -> Iterator[RunSpec]:
    """The runs of the sweep one at a time, in index order (memory independent of the size)."""
    for i in range(spec.n_runs):
        yield make_run(spec, i)


def expand(spec: SweepSpec) -> list[RunSpec]:
    """All runs of the sweep, in index order."""
    runs = list(iter_runs(spec))
    ids = {r.run_id for r in runs}
    if len(ids) != len(runs):  # pragma: no cover - a 64-bit hash collision
        raise Da3cError("two runs of the sweep have the same run_id")
    return runs


__all__ = [
    "DISTRIBUTIONS",
    "SPECS_DIR",
    "ParameterSpec",
    "RunSpec",
    "SweepSpec",
    "expand",
    "import_modules",
    "iter_runs",
    "load_spec",
    "make_run",
    "read_toml",
    "resolve_spec_path",
    "run_id_of",
    "spec_from_dict",
]
