"""CasADi expression of one robot's gain update in the generated team step: every adaptation
law of :mod:`da3c_opt.control.adaptation`, explicit or semi-implicit Euler, or frozen gains.

The operations mirror :meth:`da3c_opt.control.adaptation.GainUpdater.theta_step` and
``K_f_step`` (via :func:`~da3c_opt.control.adaptation.gain_step`) in the same order, on
Θ = [K_x; K_r; K_n; W_φ] (nz, f) and K_f (f, d) (``eqn:adaptive_law``):

1. direction g = z (eᵀ P B̂_k) (nz, f), divided by 1 + κ zᵀz when normalised (for K_f:
   ΔF_k (eᵀ P B*), divided by 1 + κ ΔFᵀΔF, with the sign of K̇_f = Γ_f ΔF eᵀ P B*);
2. Θ − dt Γ g: Γ diagonal (the layout's ``gamma`` vector) or, with ``gamma_matrix``, dense per
   gain block (Γ_x, Γ_r, Γ_n, Γ_φ; the zero blocks of the Python (nz, nz) Γ add exact zeros,
   so summing inside the blocks gives the same numbers); K_f always with the dense (f, f) Γ_f;
3. the implicit leak (E + dt λ Γ)(Θ⁺ − Θ_0) = Θ − Θ_0 − dt Γ g when the leak acts and
   λ = σ + ν ‖eᵀ P B‖ > 0 (for K_f ‖eᵀ P B*‖): a division per row with diagonal Γ (as
   NumPy), and with a dense Γ the solve through Γ = V diag(γ) Vᵀ (precomputed in Python:
   (E + c Γ)⁻¹ = V diag(1 / (1 + c γ)) Vᵀ, no per-step factorisation; equal to NumPy's LU
   solve up to rounding);
4. the projection: every entry clipped to ±bound of its gain block (:class:`~da3c_opt.control.
   adaptation.GainBounds`); K_f is updated only while saturated or leaking (then clipped too).

Integration (``AdaptationLayout.integration``): ``semi_implicit`` — the output F = zᵀΘ⁺ and
the broadcast K_f⁺ᵀΔF use the updated gains; ``explicit`` — they use Θ, K_f of the step start,
and the update is the one :meth:`~da3c_opt.control.AdaptiveController.advance` makes; ``frozen``
(``adapt=False``) — no update.

Leak time logic (``leak``): ``none`` (σ = ν = 0), ``always`` (``leak_window`` None), or
``windowed``: the leak acts at t only while t < t_late, where t_late (one state entry per
robot, initially −inf) becomes t + ``leak_window`` when a message older than dt / 2 is
delivered (:meth:`~da3c_opt.control.adaptation.GainUpdater.saw_late`). With semi-implicit
gains, "leaking" is read before this step's messages (:meth:`compute`), with explicit gains
after them (:meth:`advance`), as in the Python controller.

Interface to the bus (what a delayed bus connects): :func:`leak_state` takes ``age``, the
largest age t − t_pub [s] of the deficiency messages delivered to this robot at t (an SX
scalar). On the lossless zero-delay bus every age is exactly 0, t_late stays −inf and the
``robust`` law is the projection alone: the team step passes age 0, and the engine builds the
layout without the window (:func:`da3c_opt.team.generated_adaptation.adaptation_layout` with
``late_messages=False``: same numbers, smaller function). A delayed bus builds it with
``late_messages=True`` and passes, in ``team_step._robot_step``, the largest age of what it
delivers to robot k at step t (aware robots; the agnostic one receives nothing), known before
the gains are updated (from the bus state at the step start plus this step's zero-delay
messages); nothing else changes. The windowed layout also adds the per-step input t [s]
(``t_k = k dt`` computed in Python, one row appended to U) and the state t_late.

Layout entries (appended per robot, :meth:`AdaptationLayout.param_sizes`): ``gamma_blocks``
(Γ_x, Γ_r, Γ_n, Γ_φ row-major), ``gamma_V``, ``gamma_ev`` (their eigenvectors, eigenvalues)
with a dense Γ and a leak; ``gamma_f_V``, ``gamma_f_ev`` with a leak; ``theta_lim`` (nz),
``K_f_lim`` (1) with the projection; ``kappa`` (1) normalised; ``sigma``, ``nu``, ``theta0``
(nz f), ``K_f0`` (f d) with a leak; ``window`` [s] (1) windowed. State: ``late`` (1) windowed.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import casadi as ca

from da3c_opt.errors import InvalidInputError

#: how the gains move: ``AdaptiveConfig.integration``, or ``frozen`` for ``adapt=False``
GAIN_MODES = ("semi_implicit", "explicit", "frozen")
#: when the leak (σ, ν) acts: never, always, within ``leak_window`` of a late message
LEAKS = ("none", "always", "windowed")


@dataclass(frozen=True)
class AdaptationLayout:
    """Structure of the gain update (module docstring); the law's constants are parameters,
    so one compiled function serves every law of the same structure. The default is the
    paper's semi-implicit law with diagonal Γ (no entries added to the team layout)."""

    integration: str = "semi_implicit"
    gamma_matrix: bool = False
    projection: bool = False
    normalized: bool = False
    leak: str = "none"

    def __post_init__(self) -> None:
        if self.integration not in GAIN_MODES:
            raise InvalidInputError("integration", f"one of {GAIN_MODES}", self.integration)
        if self.leak not in LEAKS:
            raise InvalidInputError("leak", f"one of {LEAKS}", self.leak)

    @property
    def timed(self) -> bool:
        """True when the step needs t (per-step input) and t_late (state): windowed leak."""
        return self.leak == "windowed"

    @property
    def tag(self) -> str:
        """Suffix of the compiled function's name ('' for the default layout)."""
        if self == AdaptationLayout():
            return ""
        flags = "".join(
            c
            for c, on in (("m", self.gamma_matrix), ("p", self.projection), ("n", self.normalized))
            if on
        )
        return f"_{self.integration[0]}{self.leak[0]}{flags}"

    def param_sizes(self, blocks: Sequence[int], f: int, d: int) -> dict[str, int]:
        """Per-robot parameter entries for gain blocks of ``blocks`` rows (nz = their sum),
        force dimension f and state dimension d (module docstring)."""
        nz = sum(blocks)
        sq = sum(s * s for s in blocks)
        out: dict[str, int] = {}
        if self.integration == "frozen":
            return out
        leak = self.leak != "none"
        if self.gamma_matrix:
            out["gamma_blocks"] = sq
            if leak:
                out["gamma_V"] = sq
                out["gamma_ev"] = nz
        if leak:
            out["gamma_f_V"] = f * f
            out["gamma_f_ev"] = f
        if self.projection:
            out["theta_lim"] = nz
            out["K_f_lim"] = 1
        if self.normalized:
            out["kappa"] = 1
        if leak:
            out["sigma"] = 1
            out["nu"] = 1
            out["theta0"] = nz * f
            out["K_f0"] = f * d
        if self.timed:
            out["window"] = 1
        return out

    @property
    def state_size(self) -> int:
        """Per-robot state entries (t_late when windowed)."""
        return 1 if self.timed else 0


