import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from compliant import GMM, TPGMM, __version__
from compliant.cli import main
from compliant.data import two_frame_transport, write_csv

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def demo_csv(tmp_path):
    path = tmp_path / "demos.csv"
    write_csv(two_frame_transport(n_demos=3, n_steps=60, random_state=1), path)
    return path


def test_fit_tpgmm_writes_a_model_that_loads_and_shows(demo_csv, tmp_path, capsys):
    out = tmp_path / "tp.npz"
    assert main(["fit", "tpgmm", str(demo_csv), "--components", "4", "--out", str(out)]) == 0
    model = TPGMM.load(out)
    assert model.means_.shape == (2, 4, 10)
    assert model.info["fields"] == ["t", "x", "dx", "f"]
    assert main(["show", str(out)]) == 0
    text = capsys.readouterr().out
    assert "TPGMM: K=4 components, D=10 dimensions, P=2 frames" in text
    assert "layout: t x_0 x_1 x_2 dx_0" in text


def test_fit_gmm_respects_fields(demo_csv, tmp_path):
    out = tmp_path / "g.npz"
    args = ["fit", "gmm", str(demo_csv), "-k", "3", "-o", str(out), "--fields", "t,x"]
    assert main(args) == 0
    gmm = GMM.load(out)
    assert gmm.means_.shape == (3, 4)
    # Component means ordered in time, as kbins initialised them.
    assert np.all(np.diff(gmm.means_[:, 0]) > 0)


def test_show_summarises_a_demonstration_file(tmp_path, capsys):
    path = tmp_path / "d.npz"
    two_frame_transport(n_demos=2, n_steps=30).save(path)
    assert main(["show", str(path)]) == 0
    assert "DemoSet: 2 demonstrations, 60 samples" in capsys.readouterr().out


def test_show_says_how_many_quaternion_signs_it_changed_and_how_far_it_turns(tmp_path, capsys):
    from compliant.data import Demonstration, DemoSet
    from compliant.manifolds import quat_exp

    # Two demonstrations turning by 60° and 40° about z, their streams flipping 94 and 140
    # times (as the LWR4+ wiping set does).
    demos, raws = [], []
    for n_flips, degrees, seed in ((94, 60.0, 0), (140, 40.0, 1)):
        t = np.linspace(0.0, 2.0, 1000)
        Q = quat_exp(np.outer(np.radians(degrees) * t / 2.0, [0.0, 0.0, 1.0]))
        at = np.random.default_rng(seed).choice(np.arange(1, 1000), n_flips, replace=False)
        jumps = np.zeros(1000)
        jumps[at] = 1
        raw = Q * np.where(np.cumsum(jumps) % 2 == 1, -1.0, 1.0)[:, None]
        demos.append(Demonstration(t, np.zeros((1000, 3)), quat=raw))
        raws.append((demos[-1], raw))
    path = DemoSet(demos).save(tmp_path / "pose.npz")
    changed = sum(d.quat_sign_changes for d in demos)
    assert main(["show", str(path)]) == 0
    text = capsys.readouterr().out
    assert "orientation (quat, omega)" in text
    assert "the other sign 234 time(s) (per demonstration 94, 140)" in text
    assert f"{changed} of 2000 samples' signs changed" in text
    assert "largest angle from the first sample 60.0° (per demonstration 40.0°–60.0°)" in text
    # A CSV of the same recorded streams (what a user brings) is summarised the same way.
    raw_csv = tmp_path / "pose.csv"
    rows = [np.column_stack([np.full(1000, i), d.t, d.x, q]) for i, (d, q) in enumerate(raws)]
    header = "demo,t,x_0,x_1,x_2,quat_w,quat_x,quat_y,quat_z"
    np.savetxt(raw_csv, np.vstack(rows), delimiter=",", header=header, comments="", fmt="%.17g")
    assert main(["show", str(raw_csv)]) == 0
    assert capsys.readouterr().out == text.replace(str(path), str(raw_csv))
    # The fit records the quaternion's columns by name.
    out = tmp_path / "g.npz"
    assert main(["fit", "gmm", str(path), "-k", "2", "-o", str(out), "--fields", "t,quat"]) == 0
    assert GMM.load(out).info["dims"] == ["t", "quat_w", "quat_x", "quat_y", "quat_z"]


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["fit", "gmm", "missing.csv", "-k", "2", "-o", "m.npz"], "no such file"),
        (["fit", "gmm", "demos.txt", "-k", "2", "-o", "m.npz"], "DATA: expected a .csv or .npz"),
        (["fit", "gmm", "{csv}", "-k", "0", "-o", "m.npz"], "--components: expected an integer"),
        (["fit", "gmm", "{csv}", "-k", "2", "-o", "m.npz", "--fields", "x,q"], "--fields"),
        (["show", "{txt}"], "not a readable .npz"),  # a .csv is demonstrations: shown
    ],
)
def test_bad_input_exits_2_with_a_message(argv, message, demo_csv, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "notes.txt").write_text("t,x_0\n0,0\n")
    argv = [a.replace("{csv}", str(demo_csv)).replace("{txt}", "notes.txt") for a in argv]
    assert main(argv) == 2
    assert message in capsys.readouterr().err


