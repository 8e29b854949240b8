"""``compliant fit lpvds``, then ``show``, ``plot``, ``simulate`` (the stiffness skill on the
arm, with the energy tank) and ``export`` of the LPV-DS file; the exported skill evaluated by
the NumPy-only evaluator reproduces the model."""

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

from compliant.cli import main
from compliant.gains.stiffness import StiffnessMap
from compliant.models import LPVDS
from compliant.policies.stiffness import StiffnessPolicy
from compliant.skills import DEFAULT_STIFFNESS

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "point_to_point.csv"
EVALUATOR = ROOT / "examples" / "skill_evaluator.py"
PNG = b"\x89PNG\r\n\x1a\n"
RTOL = 1e-12


def _evaluator():
    spec = importlib.util.spec_from_file_location("skill_evaluator", EVALUATOR)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def lpvds_example(tmp_path_factory):
    """The worked example with LPV-DS: fit, plot, simulate with the tank, export."""
    folder = tmp_path_factory.mktemp("lpvds")
    model, png, out, skill = (folder / n for n in ("lpvds.npz", "lpvds.png", "out", "s.json"))
    codes = [
        main(["fit", "lpvds", str(EXAMPLE), "-k", "2", "--out", str(model)]),
        main(["plot", str(model), "--out", str(png)]),
        main(["simulate", str(model), "--quick", "--tank", "on", "--out", str(out)]),
        main(["export", str(model), "--out", str(skill)]),
    ]
    return codes, model, png, out, skill


def test_fit_plot_simulate_export_of_an_lpvds_file(lpvds_example):
    codes, model, png, out, skill = lpvds_example
    assert codes == [0, 0, 0, 0]
    ds = LPVDS.load(model)
    assert ds.A_.shape == (2, 3, 3) and ds.P_.shape == (3, 3)
    assert np.all(ds.lyapunov_eigenvalues_ < 0)
    assert ds.info["fields"] == ["x", "dx"] and len(ds.info["starts"]) == 6
    assert png.read_bytes().startswith(PNG)
    metrics = json.loads((out / "simulate" / "metrics.json").read_text())
    # The arm reaches the LPV-DS's target through the stiffness map and the energy tank.
    assert metrics["final_error_m"] <= 0.005
    assert metrics["diverged"] is False and metrics["failure"] == []
    low, high = metrics["stiffness_eigenvalue_range_N_per_m"]
    assert 50.0 - 1e-6 <= low < high <= 300.0 + 1e-6
    assert "tank" in metrics
    assert "LPV-DS + stiffness skill" in (out / "simulate" / "report.md").read_text()
    assert json.loads(skill.read_text())["kind"] == "lpvds"


def test_show_summarises_an_lpvds_file(lpvds_example, capsys):
    assert main(["show", str(lpvds_example[1])]) == 0
    text = capsys.readouterr().out
    assert "LPVDS: K=2 components, d=3 dimensions" in text
    assert "max eig(A_kᵀP + P A_k) = -" in text and "P (trace 3) eigenvalues" in text


def test_exported_lpvds_reproduces_velocity_stiffness_and_damping(lpvds_example):
    ev = _evaluator()
    ds = LPVDS.load(lpvds_example[1])
    doc = ev.load(lpvds_example[4])
    sk = ev.skill(doc)
    assert type(sk).__name__ == "LpvdsSkill"
    rng = np.random.default_rng(0)
    near = ds.means_[rng.integers(0, 2, 300)] + rng.normal(0.0, 0.05, (300, 3))
    far = ds.target_ + 1e4 * rng.normal(size=(40, 3))  # one component takes it all
    smap = StiffnessMap(*DEFAULT_STIFFNESS)
    policy = StiffnessPolicy(ds, smap, doc["stiffness"]["sigma_range"])
    for X in (near, far):
        v = sk.velocity(X)
        assert np.abs(v - ds.predict(X)).max() <= RTOL * np.abs(ds.predict(X)).max()
        K, D = sk.gains(X)
        _, K_ref, D_ref = policy.batch(X, X)
        assert np.abs(K - K_ref).max() <= RTOL * np.abs(K_ref).max()
        assert np.abs(D - D_ref).max() <= RTOL * np.abs(D_ref).max()
    np.testing.assert_array_equal(sk.lyapunov_matrix, ds.P_)
    np.testing.assert_allclose(sk.lyapunov(near), ds.lyapunov(near), rtol=1e-12)


def test_fit_lpvds_auto_reads_k_off_the_bic_minimum(tmp_path, capsys):
    out = tmp_path / "m.npz"
    argv = ["fit", "lpvds", str(EXAMPLE), "--max-components", "4", "--out", str(out)]
    assert main(argv) == 0
    text = capsys.readouterr().out
    ds = LPVDS.load(out)
    assert f"K = {len(ds.priors_)} at the minimum of the BIC curve (candidates 1–4" in text
    assert ds.info["components"]["selected_by"] == "BIC minimum of a GMM on x"
    assert len(ds.priors_) == int(np.argmin(ds.info["components"]["bic"])) + 1
    assert len(ds.info["components"]["bic"]) == 4
