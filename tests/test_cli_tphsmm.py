"""``compliant fit tphsmm``, and ``show`` / ``simulate`` / ``plot`` of a TP-HSMM file."""

from pathlib import Path

import numpy as np
import pytest

from compliant.cli import main
from compliant.data import two_frame_transport, write_csv
from compliant.models import TPGMM, TPHSMM
from compliant.skills import load_demos

ROOT = Path(__file__).resolve().parents[1]
TRANSPORT = ROOT / "examples" / "transport_demos.csv"
REACHING = ROOT / "examples" / "point_to_point.csv"


def _fit(out, *extra, data=TRANSPORT, k="4"):
    return main(["fit", "tphsmm", str(data), "--components", k, "--out", str(out), *extra])


@pytest.fixture(scope="module")
def fitted(tmp_path_factory):
    """The file of a K = 4 TP-HSMM fitted on the example transport."""
    out = tmp_path_factory.mktemp("tphsmm") / "h.npz"
    assert _fit(out) == 0
    return out


def test_fit_records_the_time_free_layout_and_what_fit_tpgmm_records(fitted):
    model = TPHSMM.load(fitted)
    demos = load_demos(TRANSPORT)
    assert (len(model.priors_), model.n_frames_, model.n_features_in_) == (4, 2, 9)
    info = model.info
    assert info["fields"] == ["x", "dx", "f"]
    assert info["dims"][0] == "x_0" and info["dims"][-1] == "f_2" and len(info["dims"]) == 9
    assert (info["n_demos"], info["n_samples"]) == (len(demos), demos.n_samples)
    assert info["source"] == str(TRANSPORT)
    assert len(info["first_demo_frames"]) == 2
    assert info["force_input_weight"]["r_v"] > 0
    assert "components_selection" not in info  # K was given
    period = np.median(np.concatenate([np.diff(d.t) for d in demos]))
    assert model.dt == pytest.approx(period)
    assert info["dt_source"] == "the demonstrations' median sample period"


def test_fit_prints_k_the_duration_range_and_d_max(tmp_path, capsys):
    out = tmp_path / "h.npz"
    assert _fit(out) == 0
    text = capsys.readouterr().out
    model = TPHSMM.load(out)
    mean = model.duration_means_
    n = load_demos(TRANSPORT).n_samples
    assert f"fitted TPHSMM with K=4 states on 6 demonstrations, {n} samples" in text
    assert f"means {mean.min():.3g}–{mean.max():.3g} s" in text
    assert f"D_max = {model.max_duration_} samples" in text
    assert "median sample period" in text


def test_show_prints_each_states_duration_successor_and_end(fitted, capsys):
    assert main(["show", str(fitted)]) == 0
    text = capsys.readouterr().out
    model = TPHSMM.load(fitted)
    assert text.startswith(
        f"TPHSMM: K=4 states, P=2 frames, D=9 dimensions, dt={model.dt:.6g} s, "
        f"D_max={model.max_duration_} samples"
    )
    assert "layout: x_0 x_1 x_2 dx_0 dx_1 dx_2 f_0 f_1 f_2" in text
    rows = [line for line in text.splitlines() if line.startswith("  k=")]
    assert len(rows) == 4
    for k, row in enumerate(rows):
        mean, std = model.duration_means_[k], model.duration_stds_[k]
        assert f"duration {mean:.3g} ± {std:.3g} s" in row
        assert f"end {model.end_[k]:.3f}" in row
    # The demonstrations run the states in order: each leads to the next.
    for k in range(3):
        assert f"→ {k + 1} ({model.transition_[k, k + 1]:.3f})" in rows[k]


def test_show_says_a_state_never_left_has_no_likeliest_successor(fitted, capsys):
    # The last state ends every demonstration: its row is the uniform prior count.
    assert main(["show", str(fitted)]) == 0
    last = [line for line in capsys.readouterr().out.splitlines() if line.startswith("  k=3")]
    assert "no transition seen" in last[0]


def test_fields_with_time_are_refused_naming_fields(tmp_path, capsys):
    out = tmp_path / "h.npz"
    assert _fit(out, "--fields", "t,x") == 2
    err = capsys.readouterr().err
    assert "--fields" in err and "clock" in err
    assert not out.exists()


def test_fields_choose_the_layout(tmp_path):
    out = tmp_path / "h.npz"
    assert _fit(out, "--fields", "x,f") == 0
    model = TPHSMM.load(out)
    assert model.n_features_in_ == 6 and model.info["fields"] == ["x", "f"]
    assert "force_input_weight" not in model.info  # no dx: no minimal-intervention Rᵛ


def test_simulate_refuses_a_tphsmm_naming_model(fitted, tmp_path, capsys):
    folder = tmp_path / "out"
    assert main(["simulate", str(fitted), "--out", str(folder)]) == 2
    err = capsys.readouterr().err
    assert "MODEL" in err and "not runnable on the simulator" in err and "fit tpgmm" in err
    assert not folder.exists()


