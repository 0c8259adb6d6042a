"""The safety probes of a random team run on the generated engine (computed from its logs
afterwards, :mod:`da3c_opt.reliability.generated_run`) equal the team loop's hooks on arm teams
with the robust law on a delayed, lossy bus."""

import numpy as np
import pytest

from da3c_opt.reliability import check_safety, random_case, simulate_perturbed
from da3c_opt.reliability.generated_run import generated_reason
from da3c_opt.reliability.perturbed import Perturbation

KW = {"delays": (0.0, 0.05, 0.1, 0.2), "drops": (0.0, 0.5), "adaptation": "robust"}


def test_arm_team_probes_equal_the_loops():
    """Seed 26: three arms, box saturation, 50 ms and drop 0.5, the robust law (its leak window
    state starts at t_late = −inf, which is not a gain; no arm saturates within 0.3 s, so no
    message is sent and it stays −inf). Both the arms' torque-polytope ratios and the
    finiteness verdict equal the loop's. About 10 s of CPU: the loop's side is the Python arms."""
    case = random_case(26, 0.3, **KW)
    p = case.params
    assert p["arms"] and p["saturation"] == "box" and p["delay"] == 0.05 and p["drop"] == 0.5
    assert generated_reason(case, Perturbation(), None) is None
    pa = simulate_perturbed(case, truncate=True, engine="python")
    pb = simulate_perturbed(case, truncate=True, engine="generated")
    assert pa.gains_finite and pb.gains_finite
    assert pa.poly_ratio.max() < 0.999 * check_safety(pa).max_box_ratio  # not the box
    np.testing.assert_allclose(pb.poly_ratio, pa.poly_ratio, rtol=1e-9, atol=1e-12)
    ra, rb = check_safety(pa), check_safety(pb)
    assert (ra.finite, ra.violations, ra.messages) == (rb.finite, rb.violations, rb.messages)
    assert rb.max_force_ratio == pytest.approx(ra.max_force_ratio, rel=1e-9)


def _with_events(case, events):
    import dataclasses

    return dataclasses.replace(case, scenario=dataclasses.replace(case.scenario, events=events))


@pytest.mark.parametrize("seed", [4, 22], ids=["box", "polytope"])
def test_events_run_on_the_generated_engine_with_the_loops_probes(seed):
    """Fixed force polygons (seed 4: box, 50 ms, drop 0.5; seed 22: polytope, 100 ms) with a
    capability drop of robot B (× 0.4 at 0.1 s) and robot A switched off at 0.3 s: the run goes
    to the generated engine and its probes (the scaled polygon, zero once off) equal the loop's."""
    from da3c_opt.team.scenario import EventSpec

    events = (EventSpec(0.1, "force_scale", 0.4, "B"), EventSpec(0.3, "robot_off", 0.0, "A"))
    case = _with_events(random_case(seed, 0.4, **KW), events)
    assert not case.params["arms"] and case.params["delay"] > 0
    assert generated_reason(case, Perturbation(), None) is None
    pa = simulate_perturbed(case, truncate=True, engine="python")
    pb = simulate_perturbed(case, truncate=True, engine="casadi")
    assert not np.asarray(pa.run.active)[-1, 0] and pa.poly_ratio[-1, 0] == 0.0
    assert pa.virtual_tau_ratio is not None and pb.virtual_tau_ratio is not None
    np.testing.assert_allclose(pb.poly_ratio, pa.poly_ratio, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(pb.virtual_tau_ratio, pa.virtual_tau_ratio, rtol=1e-9, atol=1e-12)
    ra, rb = check_safety(pa), check_safety(pb)
    assert (ra.finite, ra.violations, ra.messages) == (rb.finite, rb.violations, rb.messages)
    assert rb.max_force_ratio == pytest.approx(ra.max_force_ratio, rel=1e-9)


def test_arm_events_probes_equal_the_loops():
    """Seed 26's arms with robot B's limits × 0.4 from 0.1 s: the scaled torque polytopes."""
    from da3c_opt.team.scenario import EventSpec

    case = _with_events(random_case(26, 0.3, **KW), (EventSpec(0.1, "force_scale", 0.4, "B"),))
    assert generated_reason(case, Perturbation(), None) is None
    pa = simulate_perturbed(case, truncate=True, engine="python")
    pb = simulate_perturbed(case, truncate=True, engine="generated")
    np.testing.assert_allclose(pb.poly_ratio, pa.poly_ratio, rtol=1e-9, atol=1e-12)
    assert pa.poly_ratio[-1, 1] > 1.5 * pa.poly_ratio[40, 1]  # the drop shows in the ratio
    ra, rb = check_safety(pa), check_safety(pb)
    assert (ra.finite, ra.violations) == (rb.finite, rb.violations)