def test_tpgmm_on_data_without_frames_is_refused(tmp_path, capsys):
    path = tmp_path / "noframes.csv"
    path.write_text("t,x_0\n0,0\n1,1\n2,4\n3,9\n")
    assert main(["fit", "tpgmm", str(path), "-k", "2", "-o", str(tmp_path / "m.npz")]) == 2
    assert "has no frames" in capsys.readouterr().err


def test_module_entry_point_runs():
    done = subprocess.run(
        [sys.executable, "-m", "compliant", "--version"],
        capture_output=True,
        text=True,
        check=True,
        cwd=ROOT,
    )
    assert done.stdout.startswith("compliant ")


#: What no --help may load: each costs seconds at start-up (SciPy's signal and stats alone 3 s).
HEAVY_MODULES = ("scipy", "mujoco", "matplotlib", "numba")


def test_help_of_every_command_imports_no_heavy_module():
    # In a fresh interpreter: this one has imported everything already. Deterministic, unlike
    # a timing (benchmarks/bench_startup.py times it).
    code = (
        "import sys, contextlib, io\n"
        "from compliant.cli import build_parser, main\n"
        "sub = next(a for a in build_parser()._actions if a.dest == 'command')\n"
        "for argv in [[], *([c] for c in sub.choices)]:\n"
        "    with contextlib.redirect_stdout(io.StringIO()):\n"
        "        assert main([*argv, '--help']) == 0, argv\n"
        f"print(' '.join(sorted(m for m in sys.modules if m.split('.')[0] in {HEAVY_MODULES!r})))"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT
    )
    assert done.stdout.strip() == ""


def test_the_parsers_choices_are_the_models_own():
    from compliant import cli
    from compliant.models.initialization import INITS
    from compliant.models.seds import OBJECTIVES

    assert cli.INITS == INITS and cli.OBJECTIVES == OBJECTIVES


def test_the_public_names_of_the_package_are_there():
    import compliant

    for name in compliant.__all__:
        assert getattr(compliant, name) is not None
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        compliant.nope  # noqa: B018


def test_reproduce_and_bench_parsers_offer_the_experiments():
    from compliant.cli import EXPERIMENTS, build_parser

    parser = build_parser()
    for name in (*EXPERIMENTS, "all"):
        assert parser.parse_args(["reproduce", name, "--quick"]).experiment == name
    args = parser.parse_args(["reproduce", "all", "--backend", "ray", "--video"])
    assert args.backend == "ray" and args.video and args.address is None
    args = parser.parse_args(["bench", "lasa", "--shapes", "Angle", "--repetitions", "1"])
    assert args.shapes == ["Angle"] and args.repetitions == 1