def test_components_auto_takes_the_bic_minimum_of_the_tpgmm(tmp_path, capsys):
    demos = two_frame_transport(n_demos=3, n_steps=60, random_state=1)
    data = tmp_path / "demos.csv"
    write_csv(demos, data)
    demos = load_demos(data)
    X, lengths = demos.stack(("x", "dx", "f"))
    A, b = demos.stack_frames(("x", "dx", "f"))
    bic = [
        TPGMM(k, 1e-5, "kbins", 100, random_state=0).fit(X, A, b, lengths).bic(X, A, b)
        for k in range(2, 16)
    ]
    best = 2 + int(np.argmin(bic))
    assert 2 < best < 15  # an interior minimum: neither end of the range would pass
    out = tmp_path / "h.npz"
    assert _fit(out, data=data, k="auto") == 0
    model = TPHSMM.load(out)
    assert len(model.priors_) == best
    selection = model.info["components_selection"]
    assert selection["K"] == list(range(2, 16))
    np.testing.assert_allclose(selection["bic"], bic, rtol=1e-9)
    assert f"K={best}: BIC minimum over K = 2..15" in capsys.readouterr().out


@pytest.mark.parametrize(("k", "message"), [(None, "required"), ("1", "≥ 2"), ("two", "'auto'")])
def test_bad_components_are_refused_naming_components(tmp_path, capsys, k, message):
    out = tmp_path / "h.npz"
    argv = ["fit", "tphsmm", str(TRANSPORT), "--out", str(out)]
    assert main(argv + ([] if k is None else ["--components", k])) == 2
    err = capsys.readouterr().err
    assert "--components" in err and message in err
    assert not out.exists()


def test_more_states_than_samples_in_a_demo_is_refused_naming_components(tmp_path, capsys):
    k = int(load_demos(TRANSPORT).lengths.min()) + 1
    assert _fit(tmp_path / "h.npz", k=str(k)) == 2
    assert "--components" in capsys.readouterr().err


def test_dt_is_the_unit_of_the_durations(fitted, tmp_path):
    default = TPHSMM.load(fitted)
    out = tmp_path / "h.npz"
    assert _fit(out, "--dt", str(2 * default.dt)) == 0
    slow = TPHSMM.load(out)
    assert slow.dt == pytest.approx(2 * default.dt)
    # The same segmentation counted in samples twice as long.
    np.testing.assert_allclose(slow.duration_means_, 2 * default.duration_means_, rtol=1e-12)
    assert slow.info["dt_source"] == "--dt"


@pytest.mark.parametrize("dt", ["0", "-0.1", "nan"])
def test_non_positive_dt_is_refused_naming_dt(tmp_path, capsys, dt):
    out = tmp_path / "h.npz"
    assert _fit(out, f"--dt={dt}") == 2
    assert "--dt" in capsys.readouterr().err
    assert not out.exists()


def test_dt_is_not_an_option_of_other_fits(tmp_path, capsys):
    argv = ["fit", "tpgmm", str(TRANSPORT), "-k", "3", "-o", str(tmp_path / "t.npz")]
    assert main([*argv, "--dt", "0.1"]) == 2
    assert "--dt: not an option of fit tpgmm" in capsys.readouterr().err


def test_data_without_frames_is_refused(tmp_path, capsys):
    assert _fit(tmp_path / "h.npz", data=REACHING) == 2
    assert "has no frames; a TP-HSMM needs them" in capsys.readouterr().err


def test_existing_model_is_kept_without_force_and_replaced_with_it(fitted, tmp_path, capsys):
    out = tmp_path / "h.npz"
    out.write_bytes(fitted.read_bytes())
    before = out.read_bytes()
    assert _fit(out, k="3") == 2
    assert "pass --force" in capsys.readouterr().err
    assert out.read_bytes() == before
    assert _fit(out, "--force", k="3") == 0
    assert len(TPHSMM.load(out).priors_) == 3


def test_the_demonstrations_are_never_overwritten_even_with_force(tmp_path, capsys):
    data = tmp_path / "demos.csv"
    data.write_bytes(TRANSPORT.read_bytes())
    assert main(["fit", "tphsmm", str(data), "-k", "3", "-o", str(data), "--force"]) == 2
    assert "is the input DATA file" in capsys.readouterr().err
    assert data.read_bytes() == TRANSPORT.read_bytes()


def test_plot_draws_the_states_per_frame(fitted, tmp_path):
    out = tmp_path / "h.png"
    assert main(["plot", str(fitted), "--out", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def _slowed_first_demo(path: Path) -> None:
    """The example transport with its first demonstration's clock running twice as slow."""
    lines = TRANSPORT.read_text().splitlines()
    header = lines[0].split(",")
    demo, t = header.index("demo"), header.index("t")
    out = [lines[0]]
    for line in lines[1:]:
        cells = line.split(",")
        if cells[demo] == "0":
            cells[t] = repr(2 * float(cells[t]))
        out.append(",".join(cells))
    path.write_text("\n".join(out) + "\n")


def test_demonstrations_on_different_grids_are_flagged(tmp_path, capsys):
    data = tmp_path / "mixed.csv"
    _slowed_first_demo(data)
    assert _fit(tmp_path / "h.npz", data=data) == 0
    assert "warning: the sample periods range over" in capsys.readouterr().out
    periods = TPHSMM.load(tmp_path / "h.npz").info["sample_period_s"]
    assert periods["max"] == pytest.approx(2 * periods["min"], rel=1e-6)


def test_demonstrations_on_one_grid_are_not_flagged(tmp_path, capsys):
    assert _fit(tmp_path / "h.npz") == 0
    assert "warning" not in capsys.readouterr().out
