import json

import matplotlib.pyplot as plt
import numpy as np

from compliant.report import write_result, write_summary
from compliant.results import Claim, ExperimentResult


def make_result(name="demo"):
    metrics = {
        "mi": {"target_error_m": np.float64(0.004)},
        "values": np.arange(3),
        "missing": float("nan"),
    }
    claims = [Claim("error small", "4 mm", True), Claim("force low", "9 N", False)]
    return ExperimentResult(name, metrics, claims, summary="A run.")


def test_metrics_are_strict_json_with_numpy_converted(tmp_path):
    folder = write_result(make_result(), tmp_path)
    metrics = json.loads((folder / "metrics.json").read_text())
    assert metrics["mi"]["target_error_m"] == 0.004
    assert metrics["values"] == [0, 1, 2]
    assert metrics["missing"] is None


def test_html_report_is_self_contained_with_claims_table(tmp_path):
    fig, ax = plt.subplots()
    ax.plot([0, 1], [1, 0])
    result = make_result()
    write_result(result, tmp_path, {"fig": fig})
    md, page = write_summary([result], tmp_path, {"demo": 2.0})
    text = page.read_text()
    assert "data:image/png;base64," in text
    assert "http://" not in text and "https://" not in text and "<script" not in text
    assert "1 of 2 claims hold" in text and "<span class='no'>NO</span>" in text
    assert "mi.target_error_m" in text
    assert "[demo](demo/report.md)" in md.read_text()
