import html
import json
import re
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pytest

from compliant.plots import captioned, figure_problems
from compliant.report import (
    contact_rows,
    figure_caption,
    metric_label,
    metric_tables,
    passivity_rows,
    shorten,
    split_unit,
    write_result,
    write_summary,
)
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


def test_experiment_report_lists_its_metrics_with_units(tmp_path):
    folder = write_result(make_result(), tmp_path)
    md = (folder / "report.md").read_text()
    assert "**MI**" in md and "| metric | unit | value |" in md
    assert "| target error | mm | 4 |" in md  # lengths in mm, as the claims give them
    assert "| values | 1 | [0, 1, 2] |" in md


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
    assert "<caption>MI</caption>" in text
    assert "<td>target error</td><td>mm</td><td class='num'>4</td>" in text
    assert "[demo](demo/report.md)" in md.read_text()


def _cells(row: str) -> list[str]:
    """The cells of a markdown table row, split at the "|" that are not escaped."""
    return [c.strip() for c in re.split(r"(?<!\\)\|", row.strip())[1:-1]]


def test_markdown_tables_escape_pipes_in_claims(tmp_path):
    claim = Claim("the stiff arm tracks more closely (RMS |x − x_d|)", "4.5 mm\nvs 14 mm", True)
    result = ExperimentResult("demo", {}, [claim], summary="A run.")
    write_result(result, tmp_path)
    md, _ = write_summary([result], tmp_path)
    for report in (md, tmp_path / "demo" / "report.md"):
        rows = [line for line in report.read_text().splitlines() if "RMS" in line]
        assert len(rows) == 1  # the line break in "measured" did not end the row
        cells = _cells(rows[0])
        assert cells[-3:] == [
            "the stiff arm tracks more closely (RMS \\|x − x_d\\|)",
            "4.5 mm vs 14 mm",
            "yes",
        ]


def test_summaries_are_cut_at_a_word_boundary(tmp_path):
    summary = "Short sentence. " + " ".join(f"word{i}" for i in range(200))
    result = ExperimentResult("demo", {}, summary=summary)
    write_result(result, tmp_path)
    md, _ = write_summary([result], tmp_path)
    line = next(x for x in md.read_text().splitlines() if x.startswith("- [demo]"))
    shown = line.split(": ", 1)[1]
    assert shown.endswith(" …") and len(shown) <= 300
    words = shown[: -len(" …")].split(" ")
    assert words == summary.split(" ")[: len(words)]  # whole words, in order
    assert shorten("Fine as it is.", 300) == "Fine as it is."


def test_summaries_are_cut_after_a_sentence_when_one_ends_late_enough():
    text = "A" * 200 + " ends here. Then Eq. 15 and " + "more " * 40
    assert shorten(text, 300) == "A" * 200 + " ends here."
    # "Eq. 15" does not end a sentence: a cut just after it falls back to a word boundary.
    text = "x " * 70 + "see Eq. 15 then " + "y " * 100
    assert not shorten(text, 160).endswith("Eq.")


def test_unit_comes_from_the_key_suffix():
    assert split_unit("carry_peak_force_N") == ("carry_peak_force", "N")
    assert split_unit("stiffness_N_per_m") == ("stiffness", "N/m")
    assert split_unit("contact_impulse_Ns") == ("contact_impulse", "N·s")
    assert split_unit("gamma_sti_per_s") == ("gamma_sti", "1/s")
    assert split_unit("ee_orientation_error_peak_rad") == ("ee_orientation_error_peak", "rad")
    assert split_unit("plan_us_per_step") == ("plan_time_per_step", "µs")
    assert split_unit("n_demos") == ("n_demos", "")
    assert split_unit("_m") == ("_m", "")


