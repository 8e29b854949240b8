import json

import numpy as np
import pytest

from compliant.experiments.stiffness import run_stiffness
from compliant.plots import figure_problems
from compliant.report import write_result


@pytest.fixture(scope="module")
def result():
    return run_stiffness(quick=True)


def test_quick_stiffness_experiment_meets_the_report_claims(result):
    m = result.metrics
    assert result.name == "stiffness"
    assert m["fig4"]["stiffness_ends_over_middle"] >= 2.0
    assert m["fig5"]["stiffness_time_correlation"] >= 0.8
    assert m["fig4"]["max_eig_sym_A"] < 0 and m["fig5"]["max_eig_sym_A"] < 0
    assert result.all_claims_hold, result.claims
    # SEDS's stability holds by construction: a check, apart from the findings.
    (check,) = result.checks
    assert check.holds and check.text.startswith("Fig. 4–5: the learned systems are stable")
    assert not any("stable" in c.text for c in result.claims)
    assert len(result.claims) == 7 and m["diverged"] is False  # 6 of the report, the tank
    s = result.data["fig5"]["stiffness_eigenvalues"]
    assert s.min() >= 0.0 and s.max() <= 1.0


def test_figures_and_files_are_written(result, tmp_path):
    from compliant.plots.stiffness import figures

    figs = figures(result)
    assert set(figs) == {"fig3", "fig4", "fig5", "fig6_error_norm", "fig7_impulse"}
    assert {k: figure_problems(f) for k, f in figs.items()} == {k: [] for k in figs}
    folder = write_result(result, tmp_path, figs)
    metrics = json.loads((folder / "metrics.json").read_text())
    assert np.isfinite(metrics["fig4"]["stiffness_ends_over_middle"])
    for name in ("fig3.png", "fig4.png", "fig5.png", "report.md"):
        assert (folder / name).stat().st_size > 0
