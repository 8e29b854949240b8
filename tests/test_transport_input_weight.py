"""Rᵛ of the transport skill comes from the demonstrations, recorded when the skill is fitted."""

from pathlib import Path

import pytest

from compliant.cli import main
from compliant.gains.minimal_intervention import REPORT_R
from compliant.models import TPGMM

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "transport_demos.csv"


def test_fit_tpgmm_records_the_demonstrations_input_peaks(tmp_path):
    out = tmp_path / "tp.npz"
    assert main(["fit", "tpgmm", str(EXAMPLE), "-k", "4", "--out", str(out)]) == 0
    info = TPGMM.load(out).info["force_input_weight"]
    assert info["acceleration_max_mps2"] > 0 and info["force_rate_max_Nps"] > 0
    ratio = info["acceleration_max_mps2"] / info["force_rate_max_Nps"]
    assert info["r_v"] == pytest.approx(REPORT_R * ratio**2)
    assert info["r_u"] == REPORT_R


def test_fit_tpgmm_without_force_records_no_force_weight(tmp_path):
    out = tmp_path / "tp.npz"
    argv = ["fit", "tpgmm", str(EXAMPLE), "-k", "3", "--fields", "t,x", "--out", str(out)]
    assert main(argv) == 0
    assert "force_input_weight" not in TPGMM.load(out).info