def test_metric_tables_put_controllers_side_by_side_with_units():
    metrics = {
        "n_demos": 6,
        "mi": {"error_m": 0.004, "peak_force_N": 20.0, "forces": {"carry": 1.0}},
        "coupled": {"error_m": 0.02, "peak_force_N": 30.0, "forces": {"carry": 2.0}},
        "reward": {"w1": 1.0, "d_s_m": 0.05},
        "sweep": [{"error_m": 0.1}],  # per-item lists stay in metrics.json
        "run": {"id": "x"},
    }
    tables = {(t.section, t.columns): t for t in metric_tables(metrics)}
    assert set(tables) == {((), ("value",)), ((), ("mi", "coupled")), (("reward",), ("value",))}
    both = tables[((), ("mi", "coupled"))]
    assert both.rows == (
        ("error", "mm", (4.0, 20.0)),
        ("peak force", "N", (20.0, 30.0)),
        ("peak force (carry phase)", "N", (1.0, 2.0)),
    )
    assert tables[((), ("value",))].rows == (("number of demonstrations", "count", (6,)),)
    assert tables[(("reward",), ("value",))].rows == (
        ("reward weight w1 (position terms)", "reward units", (1.0,)),
        ("safety distance d_s", "mm", (50.0,)),
    )


def test_metric_tables_merge_variations_of_the_same_controllers():
    def scores(x):
        return {"error_m": x, "diverged": False}

    metrics = {
        "partner": {
            "pace_1.0": {"mi": scores(1.0), "timefree": scores(2.0)},
            "pause_2": {"mi": scores(3.0), "timefree": {**scores(4.0), "phase_s": 9.0}},
        }
    }
    (table,) = metric_tables(metrics)
    assert table.section == ("partner",)
    assert table.columns == (
        "pace_1.0: mi",
        "pace_1.0: timefree",
        "pause_2: mi",
        "pause_2: timefree",
    )
    assert table.rows[0] == ("error", "mm", (1e3, 2e3, 3e3, 4e3))
    assert table.rows[-1] == ("phase", "s", (None, None, None, 9.0))


def test_dissimilar_sections_are_not_put_side_by_side():
    metrics = {"a": {"x_m": 1.0, "y_m": 2.0}, "b": {"p_N": 1.0, "q_N": 2.0}}
    assert [(t.section, t.columns) for t in metric_tables(metrics)] == [
        (("a",), ("value",)),
        (("b",), ("value",)),
    ]


def test_figure_captions_go_into_the_png_and_both_reports(tmp_path):
    first, ax = plt.subplots()
    ax.plot([0, 1])
    second, ax = plt.subplots()
    ax.plot([1, 0])
    captioned(first, "What the first   figure shows, s ∈ [0, 1].")
    result = make_result()
    folder = write_result(result, tmp_path, {"zeta": first, "alpha": second})
    assert figure_caption(folder / "zeta.png") == "What the first figure shows, s ∈ [0, 1]."
    # A figure drawn without a caption gets a sentence, never just its file name.
    assert figure_caption(folder / "alpha.png") == "Figure alpha (drawn without a caption)."
    md = (folder / "report.md").read_text()
    # Brackets in the alternative text would end it.
    assert "![What the first figure shows, s ∈ \\[0, 1\\].](zeta.png)" in md
    assert "*Figure 1.* What the first figure shows, s ∈ [0, 1]." in md
    _, page = write_summary([result], tmp_path)
    text = page.read_text()
    # In the order drawn, not by file name.
    assert text.index("zeta.png") < text.index("alpha.png")
    assert (
        "<b>demo, figure 1</b> (zeta.png). What the first figure shows, s ∈ [0, 1].</figcaption>"
        in text
    )


def test_figure_problems_name_missing_captions_units_and_legends():
    fig, (left, right) = plt.subplots(1, 2, sharey=True)
    for ax in (left, right):
        ax.plot([0, 1, 2], [0, 1, 2], color="C0")
        ax.plot([0, 1, 2], [2, 1, 0], color="C1")
    left.set(xlabel="t", ylabel="x [m]", title="left")
    assert figure_problems(fig) == [
        "caption '' is not a sentence",
        "left: the x axis label 't' has no [unit]",
        "panel 2: the x axis label '' has no [unit]",  # shares y with left, not x
        "curves of several colours and no legend",
    ]
    left.set_xlabel("t [s]")
    right.set_xlabel("t [s]")
    right.legend(["rising", "falling"])
    captioned(fig, "Two lines crossing, in both panels.")
    assert figure_problems(fig) == []
    three_d = plt.figure().add_subplot(projection="3d")
    three_d.plot([0, 1, 2], [0, 1, 2], [0, 1, 2])
    three_d.set(xlabel="x [m]", ylabel="y [m]")
    assert "panel 1: the z axis label '' has no [unit]" in figure_problems(three_d.figure)
    bars, ax = plt.subplots()
    ax.bar(["this run", "published"], [1.0, 2.0])
    ax.set_ylabel("rmse [mm/s]")
    captioned(bars, "Two bars side by side, for comparison.")
    assert figure_problems(bars) == []  # the bars' names need no unit