def _dot(a: Sequence[Any], b: Sequence[Any]) -> Any:
    """Σ a_i b_i in index order."""
    acc = a[0] * b[0]
    for i in range(1, len(a)):
        acc = acc + a[i] * b[i]
    return acc


def _and(a: Any, b: Any) -> Any:
    """a ∧ b for SX or Python booleans."""
    if isinstance(a, bool):
        return b if a else False
    return ca.logic_and(a, b)


def _or(a: Any, b: Any) -> Any:
    """a ∨ b for SX or Python booleans."""
    if isinstance(b, bool):
        a, b = b, a
    if isinstance(a, bool):
        return True if a else b
    return ca.logic_or(a, b)


def _select(cond: Any, a: Any, b: Any) -> Any:
    """a where cond else b (cond SX or a Python bool)."""
    if isinstance(cond, bool):
        return a if cond else b
    return ca.if_else(cond, a, b)


def leak_state(
    layout: AdaptationLayout, P: dict[str, Any], dt: Any, t: Any, late: Any, age: Any, aware: bool
) -> tuple[Any, Any]:
    """(leaking, t_late⁺) of one robot at t [s] (module docstring): ``leaking`` the condition
    under which the leak acts in this step's update (SX or a Python bool), t_late⁺ the state
    after this step's messages of largest age ``age`` [s] (None without a window)."""
    if layout.leak == "none" or layout.integration == "frozen":
        return False, late
    if layout.leak == "always":
        return True, late
    late_next = late
    if aware:  # GainUpdater.saw_late from AdaptiveController.advance
        late_next = ca.if_else(age > 0.5 * dt, t + P["window"][0], late)
    seen = late if layout.integration == "semi_implicit" else late_next
    return t < seen, late_next


