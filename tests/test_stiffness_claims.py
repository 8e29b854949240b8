"""Each claim of the stiffness experiment's learning half (Fig. 4–5) fails for demonstrations
that should fail it; the stability of SEDS is a check, not a finding."""

import numpy as np

from compliant.data import Demonstration, DemoSet
from compliant.data.synthetic import (
    CONSTRAINED_GOAL,
    CONSTRAINED_START,
    POINT_TO_POINT_GOAL,
    POINT_TO_POINT_START,
)
from compliant.experiments.stiffness import (
    _fig4,
    _fig5,
    fig4_claim,
    fig5_claim,
    learning_check,
)


def _min_jerk(u):
    return u**3 * (10.0 - 15.0 * u + 6.0 * u**2)


def _demos(t, paths) -> DemoSet:
    """Demonstrations with finite-difference velocities, at rest at the end."""
    out = []
    for x in paths:
        dx = np.gradient(x, t, axis=0, edge_order=2)
        dx[-1] = 0.0
        out.append(Demonstration(t, x, dx=dx))
    return DemoSet(out)


def test_fig4_claim_fails_for_demonstrations_of_uniform_spread():
    """Fig. 4's three bowed paths, but shifted sideways by ±4 cm along their whole length:
    the spread at the ends equals the spread in the middle."""
    t = np.linspace(0.0, 4.0, 200)
    s = _min_jerk(t / 4.0)[:, None]
    line = CONSTRAINED_GOAL - CONSTRAINED_START
    normal = np.array([-line[1], line[0]]) / np.linalg.norm(line)
    bow = 0.06 * np.sin(np.pi * s) ** 2 * normal
    paths = [CONSTRAINED_START + o * normal + s * line + bow for o in (-0.04, 0.0, 0.04)]
    m4, _ = _fig4(True, 0, _demos(t, paths))
    assert m4["stiffness_ends_over_middle"] < 1.5
    assert fig4_claim(m4).holds is False


def test_fig5_claim_fails_for_demonstrations_whose_spread_grows_towards_the_goal():
    """The reverse of Fig. 5: one start, ends spread by 1.5 cm (SEDS goes to their mean)."""
    rng = np.random.default_rng(0)
    t = np.linspace(0.0, 3.0, 200)
    s = _min_jerk(t / 3.0)[:, None]
    x0, g = np.asarray(POINT_TO_POINT_START), np.asarray(POINT_TO_POINT_GOAL)
    paths = [x0 + s * (g + rng.normal(0.0, 0.015, 3) - x0) for _ in range(6)]
    m5, _ = _fig5(True, 0, _demos(t, paths))
    assert m5["stiffness_time_correlation"] < 0.5
    assert fig5_claim(m5).holds is False


def test_stability_is_a_check_that_fails_for_an_unstable_system():
    good = {"max_eig_sym_A": -0.1, "target_error_m": 1e-6}
    assert learning_check(good, good).holds
    assert not learning_check({**good, "max_eig_sym_A": 0.01}, good).holds
    assert not learning_check(good, {**good, "target_error_m": 0.01}).holds


def test_lpvds_meets_the_fig4_and_fig5_claims_and_its_lmi_is_the_check():
    # The stiffness of Eq. 16–20 from LPV-DS's position GMM: the same findings as SEDS's.
    m4, _ = _fig4(True, 0, model="lpvds")
    m5, _ = _fig5(True, 0, model="lpvds")
    assert fig4_claim(m4).holds and fig5_claim(m5).holds
    assert "max_eig_sym_A" not in m4 and m4["max_eig_lyapunov"] < 0
    check = learning_check(m4, m5)
    assert check.holds and "A_kᵀP + P A_k" in check.text
    assert not learning_check({**m4, "max_eig_lyapunov": 0.01}, m5).holds