def _contact(peak, limit, kind):
    return {
        "kind": kind,
        "duration_s": 0.3,
        "peak_force_N": peak,
        "limit_N": limit,
        "ratio": peak / limit,
        "impact_ratio": None,
        "clamping_ratio": None,
        "approach_speed_m_per_s": 0.1,
        "v_max_m_per_s": 1.2,
        "diverged": False,
    }


def test_every_contact_the_experiments_record_is_in_one_table_with_its_limit(tmp_path):
    safety = {
        "region": "upper_arm_elbow",
        "constant": _contact(225.0, 150.0, "quasi_static"),
        "learned": _contact(59.0, 300.0, "transient"),
        "contacts": {"constant": [_contact(1.0, 150.0, "transient")]},  # per-contact lists
        "limb": {"region": "hand_fingers", "variable": _contact(46.5, 280.0, "transient")},
    }
    with_contacts = ExperimentResult("arm", {"safety": safety}, [], summary="A run.")
    rows = contact_rows([with_contacts, make_result()])
    assert [(r["run"], r["region"], r["peak_force_N"]) for r in rows] == [
        ("constant", "upper_arm_elbow", 225.0),
        ("learned", "upper_arm_elbow", 59.0),
        ("limb / variable", "hand_fingers", 46.5),  # the nearest enclosing region
    ]
    for result in (with_contacts, make_result()):
        write_result(result, tmp_path)
    md, page = write_summary([with_contacts, make_result()], tmp_path)
    text, html = md.read_text(), page.read_text()
    assert "| arm | constant | upper_arm_elbow | quasi_static | 0.3 | 225 | 150 | 1.5 |" in text
    assert text.count("| no |") == 3  # no run failed
    assert "<td>limb / variable</td><td>hand_fingers</td><td>transient</td>" in html
    assert "not a safety certification" in text and "not a safety certification" in html
    # No experiment with contacts: no table.
    md, page = write_summary([make_result()], tmp_path / "other")
    assert "ISO/TS 15066" not in md.read_text() and "ISO/TS 15066" not in page.read_text()


def _variant(excess, rms, tank=None):
    return {"energy_excess_J": excess, "tracking_error_rms_m": rms, "diverged": False} | (
        {} if tank is None else {"tank": {"refused_ticks": tank}}
    )


def test_every_experiments_passivity_is_in_one_table_with_both_variants(tmp_path):
    passivity = {
        "tank": True,
        "element": "the flange's spring-damper",
        "runs": {
            "free": {
                "without_tank": _variant(0.25, 0.0123),
                "with_tank": _variant(-0.5, 0.0130, tank=17),
                "tracking_cost_m": 0.0007,
                "kronander_billard_fraction": 0.99,
            }
        },
    }
    arm = ExperimentResult("arm", {"passivity": passivity}, [], summary="A run.")
    (row,) = passivity_rows([arm, make_result()])
    assert row["claims_use"] == "tank" and row["refused_ticks"] == 17
    assert row["rms_with_mm"] == pytest.approx(13.0) and row["cost_mm"] == pytest.approx(0.7)
    for result in (arm, make_result()):
        write_result(result, tmp_path)
    md, page = write_summary([arm, make_result()], tmp_path)
    text, html = md.read_text(), page.read_text()
    assert "| arm | free | tank | 0.25 | -0.5 | 12.3 | 13 | 0.7 | 17 | 0.99 | no |" in text
    assert "<td>arm</td><td>free</td><td>tank</td><td>0.25</td>" in html
    md, _ = write_summary([make_result()], tmp_path / "other")
    assert "energy excess" not in md.read_text()