def _leak_rows(
    new: list[list[Any]],
    base: Any,
    c: Any,
    diag: Any,
    eig: list[tuple[int, int, Any, Any]],
) -> list[list[Any]]:
    """base + (E + c Γ)⁻¹ (new − base) for rows ``new`` (n, m), ``base`` flat row-major:
    diagonal Γ ``diag`` (n,), or the eigen-blocks ``eig`` (offset, size, V row-major, γ)."""
    m = len(new[0])
    r = [[new[i][j] - base[i * m + j] for j in range(m)] for i in range(len(new))]
    if diag is not None:
        return [
            [base[i * m + j] + r[i][j] / (1.0 + c * diag[i]) for j in range(m)]
            for i in range(len(new))
        ]
    out = [list(row) for row in new]
    for o, s, V, ev in eig:
        for j in range(m):
            y = [
                _dot([V[a * s + q] for a in range(s)], [r[o + a][j] for a in range(s)])
                for q in range(s)
            ]
            y = [y[q] / (1.0 + c * ev[q]) for q in range(s)]
            for i in range(s):
                out[o + i][j] = base[(o + i) * m + j] + _dot([V[i * s + q] for q in range(s)], y)
    return out


def _direction(layout: AdaptationLayout, a: Sequence[Any], b: Sequence[Any], P: Any) -> Any:
    """a bᵀ as rows, divided by 1 + κ aᵀa when normalised (``AdaptationLaw.direction``;
    ``direction_f`` up to its sign, which K_f_step's + dt Γ_f carries)."""
    g = [[ai * bj for bj in b] for ai in a]
    if layout.normalized:
        den = 1.0 + P["kappa"][0] * _dot(a, a)
        g = [[v / den for v in row] for row in g]
    return g


def _leak(
    layout: AdaptationLayout,
    new: list[list[Any]],
    base: str,
    v: Sequence[Any],
    dt: Any,
    leaking: Any,
    P: dict[str, Any],
    diag: Any,
    eig: list[tuple[int, int, Any, Any]],
) -> tuple[list[list[Any]] | None, Any]:
    """(rows after the implicit leak of rate λ = σ + ν ‖v‖ (``AdaptationLaw.leak``), the
    condition it acts under: leaking and λ > 0), or (None, False) without a leak; ``base``
    names the parameter of the initial gains."""
    if layout.leak == "none":
        return None, False
    lam = P["sigma"][0] + P["nu"][0] * ca.sqrt(_dot(v, v))
    return _leak_rows(new, P[base], dt * lam, diag, eig), _and(leaking, lam > 0.0)


def _finish(
    new: list[list[Any]],
    leaked: list[list[Any]] | None,
    on: Any,
    lim: Any,
) -> list[list[Any]]:
    """The leak where it acts (``on``), then the projection onto ±``lim`` (per row, or one
    bound)."""
    if leaked is not None:
        new = [
            [_select(on, a, b) for a, b in zip(la, na, strict=True)]
            for la, na in zip(leaked, new, strict=True)
        ]
    if lim is not None:
        new = [[ca.fmin(ca.fmax(v, -lim(i)), lim(i)) for v in row] for i, row in enumerate(new)]
    return new


def _to_sx(rows: list[list[Any]]) -> Any:
    out = ca.SX.zeros(len(rows), len(rows[0]))
    for i, row in enumerate(rows):
        for j, v in enumerate(row):
            out[i, j] = v
    return out


