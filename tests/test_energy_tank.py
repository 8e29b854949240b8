"""The energy tank of compliant.control.energy_tank: its bookkeeping, bounds and refusals."""

from __future__ import annotations

import numpy as np
import pytest

from compliant.control import CartesianImpedance
from compliant.control.energy_tank import EnergyTank, TankedImpedance


def random_stiffness(rng, lo=100.0, hi=1000.0):
    Q, _ = np.linalg.qr(rng.standard_normal((3, 3)))
    return (Q * rng.uniform(lo, hi, 3)) @ Q.T


def test_affordable_increase_is_applied_and_paid_exactly():
    tank = EnergyTank(100.0, energy_min=0.01, energy_max=1.0, energy_initial=0.5)
    x_err = np.array([0.02, 0.0, 0.0])
    K, D = np.diag([400.0, 100.0, 100.0]), 40.0 * np.eye(3)
    K_a, D_a = tank.step(x_err, np.zeros(3), K, D)
    np.testing.assert_array_equal(K_a, K)
    np.testing.assert_array_equal(D_a, D)
    assert tank.energy == pytest.approx(0.5 - 0.5 * 300.0 * 0.02**2, abs=1e-15)
    assert tank.n_refused == 0


def test_unaffordable_increase_falls_back_to_the_floor():
    tank = EnergyTank(100.0, energy_min=0.01, energy_max=1.0, energy_initial=0.02)
    x_err = np.array([0.05, 0.0, 0.0])  # ½ 900 0.05² = 1.125 J needed, 0.01 J available
    K_a, _ = tank.step(x_err, np.zeros(3), 1000.0 * np.eye(3), 60.0 * np.eye(3))
    np.testing.assert_array_equal(K_a, 100.0 * np.eye(3))
    assert tank.n_refused == 1
    assert tank.energy == pytest.approx(0.02)
    record = tank.record()  # what metrics.json gets
    assert record["refused_ticks"] == 1 and record["energy_final_J"] == pytest.approx(0.02)
    assert record["energy_paid_J"] == 0.0 and record["coriolis_withheld_ticks"] == 0


def test_falling_back_from_a_stiff_state_refunds_the_spring_energy():
    tank = EnergyTank(100.0, energy_min=0.01, energy_max=1.0, energy_initial=0.2)
    x_err = np.array([0.01, 0.0, 0.0])
    tank.step(x_err, np.zeros(3), 1000.0 * np.eye(3), np.zeros((3, 3)))  # pays 0.045 J
    assert tank.energy == pytest.approx(0.2 - 0.045)
    # Far away now: returning to 1000 N/m from 1000 costs nothing, but a rise to 5000 does.
    far = np.array([0.03, 0.0, 0.0])  # the rise costs ½ 4000 0.03² = 1.8 J
    K_a, _ = tank.step(far, np.zeros(3), 5000.0 * np.eye(3), np.zeros((3, 3)))
    np.testing.assert_array_equal(K_a, 100.0 * np.eye(3))
    assert tank.energy == pytest.approx(0.2 - 0.045 + 0.5 * 900.0 * 0.03**2)


def test_damping_fills_the_tank_by_the_work_of_the_held_damping_force():
    tank = EnergyTank(100.0, energy_min=0.01, energy_max=1.0, fill_fraction=0.5, dt=1e-3)
    D = np.diag([20.0, 30.0, 40.0])
    v0, v1 = np.array([0.2, -0.1, 0.3]), np.array([0.1, 0.1, 0.2])
    x1 = 1e-3 * 0.5 * (v0 + v1)  # the error's displacement over the step
    K = 100.0 * np.eye(3)
    tank.step(np.zeros(3), v0, K, D)
    tank.step(x1, v1, K, D)
    expected = 0.5 * x1 @ D @ v0  # η times the damping force of tick 0 over the displacement
    assert tank.energy == pytest.approx(0.01 + expected, rel=1e-12)
    assert tank.energy_filled == pytest.approx(expected, rel=1e-12)