QUICK = Path(__file__).resolve().parent / "data" / "quick_seed0"


def _metric_rows(page: str) -> list[tuple[str, str]]:
    """(name, unit) of every row of the HTML report's metric tables."""
    rows = []
    for table in re.findall(r"<table class='metrics'>(.*?)</table>", page, flags=re.S):
        for name, unit in re.findall(r"<tr><td>(.*?)</td><td>(.*?)</td>", table):
            rows.append((html.unescape(name), html.unescape(unit)))
    return rows


def test_a_real_runs_metric_tables_have_plain_names_and_every_unit(tmp_path):
    results = []
    for name in ("transport", "stiffness", "nullspace", "tray"):
        metrics = json.loads((QUICK / f"{name}.metrics.json").read_text())
        metrics.pop("run")
        results.append(ExperimentResult(name, metrics, summary=f"The {name} experiment."))
        write_result(results[-1], tmp_path)
    _, page = write_summary(results, tmp_path)
    rows = _metric_rows(page.read_text())
    assert len(rows) > 300  # every table was parsed
    # Code, not a name: a snake_case key (not x_i, a subscript) or a dotted path of keys.
    code = re.compile(r"[a-z]{2,}_[a-z]|[a-z]{2,}\.[a-z]{2,}")
    assert [n for n, _ in rows if code.search(n)] == []
    assert [n for n, u in rows if not u.strip()] == []
    # The transport's forces by body and phase are peak forces in N, not bare numbers.
    assert ("peak force (robot's hand, grasp phase)", "N") in rows
    assert ("wall-clock time per control step", "µs") in rows


def test_lengths_are_shown_in_mm_as_the_claims_give_them(tmp_path):
    from compliant.report import metric_label
    from compliant.report.tables import _leaf_paths

    metrics = json.loads((QUICK / "transport.metrics.json").read_text())
    lengths = [p for p, _ in _leaf_paths(metrics) if p[-1].endswith("_m")]
    assert len(lengths) > 20
    assert {metric_label(p)[1:] for p in lengths} == {("mm", 1e3)}
    # The claim says "worst 4.6 mm" of the robot's handle on the arm; the table says it in mm.
    result = ExperimentResult("transport", {"mi": metrics["mi"]})
    text = (write_result(result, tmp_path) / "report.md").read_text()
    assert f"| placement error | mm | {1e3 * metrics['mi']['placement_error_m']:.4g} |" in text


@pytest.mark.parametrize(
    ("path", "expected"),
    [
        (("partner_peak_force_N",), ("partner peak force", "N", 1.0)),
        (("timefree", "phase_tracking_rms_m"), ("phase tracking RMS (time-free)", "mm", 1e3)),
        (("phase_unpredicted_peak_force_N",), ("phase unpredicted peak force", "N", 1.0)),
        (("energy_paid_J",), ("energy paid", "J", 1.0)),
        (("pause_s",), ("pause", "s", 1.0)),
        (("us_per_step",), ("wall-clock time per control step", "µs", 1.0)),
        (
            ("worst", "forces", "partner", "carry"),
            ("peak force (worst run, partner's hand, carry phase)", "N", 1.0),
        ),
        (("some_new_ratio",), ("some new ratio", "1", 1.0)),
        (("n_runs",), ("number of runs", "count", 1.0)),
    ],
)
def test_a_metric_the_table_does_not_know_is_named_by_its_key_and_suffix(path, expected):
    assert metric_label(path, (0.5,)) == expected


def test_an_energy_per_unit_mass_is_shown_in_j_per_kg():
    metrics = {
        "passivity": {
            "element": "the MI impedance per unit apparent mass",
            "a": {"energy_excess_J": 1.0},
            "b": {"energy_excess_J": 2.0},
        }
    }
    rows = [r for t in metric_tables(metrics) for r in t.rows]
    assert ("energy excess", "J/kg", (1.0, 2.0)) in rows
