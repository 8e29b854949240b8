"""PartnerPhase: the phase of the transport set by the force the partner adds along the path."""

import numpy as np
import pytest

from compliant.policies.transport import PartnerPhase, partner_controller

DT = 0.001


def _row(v=(0.1, 0.0, 0.0), f_bar=(0.0, 0.0, -19.6)):
    """A reference row [x̄, x̄̇, f̄] moving at v [m/s] and expecting the force f̄ [N]."""
    return np.concatenate([np.zeros(3), v, f_bar])


def test_phase_runs_at_the_demonstrated_pace_when_the_force_is_as_predicted():
    phase = PartnerPhase(DT)
    for _ in range(1000):
        phase.advance(np.array([0.0, 0.0, -19.6]), _row())
    assert phase.phase == pytest.approx(1.0)


def test_phase_stops_when_the_partner_holds_back_by_the_push_scale():
    phase = PartnerPhase(DT, push_scale=5.0, rate_time_constant=0.0)
    phase.advance(np.array([-5.0, 3.0, -19.6]), _row())  # 5 N against the motion, 3 N across
    assert phase.rate == 0.0 and phase.phase == 0.0
    phase.advance(np.array([-25.0, 0.0, -19.6]), _row())  # never runs back (ρ_min = 0)
    assert phase.phase == 0.0


def test_a_force_beyond_the_stall_force_does_not_stop_the_phase():
    """A partner who waits leaves a bounded force; one that keeps growing is a misreading."""
    phase = PartnerPhase(DT, push_scale=5.0, stall_force=30.0, rate_time_constant=0.0)
    phase.advance(np.array([-29.0, 0.0, -19.6]), _row())
    assert phase.rate == 0.0
    phase.advance(np.array([-31.0, 0.0, -19.6]), _row())
    assert phase.rate == 1.0


def test_phase_catches_up_with_a_partner_ahead_up_to_its_bound():
    phase = PartnerPhase(DT, push_scale=5.0, rate_bounds=(0.0, 2.0), rate_time_constant=0.0)
    phase.advance(np.array([2.5, 0.0, -19.6]), _row())
    assert phase.rate == pytest.approx(1.5)
    phase.advance(np.array([100.0, 0.0, -19.6]), _row())
    assert phase.rate == 2.0


def test_rate_follows_a_step_of_force_with_its_time_constant():
    """First-order filter: after one time constant the rate has gone 1 − 1/e of the way."""
    tau = 0.05
    phase = PartnerPhase(DT, push_scale=5.0, rate_time_constant=tau)
    for _ in range(round(tau / DT)):
        phase.advance(np.array([-5.0, 0.0, -19.6]), _row())  # ρ* = 0
    assert phase.rate == pytest.approx(np.exp(-1.0), abs=0.01)
    for _ in range(round(10 * tau / DT)):
        phase.advance(np.array([-5.0, 0.0, -19.6]), _row())
    assert phase.rate == pytest.approx(0.0, abs=1e-4)


def test_phase_ignores_forces_where_the_reference_does_not_move():
    """Before the grasp and after the placement nothing but the robot moves the phase."""
    phase = PartnerPhase(DT, min_speed=0.02)
    phase.advance(np.array([-30.0, 0.0, 0.0]), _row(v=(0.01, 0.0, 0.0)))
    assert phase.rate == 1.0


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"dt": 0.0}, "dt"),
        ({"push_scale": -1.0}, "push_scale"),
        ({"rate_bounds": (1.0, 2.0)}, "rate_bounds"),
        ({"rate_bounds": (0.0, 0.9)}, "rate_bounds"),
        ({"min_speed": 0.0}, "min_speed"),
        ({"contact_force": 0.0}, "contact_force"),
        ({"stall_force": 4.0}, "stall_force"),
        ({"rate_time_constant": -0.1}, "rate_time_constant"),
    ],
)
def test_bad_settings_name_the_argument(kwargs, name):
    with pytest.raises(ValueError, match=name):
        PartnerPhase(**{"dt": DT, **kwargs})


def test_controller_indexes_the_plan_by_the_phase_not_the_tick():
    """A plan whose reference is its own step index: with the phase stopped, the controller
    keeps commanding the step the phase stopped at while the ticks go on."""
    from compliant.gains.minimal_intervention import MIPlan

    n = 50
    zeta_bar = np.zeros((n, 9))
    zeta_bar[:, 0] = np.arange(n)  # x̄ = step index [m]
    zeta_bar[:, 3] = 1.0  # moving along x at 1 m/s
    KP = np.tile(np.eye(3), (n, 1, 1))
    zeros = np.zeros((n, 3, 3))
    plan = MIPlan(
        KP,
        zeros,
        zeros,
        np.zeros((n, 9, 9)),
        np.zeros((n, 9)),
        np.zeros((n, 3)),
        zeta_bar,
        np.zeros(1),
    )
    control = partner_controller(plan, PartnerPhase(DT, push_scale=5.0, rate_time_constant=0.0))
    x, dx = np.zeros(3), np.zeros(3)
    u = [control(i, x, dx, np.array([-10.0, 0.0, 0.0]))[0] for i in range(20)]  # held back
    assert control.phases[-1] == 0.0 and np.allclose(u, 0.0)  # −K (x − x̄_0) = 0
    for i in range(20, 30):
        u = control(i, x, dx, np.zeros(3))[0]
    assert control.phases[-1] == pytest.approx(10 * DT)
    assert u == pytest.approx(9.0)  # −K (x − x̄) at the step the phase had reached, x̄ = 9