def test_cap_is_never_exceeded():
    tank = EnergyTank(100.0, energy_min=0.01, energy_max=0.05, energy_initial=0.05)
    D = 500.0 * np.eye(3)
    for i in range(100):  # 1 m/s: 0.5 J dissipated a step
        tank.step(np.array([1e-3 * i, 0.0, 0.0]), np.array([1.0, 0.0, 0.0]), 100.0 * np.eye(3), D)
        assert tank.energy <= 0.05
    assert tank.energy == 0.05


def test_energy_stays_within_its_bounds_for_random_requests(rng):
    tank = EnergyTank(100.0, energy_min=0.02, energy_max=0.3, energy_initial=0.1)
    refused = 0
    for _ in range(3000):
        K = random_stiffness(rng)
        K_a, _ = tank.step(
            rng.normal(scale=0.03, size=3),
            rng.normal(scale=0.3, size=3),
            K,
            2.0 * np.sqrt(300.0) * np.eye(3),
        )
        assert 0.02 <= tank.energy <= 0.3
        assert np.array_equal(K_a, K) or np.array_equal(K_a, 100.0 * np.eye(3))
        refused = tank.n_refused
    assert 0 < refused < 3000  # both branches were exercised


def test_reset_forgets_the_run():
    tank = EnergyTank(50.0, energy_initial=0.5)
    tank.step(np.array([0.01, 0, 0]), np.zeros(3), 300.0 * np.eye(3), np.eye(3))
    tank.reset()
    assert tank.energy == 0.5 and tank.n_refused == 0
    np.testing.assert_array_equal(tank.stiffness, 50.0 * np.eye(3))
    assert tank.state == pytest.approx(1.0)  # x_t = √(2 T)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"energy_min": 0.0}, "energy_min"),
        ({"energy_min": 0.5, "energy_max": 0.5}, "energy_max"),
        ({"energy_initial": 2.0}, "energy_initial"),
        ({"fill_fraction": 1.5}, "fill_fraction"),
        ({"dt": -1e-3}, "dt"),
    ],
)
def test_bad_parameters_are_named(kwargs, message):
    with pytest.raises(ValueError, match=message):
        EnergyTank(100.0, **kwargs)


def test_stiffness_below_the_floor_is_refused_with_its_name():
    tank = EnergyTank(100.0)
    with pytest.raises(ValueError, match="stiffness_floor"):
        tank.step(np.zeros(3), np.zeros(3), np.diag([50.0, 200.0, 200.0]), np.eye(3))
    with pytest.raises(ValueError, match="x_err"):
        tank.step(np.zeros(2), np.zeros(3), 200.0 * np.eye(3), np.eye(3))


def test_tanked_impedance_applies_the_tanks_gains(rng):
    from compliant.sim import MujocoArm

    arm = MujocoArm.lwr4()
    q = arm.home + rng.normal(scale=0.05, size=7)
    qd = rng.normal(scale=0.2, size=7)
    x = arm.forward_kinematics(q)[0]
    x_d, xd_d = x + [0.05, 0.0, 0.0], np.array([0.0, 0.1, 0.0])
    K, D = 1000.0 * np.eye(3), 20.0 * np.eye(3)

    def controller():
        return CartesianImpedance(arm, orientation=np.eye(3), posture=arm.home)

    # An empty tank cannot pay ½ 900 0.05² J: the floor's torque.
    poor = TankedImpedance(controller(), EnergyTank(100.0, energy_initial=0.01))
    tau = poor.torque(q, qd, x_d, xd_d, K, D)
    np.testing.assert_allclose(tau, controller().torque(q, qd, x_d, xd_d, 100.0 * np.eye(3), D))
    np.testing.assert_array_equal(poor.last_stiffness, 100.0 * np.eye(3))
    assert poor.tank.n_refused == 1
    # A full one can: the desired gains' torque, and the tank paid for it.
    rich = TankedImpedance(controller(), EnergyTank(100.0, energy_max=2.0, energy_initial=2.0))
    tau = rich.torque(q, qd, x_d, xd_d, K, D)
    np.testing.assert_allclose(tau, controller().torque(q, qd, x_d, xd_d, K, D))
    assert rich.tank.energy == pytest.approx(2.0 - 0.5 * 900.0 * 0.05**2, rel=1e-6)
    with pytest.raises(TypeError, match="tank"):
        TankedImpedance(controller(), None)


