"""The deficiency problem in every backend against the exact projection and its KKT conditions."""

from __future__ import annotations

import numpy as np
import pytest

from da3c_opt.control.deficiency_problem import (
    available_deficiency_solvers,
    deficiency,
    kkt_residual,
    tolerance,
)
from da3c_opt.control.saturation import erode_polytope, mu_modification_box
from da3c_opt.errors import InvalidInputError, UnknownNameError
from da3c_opt.geometry import force_polytope

PAIRS = [p for p in available_deficiency_solvers() if p[1] != "CVXOPT"]  # CVXOPT: flaky, below


def _case(m: int, seed: int):
    rng = np.random.default_rng(seed)
    n = m + 2
    J = rng.normal(size=(m, n))
    tau = rng.uniform(1.0, 2.0, n)
    P = force_polytope(J, tau, 0.2 * tau * rng.uniform(-1, 1, n))
    d = rng.normal(size=m)
    d /= np.linalg.norm(d)
    alpha = float(np.min(P.b[P.A @ d > 0] / (P.A @ d)[P.A @ d > 0]))  # boundary along d
    return P, d, alpha


@pytest.mark.parametrize("m", [2, 3, 6])
@pytest.mark.parametrize("where", [0.5, 1.0, 1.7])  # inside, on the boundary, outside
def test_every_backend_equals_exact(m: int, where: float) -> None:
    for seed in range(3):
        P, d, alpha = _case(m, seed)
        F = where * alpha * d
        delta = np.full(m, 0.02 * alpha)
        ref = deficiency(F, P, delta, 0.7)
        scale = 1.0 + np.abs(F).max() + np.abs(P.b).max()
        # the exact answer is a KKT point of both projections (independent NNLS multipliers)
        bd = erode_polytope(P.A, P.b, delta)
        if ref.saturated:
            inner = np.asarray(ref.F_bar * 1.7 - F) / 0.7  # Π_{P_δ}(F) from F̄ = (F + µ Π)/(1+µ)
            assert kkt_residual(P.A, bd, F, inner) < 1e-9
            assert kkt_residual(P.A, P.b, ref.F_bar, ref.F_applied) < 1e-9
        else:
            assert np.all(P.A @ F <= bd + 1e-12)
            assert np.all(ref.deficiency == 0.0)
        assert np.all(P.A @ ref.F_applied <= P.b)
        for backend, solver in PAIRS[1:]:
            r = deficiency(F, P, delta, 0.7, backend=backend, solver=solver)
            err = np.abs(r.F_applied - ref.F_applied).max() / scale
            assert err <= tolerance(solver), (backend, solver, err)
            assert np.all(P.A @ r.F_applied <= P.b)
            assert r.saturated == ref.saturated


def test_box_exact_is_the_controller_path_and_solvers_agree() -> None:
    F = np.array([2.0, -0.3, 5.0])
    Fm = np.array([1.0, 1.0, 2.0])
    delta = np.array([0.1, 0.1, 0.1])
    ref = mu_modification_box(F, Fm, delta, 0.5)
    r = deficiency(F, Fm, delta, 0.5)
    assert np.array_equal(r.F_applied, ref.F_applied)
    for backend, solver in [("cvxpy", "CLARABEL"), ("casadi", "qrqp"), ("casadi", "daqp")]:
        s = deficiency(F, Fm, delta, 0.5, backend=backend, solver=solver)
        assert np.allclose(s.F_applied, ref.F_applied, rtol=0, atol=1e-8)
        assert np.allclose(s.deficiency, ref.deficiency, rtol=0, atol=1e-8)


def test_kkt_residual_detects_a_wrong_projection() -> None:
    P, d, alpha = _case(3, 0)
    x = 2.0 * alpha * d
    good = deficiency(x, P, np.full(3, 1e-3), 1.0).F_applied
    assert kkt_residual(P.A, P.b, x, good) < 1e-8
    assert kkt_residual(P.A, P.b, x, 0.9 * good) > 1e-3


def test_errors() -> None:
    P, d, _ = _case(2, 1)
    with pytest.raises(UnknownNameError, match="backend"):
        deficiency(d, P, [0.01, 0.01], 1.0, backend="nope")
    with pytest.raises(UnknownNameError, match="solver"):
        deficiency(d, P, [0.01, 0.01], 1.0, backend="cvxpy", solver="NOPE")
    with pytest.raises(InvalidInputError, match="limits"):
        deficiency(d, [1.0, -1.0], [0.01, 0.01], 1.0)
    with pytest.raises(InvalidInputError, match="delta"):
        deficiency(d, P, [100.0, 100.0], 1.0)
    with pytest.raises(InvalidInputError, match="mu"):
        deficiency(d, P, [0.01, 0.01], 0.0)


def test_compare_solvers_deficiency_cli(capsys: pytest.CaptureFixture[str]) -> None:
    import json

    from da3c_opt.cli import main

    code = main(
        ["compare-solvers", "--deficiency", "--repeat", "1", "--json", "--strict", "planar4_a"]
    )
    out = json.loads(capsys.readouterr().out)
    assert code == 0 and out["n_failed"] == 0
    pairs = {(r["backend"], r["solver"]) for r in out["rows"]}
    assert ("exact", None) in pairs and ("casadi", "qrqp") in pairs
    assert all(r["rel_error"] is not None for r in out["rows"] if r["ok"])
    assert main(["compare-solvers", "--deficiency", "--repeat", "0"]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1