def _offsets(blocks: Sequence[int]) -> list[tuple[int, int, int]]:
    """(row offset, size, offset in the flat block parameters) of each non-empty block."""
    out, o, g = [], 0, 0
    for s in blocks:
        if s:
            out.append((o, s, g))
        o += s
        g += s * s
    return out


def theta_step(
    layout: AdaptationLayout,
    blocks: Sequence[int],
    theta: Any,
    z: Sequence[Any],
    w: Sequence[Any],
    dt: Any,
    P: dict[str, Any],
    leaking: Any,
) -> tuple[Any, Any]:
    """(Θ of the output, Θ⁺) (nz, f) SX for the regressor z (nz), w = eᵀ P B̂_k (f), the
    robot's parameters P (name → SX vector, :meth:`AdaptationLayout.param_sizes` and
    ``gamma``) and the leak condition of :func:`leak_state` (module docstring)."""
    if layout.integration == "frozen":
        return theta, theta
    nz, nf = len(z), len(w)
    g = _direction(layout, z, w, P)
    if not layout.gamma_matrix:
        gam = P["gamma"]
        new = [[theta[i, j] - dt * (gam[i] * g[i][j]) for j in range(nf)] for i in range(nz)]
    else:
        G = P["gamma_blocks"]
        new = [[theta[i, j] for j in range(nf)] for i in range(nz)]
        for o, s, go in _offsets(blocks):
            for i in range(s):
                row = [G[go + i * s + m] for m in range(s)]
                for j in range(nf):
                    new[o + i][j] = theta[o + i, j] - dt * _dot(
                        row, [g[o + m][j] for m in range(s)]
                    )
    if layout.gamma_matrix and layout.leak != "none":
        eig = [
            (o, s, P["gamma_V"][go : go + s * s], P["gamma_ev"][o : o + s])
            for o, s, go in _offsets(blocks)
        ]
        leaked, on = _leak(layout, new, "theta0", w, dt, leaking, P, None, eig)
    else:
        leaked, on = _leak(layout, new, "theta0", w, dt, leaking, P, P["gamma"], [])
    lim = (lambda i: P["theta_lim"][i]) if layout.projection else None
    th_new = _to_sx(_finish(new, leaked, on, lim))
    return (th_new if layout.integration == "semi_implicit" else theta), th_new


def K_f_step(
    layout: AdaptationLayout,
    K_f: Any,
    dF: Sequence[Any],
    ws: Sequence[Any],
    sat: Any,
    dt: Any,
    P: dict[str, Any],
    leaking: Any,
) -> tuple[Any, Any]:
    """(K_f of the broadcast, K_f⁺) (f, d) SX for the deficiency ΔF (f), ws = eᵀ P B* (d),
    saturated flag ``sat`` (SX), parameters P (with ``gamma_f``) and the leak condition of
    :func:`leak_state`; K_f moves only while saturated or leaking (module docstring)."""
    if layout.integration == "frozen":
        return K_f, K_f
    nf, nd = len(dF), len(ws)
    q = _direction(layout, dF, ws, P)
    Gf = P["gamma_f"]
    new = [
        [
            K_f[i, j] + dt * _dot([Gf[i * nf + m] for m in range(nf)], [q[m][j] for m in range(nf)])
            for j in range(nd)
        ]
        for i in range(nf)
    ]
    eig = [(0, nf, P["gamma_f_V"], P["gamma_f_ev"])] if layout.leak != "none" else []
    leaked, on = _leak(layout, new, "K_f0", ws, dt, leaking, P, None, eig)
    lim = (lambda i: P["K_f_lim"][0]) if layout.projection else None
    rows = _finish(new, leaked, on, lim)
    update = _or(sat, leaking)
    Kf_new = _to_sx(
        [[_select(update, v, K_f[i, j]) for j, v in enumerate(row)] for i, row in enumerate(rows)]
    )
    return (Kf_new if layout.integration == "semi_implicit" else K_f), Kf_new


__all__ = ["GAIN_MODES", "LEAKS", "AdaptationLayout", "K_f_step", "leak_state", "theta_step"]
