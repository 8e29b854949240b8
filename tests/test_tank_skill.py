"""The energy tank on a learned SEDS skill: ``run_seds_on_arm(tank=True)`` and
``compliant simulate --tank on``."""

from __future__ import annotations

import numpy as np
import pytest

from compliant import skills
from compliant.cli import main
from compliant.policies.stiffness import point_to_point_model
from compliant.sim.arm import REPORT_START


@pytest.fixture(scope="module")
def seds():
    return point_to_point_model(quick=True)


@pytest.fixture(scope="module")
def runs(seds):
    push = skills.Impulse(np.array([20.0, 0.0, 0.0]), 0.5, 0.005)
    off = skills.run_seds_on_arm(seds, start=REPORT_START, quick=True, impulse=push)
    on = skills.run_seds_on_arm(seds, start=REPORT_START, quick=True, impulse=push, tank=True)
    return off, on


def test_tank_off_is_the_default_and_adds_nothing(runs):
    off, _ = runs
    assert "tank" not in off.metrics
    assert "energy tank" not in off.summary


def test_tank_reports_each_run_within_its_bounds(runs):
    _, on = runs
    tank = on.metrics["tank"]
    assert tank["stiffness_floor_N_per_m"] == 50.0  # s_min of the default map
    for run in ("free", "pushed"):
        r = tank[run]
        assert tank["energy_min_J"] <= r["energy_final_J"] <= tank["energy_max_J"]
        assert r["energy_filled_J"] > 0.0
    assert "energy tank" in on.summary


def test_tank_costs_the_report_skill_no_tracking(runs):
    # Measured: the SEDS stiffness changes slowly against what the damping puts into the
    # tank (a few mJ paid, ≈ 0.24 J filled), so it is refused at the first tick only (the
    # tank starts at its lower bound) and the motion is the same to < 1 µm.
    off, on = runs
    assert on.metrics["tank"]["free"]["refused_ticks"] <= 1
    for key in ("tracking_error_rms_m", "tracking_error_max_m", "final_error_m"):
        assert on.metrics[key] == pytest.approx(off.metrics[key], abs=1e-6)
    assert on.metrics["impulse"]["peak_deviation_m"] == pytest.approx(
        off.metrics["impulse"]["peak_deviation_m"], abs=1e-6
    )


@pytest.mark.parametrize(
    ("argv", "expected"), [([], False), (["--tank", "off"], False), (["--tank", "on"], True)]
)
def test_simulate_passes_the_tank_option_to_the_seds_run(seds, argv, expected):
    # The whole command is run by test_cli_skills; here the option's path into the run.
    from compliant import cli

    args = cli.build_parser().parse_args(["simulate", "model.npz", *argv])
    job = cli._simulation(args, seds)
    assert job.func is skills.run_seds_on_arm
    assert job.keywords["tank"] is expected


def test_simulate_tank_takes_on_or_off(capsys):
    assert main(["simulate", "model.npz", "--tank", "yes"]) == 2
    assert "--tank" in capsys.readouterr().err


def test_simulate_reports_the_impedance_elements_energy_excess(runs):
    # Measured: without the tank K(x) rising while the flange lags creates < 1 mJ over some
    # interval; with it the element creates nothing (the sampled spring aside).
    off, on = runs
    for m in (off.metrics, off.metrics["impulse"]):
        assert 1e-5 < m["energy_excess_J"] < 0.01
    for m in (on.metrics, on.metrics["impulse"]):
        assert m["energy_excess_J"] <= 1e-6