def test_tanked_impedance_lets_the_controller_refuse_non_finite_gains():
    from compliant.sim import MujocoArm

    arm = MujocoArm.lwr4()
    tanked = TankedImpedance(CartesianImpedance(arm), EnergyTank(100.0, energy_initial=0.3))
    x = arm.forward_kinematics(arm.home)[0]
    K = np.full((3, 3), np.nan)
    with pytest.warns(RuntimeWarning, match="refused"):
        tau = tanked.torque(arm.home, np.zeros(7), x, np.zeros(3), K, np.eye(3))
    assert np.isfinite(tau).all()
    assert tanked.n_refused == 1
    assert tanked.tank.energy == 0.3 and tanked.tank.n_refused == 0


def test_pay_applies_what_the_tank_can_pay_and_withholds_the_rest():
    tank = EnergyTank(100.0, energy_min=0.01, energy_max=0.1, energy_initial=0.05)
    assert tank.pay(0.03)
    assert tank.energy == pytest.approx(0.02)
    assert not tank.pay(0.02)  # would leave 0.0 J < T_min: withheld, the tank unchanged
    assert tank.energy == pytest.approx(0.02) and tank.n_withheld == 1
    assert tank.pay(-0.5)  # a term that takes energy from the arm refills, up to the cap
    assert tank.energy == 0.1
    assert tank.energy_extra == pytest.approx(0.03 - 0.5)
    for bad in (float("nan"), "0.1 J", None):
        with pytest.raises(ValueError, match="energy"):
            tank.pay(bad)
    tank.reset()
    assert tank.n_withheld == 0 and tank.energy_extra == 0.0


def test_energy_stays_within_its_bounds_when_paying_random_terms(rng):
    tank = EnergyTank(100.0, energy_min=0.02, energy_max=0.3, energy_initial=0.1)
    for _ in range(2000):
        tank.pay(rng.normal(scale=0.02))
        assert 0.02 <= tank.energy <= 0.3
    assert 0 < tank.n_withheld < 2000


def test_tanked_impedance_pays_for_the_coriolis_term_or_leaves_it_out(rng):
    from compliant.sim import MujocoArm

    arm = MujocoArm.lwr4()
    q = arm.home + rng.normal(scale=0.05, size=7)
    x = arm.forward_kinematics(q)[0]
    K, D = 300.0 * np.eye(3), 20.0 * np.eye(3)
    tau_c = None
    for _ in range(20):  # a velocity at which the Coriolis term injects energy
        qd = rng.normal(scale=1.0, size=7)
        tau_c = arm.bias(q, qd) - arm.gravity(q)
        if qd @ tau_c > 0.1:
            break
    assert qd @ tau_c > 0.1

    def tanked(energy, coriolis):
        ctrl = CartesianImpedance(arm, orientation=np.eye(3), posture=arm.home)
        return TankedImpedance(ctrl, EnergyTank(300.0, energy_initial=energy), coriolis)

    law = CartesianImpedance(arm, orientation=np.eye(3), posture=arm.home)
    full = law.torque(q, qd, x, np.zeros(3), K, D)
    rich = tanked(0.5, "tank")
    np.testing.assert_allclose(rich.torque(q, qd, x, np.zeros(3), K, D), full)
    assert rich.last_coriolis_applied
    assert rich.tank.energy == pytest.approx(0.5 - 1e-3 * qd @ tau_c, rel=1e-9)
    poor = tanked(0.01, "tank")
    np.testing.assert_allclose(poor.torque(q, qd, x, np.zeros(3), K, D), full - tau_c)
    assert not poor.last_coriolis_applied and poor.tank.n_withheld == 1
    assert poor.tank.energy == 0.01
    keep = tanked(0.5, "keep")
    np.testing.assert_allclose(keep.torque(q, qd, x, np.zeros(3), K, D), full - tau_c)
    assert keep.tank.energy == 0.5
    cancel = tanked(0.01, "cancel")  # the default: the controller's law, nothing paid
    np.testing.assert_allclose(cancel.torque(q, qd, x, np.zeros(3), K, D), full)
    with pytest.raises(ValueError, match="coriolis"):
        tanked(0.5, "on")