def test_reproduce_stiffness_quick_writes_metrics_claims_and_the_run(tmp_path, capsys):
    argv = ["reproduce", "stiffness", "--quick", "--out", str(tmp_path)]
    code = main(argv)
    out = capsys.readouterr().out
    metrics = json.loads((tmp_path / "stiffness" / "metrics.json").read_text())
    assert "[holds]" in out or "[DOES NOT HOLD]" in out
    assert code == 0  # every stiffness claim holds at --quick scale
    run = metrics["run"]
    assert run["seed"] == 0 and run["version"] == __version__
    assert run["command"] == ["compliant", *argv]
    assert run["settings"]["quick"] is True and run["settings"]["experiment"] == "stiffness"
    assert run["id"] in (tmp_path / "report.md").read_text()
    assert "checks pass" in out.splitlines()[-1]


@pytest.mark.parametrize(("argv", "expected"), [([], False), (["--tank", "on"], True)])
def test_reproduce_passes_the_tank_option_to_every_arm_experiment(monkeypatch, argv, expected):
    import compliant.experiments.nullspace as nullspace
    import compliant.experiments.stiffness as stiffness
    import compliant.experiments.transport as transport
    import compliant.experiments.tray as tray
    from compliant.cli import build_parser
    from compliant.cli.reproduce import _experiments

    seen = {}

    def fake(name):
        def run(**kwargs):
            seen[name] = kwargs["tank"]

        return run

    monkeypatch.setattr(transport, "run_transport", fake("transport"))
    monkeypatch.setattr(stiffness, "run_stiffness", fake("stiffness"))
    monkeypatch.setattr(nullspace, "run_nullspace", fake("nullspace"))
    # The tray runs in task space only: it has no arm, and the option does not reach it.
    monkeypatch.setattr(tray, "run_tray", lambda **kw: seen.update(tray="tank" in kw))
    args = build_parser().parse_args(["reproduce", "all", *argv])
    for run, _ in _experiments().values():
        run(True, 0, map, args.tank == "on")
    assert seen == {
        "transport": expected,
        "stiffness": expected,
        "nullspace": expected,
        "tray": False,
    }


@pytest.mark.parametrize(
    ("argv", "expected"), [([], False), (["--tank", "off"], False), (["--tank", "on"], True)]
)
def test_reproduce_tank_option_reaches_the_experiments(monkeypatch, tmp_path, argv, expected):
    from compliant.cli import reproduce
    from compliant.results import Claim, ExperimentResult

    seen = {}

    def make(name):
        def run(quick, seed, map_fn, tank):
            seen[name] = tank
            return ExperimentResult(name, {}, claims=[Claim("c", "m", True)], summary="s")

        return run, lambda result: {}

    monkeypatch.setattr(
        reproduce, "_experiments", lambda: {n: make(n) for n in reproduce.EXPERIMENTS}
    )
    assert main(["reproduce", "all", "--out", str(tmp_path / "out"), *argv]) == 0
    assert seen == dict.fromkeys(reproduce.EXPERIMENTS, expected)


def test_reproduce_model_option_reaches_the_stiffness_experiment_only(monkeypatch, tmp_path):
    from compliant.cli import reproduce
    from compliant.results import Claim, ExperimentResult

    seen = {}

    def make(name):
        def run(quick, seed, map_fn, tank, **extra):
            seen[name] = extra
            return ExperimentResult(name, {}, claims=[Claim("c", "m", True)], summary="s")

        return run, lambda result: {}

    monkeypatch.setattr(
        reproduce, "_experiments", lambda: {n: make(n) for n in reproduce.EXPERIMENTS}
    )
    assert main(["reproduce", "all", "--out", str(tmp_path / "out"), "--model", "lpvds"]) == 0
    assert seen == {"transport": {}, "stiffness": {"model": "lpvds"}, "nullspace": {}, "tray": {}}
    # The real stiffness entry takes the model on to run_stiffness.
    monkeypatch.undo()
    from compliant.experiments import stiffness

    got = {}
    monkeypatch.setattr(stiffness, "run_stiffness", lambda **kw: got.update(kw))
    reproduce._experiments()["stiffness"][0](True, 0, map, False, model="lpvds")
    assert got == {"quick": True, "random_state": 0, "tank": False, "model": "lpvds"}
