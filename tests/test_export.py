"""``compliant export`` and the plain-numpy evaluator: the exported skill, evaluated without
compliant, reproduces the library's SEDS velocities and stiffness, the transport gains and
command, and the DMP rollout."""

import ast
import dataclasses
import importlib.util
import json
import re
import warnings
from pathlib import Path

import numpy as np
import pytest

from compliant.cli import main
from compliant.data import DemoSet
from compliant.data.synthetic import point_to_point_3d
from compliant.export import DT, SCHEMA, VERSION, export_skill, write_skill
from compliant.gains.stiffness import StiffnessMap
from compliant.models import GMM, TPGMM
from compliant.policies.stiffness import StiffnessPolicy
from compliant.policies.transport import mi_controller
from compliant.skills import DEFAULT_STIFFNESS, _transport_plan, fit_dmp, fit_seds, pose_from_info

ROOT = Path(__file__).resolve().parents[1]
EVALUATOR = ROOT / "examples" / "skill_evaluator.py"
#: Agreement asked of the evaluator: relative to the largest value of the quantity compared.
RTOL = 1e-12


def _evaluator():
    spec = importlib.util.spec_from_file_location("skill_evaluator", EVALUATOR)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


ev = _evaluator()


def _close(a, b) -> bool:
    a, b = np.asarray(a), np.asarray(b)
    return a.shape == b.shape and np.abs(a - b).max() <= RTOL * max(np.abs(b).max(), 1e-300)


def _round_trip(doc, tmp_path) -> dict:
    path = tmp_path / "skill.json"
    write_skill(doc, path)
    return ev.load(path)


@pytest.fixture(scope="module")
def demos():
    return point_to_point_3d(random_state=0)


def _seds(demos, objective):
    report = fit_seds(demos, n_components=3, objective=objective, max_iter=60)
    report.model.info = report.info
    return report.model


def _points(demos, rng, n=400):
    X = demos.stack(["x"])[0]
    return X[rng.integers(0, len(X), n)] + rng.normal(0.0, 0.03, (n, 3))


def test_evaluator_imports_numpy_and_the_standard_library_only():
    tree = ast.parse(EVALUATOR.read_text(encoding="utf-8"))
    modules = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            modules |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            modules.add((node.module or "").split(".")[0])
    assert modules <= {"numpy", "json", "math", "sys", "argparse", "__future__"}, modules


def _saturation_and_far_points(seds, policy, doc, rng):
    """Points where the map saturates — the calibration reference's least and largest σ, at
    them and 1e-12 … 1e-2 m around them — and points 10⁴ m from the data, where one component
    takes all the responsibility (h_k = 1, so σ' is a component's own, up to rounding)."""
    cal = doc["stiffness"]["calibrated_along"]
    reference = np.empty((cal["steps"] + 1, 3))
    x = np.array(cal["start"])
    for i in range(len(reference)):
        reference[i] = x
        x = x + cal["dt"] * policy.velocity(x)
    sigma = np.sqrt(np.maximum(np.linalg.eigvalsh(seds.position_covariance(reference)), 0.0))
    ends = reference[[int(sigma.min(axis=1).argmin()), int(sigma.max(axis=1).argmax())]]
    steps = np.logspace(-12, -2, 40)[:, None] * rng.normal(size=(40, 3))
    near = np.concatenate([ends, ends[0] + steps, ends[1] + steps])
    away = rng.normal(size=(60, 3))
    far = np.concatenate([seds.target_, *seds.means_[:, :3]]).reshape(-1, 1, 3) + 1e4 * (
        away / np.linalg.norm(away, axis=1, keepdims=True)
    )
    return near, far.reshape(-1, 3)


@pytest.mark.parametrize("objective", ["likelihood", "mse"])
def test_seds_export_reproduces_velocity_stiffness_and_damping(demos, objective, tmp_path, rng):
    # "mse" re-estimates the Eq. 16 covariances, so they differ from the gate's: both exported.
    seds = _seds(demos, objective)
    doc = _round_trip(export_skill(seds), tmp_path)
    assert (doc["schema"], doc["version"], doc["kind"]) == (SCHEMA, VERSION, "seds")
    assert doc["stiffness"]["form"] == "continuous"
    skill = ev.SedsSkill(doc)
    smap = StiffnessMap(*DEFAULT_STIFFNESS)
    policy = StiffnessPolicy(seds, smap, doc["stiffness"]["sigma_range"])
    near, far = _saturation_and_far_points(seds, policy, doc, rng)
    for X in (_points(demos, rng), near, far):
        per_tick = [policy(x, x) for x in X]
        v, (K, D) = skill.velocity(X), skill.gains(X)
        v_batch, K_batch, D_batch = policy.batch(X, X)
        assert _close(v, seds.predict(X)) and _close(v, v_batch)
        assert _close(v, np.array([p[0] for p in per_tick]))
        # K and D, not eigenvectors: dsyev (per tick) and eigh (batch, evaluator) round
        # differently, and a matrix function of Σ̂ is as accurate as the map is continuous.
        assert _close(K, np.array([p[1] for p in per_tick])) and _close(K, K_batch)
        assert _close(D, np.array([p[2] for p in per_tick])) and _close(D, D_batch)
    s = np.linalg.eigvalsh(skill.gains(_points(demos, rng))[0])
    assert s.min() < 60.0 and s.max() > 200.0  # the data span the map's range
    # The points reach both saturations: σ' on σ_min and on σ_max to rounding, and past them.
    st = doc["stiffness"]
    rescaled = policy.rescale(
        np.sqrt(np.maximum(np.linalg.eigvalsh(seds.position_covariance(near)), 0.0))
    )
    assert abs(rescaled.min(axis=1)[0] - st["sigma_min"]) < 1e-12
    assert abs(rescaled.max(axis=1)[1] - st["sigma_max"]) < 1e-12
    assert rescaled.min() < st["sigma_min"] - 1e-9
    assert (rescaled >= st["sigma_max"] - 1e-12).sum() > 10


def test_a_printed_form_skill_is_evaluated_as_printed_away_from_its_steps(demos, tmp_path, rng):
    # Eq. 19 as printed steps at both bounds: there the evaluator and the library may land
    # on either side of a step (rounding), so they are compared where σ' is off the bounds.
    seds = _seds(demos, "likelihood")
    smap = StiffnessMap(*DEFAULT_STIFFNESS, form="report")
    doc = _round_trip(export_skill(seds, smap=smap), tmp_path)
    assert doc["stiffness"]["form"] == "report"
    skill = ev.SedsSkill(doc)
    policy = StiffnessPolicy(seds, smap, doc["stiffness"]["sigma_range"])
    X = _points(demos, rng)
    rescaled = policy.rescale(
        np.sqrt(np.maximum(np.linalg.eigvalsh(seds.position_covariance(X)), 0.0))
    )
    off = np.all(np.minimum(abs(rescaled - 1.0), abs(rescaled - 4.0)) > 1e-9, axis=1)
    assert off.sum() > 150  # the rest sit on σ_max: h_k = 1 for the start component
    K = skill.gains(X[off])[0]
    assert _close(K, np.array([policy(x, x)[1] for x in X[off]]))
    sigma = np.array([0.999999, 1.0, 3.999999, 4.0, 4.000001])
    sigma_m = (sigma - skill.offset) / skill.scale
    np.testing.assert_allclose(skill.eigenvalues(sigma_m), smap.eigenvalues(sigma), rtol=1e-9)
    assert skill.eigenvalues(sigma_m)[0] - skill.eigenvalues(sigma_m)[1] > 52.0  # the step


def test_seds_export_holds_the_model_bit_for_bit(demos, tmp_path):
    seds = _seds(demos, "likelihood")
    doc = _round_trip(export_skill(seds), tmp_path)
    for key, value in [
        ("priors", seds.priors_),
        ("means", seds.means_),
        ("covariances", seds.covariances_),
        ("A", seds.A_),
        ("b", seds.b_),
        ("target", seds.target_),
        ("position_covariances", seds.position_covariances_),
    ]:
        assert np.array_equal(np.array(doc[key]), value), key


def test_seds_sigma_range_is_the_calibration_along_the_reference_from_the_start(demos, tmp_path):
    seds = _seds(demos, "likelihood")
    smap = StiffnessMap(20.0, 500.0, *DEFAULT_STIFFNESS[2:])
    start = demos[1].x[0]
    doc = export_skill(seds, start=start, smap=smap)
    st = doc["stiffness"]
    assert (st["s_min"], st["s_max"]) == (20.0, 500.0)
    steps = st["calibrated_along"]["steps"]
    reference = np.empty((steps + 1, 3))
    x = start.copy()
    velocity = StiffnessPolicy(seds, smap).velocity
    for i in range(steps + 1):
        reference[i] = x
        x = x + DT * velocity(x)
    assert np.linalg.norm(reference[-1] - seds.target_) < 1e-3  # settled: the run's end
    expected = StiffnessPolicy.calibrate(seds, smap, reference).sigma_range
    assert st["sigma_range"] == list(expected)


def test_seds_sigma_range_is_the_one_simulate_runs_with(demos):
    # simulate's own calibration, on a short run (a start near the target: about 3 s).
    from compliant.skills import run_seds_on_arm

    seds = _seds(demos, "likelihood")
    start = demos[0].x[-40]
    ran = run_seds_on_arm(seds, start=start).metrics["settings"]["sigma_range_m"]
    assert export_skill(seds, start=start)["stiffness"]["sigma_range"] == ran


def _dmp_agrees(skill, dmp, case):
    """The evaluator's rollout against DMPRunner (what a loop runs) and DMP.rollout, each to
    RTOL of the largest |y|, |ẏ|, |ÿ|."""
    got = skill.rollout(**case)
    dt = case.get("dt", 0.001)
    runner = dmp.start(case.get("y0"), case.get("goal"), case.get("duration"))
    steps = [[v.copy() for v in runner.step(dt)] for _ in range(len(got[0]) - 1)]
    expected = dmp.rollout(**case)
    for j in range(3):  # y, ẏ, ÿ
        assert _close(got[j + 1][1:], np.array([s[j] for s in steps])), (case, j)
        assert _close(got[j + 1], expected[j + 1]), (case, j)
    np.testing.assert_array_equal(got[0], expected[0])


def test_dmp_export_reproduces_the_step_by_step_run_and_the_rollout(demos, tmp_path):
    dmp = fit_dmp(demos, n_basis=15, demo=2).model
    skill = ev.DmpSkill(_round_trip(export_skill(dmp), tmp_path))
    far = [1e4, -1e4, 1e4]
    cases = [
        {},
        {"y0": [0.1, 0.2, 0.3], "goal": [-0.5, 0.1, 0.4], "dt": 0.002, "duration": 2.0},
        {"goal": [-0.7, 0.3, 0.2], "horizon": 4.5},  # past the end: settles on the goal
        {"y0": far, "goal": [-1e4, 1e4, 0.0]},  # 10⁴ m away: amplitude scale ~10⁴
        {"goal": far, "horizon": 3.0},
    ]
    for case in cases:
        _dmp_agrees(skill, dmp, case)


def test_dmp_export_reproduces_both_sides_of_the_amplitude_rule(tmp_path):
    # A demonstration whose z comes back to its start: that dimension is translated (a = 1),
    # the others scaled. Amplitudes on both sides of amplitude_tol's threshold.
    from compliant.models import DMP

    t = np.linspace(0.0, 1.0, 1001)
    bump = np.sin(np.pi * t) ** 2
    Y = np.column_stack([0.3 * t**2 * (3 - 2 * t), 0.2 * bump, 0.1 * bump + 2e-4 * t])
    dmp = DMP(n_dims=3, n_basis=15, amplitude_tol=0.01).imitate(t, Y)
    skill = ev.DmpSkill(_round_trip(export_skill(dmp), tmp_path))
    scale = skill.scale(np.zeros(3), np.array([0.6, 0.5, 0.4]))
    assert scale[0] == pytest.approx(2.0) and scale[1] == scale[2] == 1.0
    np.testing.assert_array_equal(scale, dmp.amplitude_scale(np.zeros(3), [0.6, 0.5, 0.4]))
    for case in ({}, {"y0": [0.0, 0.0, 0.0], "goal": [0.6, 0.5, 0.4]}, {"goal": [1e4] * 3}):
        _dmp_agrees(skill, dmp, case)


@pytest.fixture(scope="module")
def transport_model():
    demos = DemoSet.load(ROOT / "examples" / "transport_demos.npz")
    fields = ("t", "x", "dx", "f")
    X, lengths = demos.stack(fields)
    A, b = demos.stack_frames(fields)
    model = TPGMM(4, reg=1e-6, init="kbins", max_iter=100).fit(X, A, b, lengths)
    from compliant.cli import _transport_info

    model.info = {"fields": list(fields), **_transport_info(fields, demos)}
    return model


def test_transport_export_reproduces_the_time_driven_command(transport_model, tmp_path, rng):
    from compliant.sim.transport import TransportScene

    doc = _round_trip(export_skill(transport_model), tmp_path)
    assert doc["kind"] == "transport" and doc["dt"] == DT
    start, goal = pose_from_info(transport_model, 0), pose_from_info(transport_model, 1)
    _, plan, _ = _transport_plan(transport_model, TransportScene(), start, goal)
    for key, value in [("reference", plan.zeta_bar), ("KP", plan.KP), ("KF", plan.KF)]:
        assert np.array_equal(np.array(doc[key]), value), key
    skill, control = ev.TransportSkill(doc), mi_controller(plan)
    spread = np.array([0.01] * 3 + [0.05] * 3 + [2.0] * 3)
    ticks = np.concatenate([rng.integers(0, len(plan.zeta_bar) + 500, 300), [0, 10_000]])
    ticks = np.concatenate([ticks, [10**7, len(plan.zeta_bar) - 1, len(plan.zeta_bar)]])
    for far in (0.0, 1e4):  # near the plan, and 10⁴ m (m/s, N) off it
        got, expected = [], []
        for i in ticks:
            zeta = plan.zeta_bar[min(i, len(plan.zeta_bar) - 1)] + rng.normal(0.0, spread)
            zeta = zeta + far * rng.choice([-1.0, 1.0], 9)
            got.append(skill.command(int(i), zeta[:3], zeta[3:6], zeta[6:]))
            expected.append(control(int(i), zeta[:3], zeta[3:6], zeta[6:]))
        assert _close(got, expected)
    assert skill.tick(12.0) == len(plan.zeta_bar) - 1  # past the plan its last step holds


def test_transport_export_reproduces_the_skill_that_follows_its_partner(
    transport_model, tmp_path, rng
):
    from compliant.policies.transport import PartnerPhase, partner_controller
    from compliant.sim.transport import TransportScene

    doc = _round_trip(export_skill(transport_model), tmp_path)
    start, goal = pose_from_info(transport_model, 0), pose_from_info(transport_model, 1)
    _, plan, _ = _transport_plan(transport_model, TransportScene(), start, goal)
    # This K = 4 model's f̄ never falls to 0 (GMR blends the end into the start): release it
    # at 9 s in both, so that the branch that waits for the release is taken too.
    reference = plan.zeta_bar.copy()
    reference[9000:, 6:9] = 0.0
    plan = dataclasses.replace(plan, zeta_bar=reference)
    doc["reference"] = reference.tolist()
    phase = PartnerPhase.from_model(transport_model, DT)
    follower, control = ev.PartnerFollower(doc), partner_controller(plan, phase)
    assert _close(follower.direction, phase.direction) and _close(follower.deadband, phase.deadband)
    assert follower.wait_step == phase.wait_step == 9000 - round(phase.chord_span / DT)
    # Once in the carry a partner who holds back, pushes on, holds back hard (a stop whatever
    # the force), pulls on hard (the rate's bound) and pulls the object down against the
    # horizontal progress (the vertical part dropped), then a grasp still closed past the
    # demonstrations' release (the phase waits): every branch of the law is taken.
    pushes = [(1000, -8.0, 1.0), (1000, 8.0, 1.0), (500, -80.0, 1.0), (500, 80.0, 1.0)]
    pushes = [(0.0, 1.0)] * 2600 + [(p, z) for n, p, z in pushes for _ in range(n)]
    pushes += [(8.0, -1.0)] * 500 + [(0.0, 1.0)] * 3500
    got, expected, phases = [], [], []
    for i, (push, flip) in enumerate(pushes):
        j = min(round(follower.phase / DT), len(plan.zeta_bar) - 1)
        ref, c = plan.zeta_bar[j], follower.direction[j] * np.array([1.0, 1.0, flip])
        f = ref[6:9] + push * c + rng.normal(0.0, 0.5, 3)
        if j >= follower.wait_step:
            f = np.array([0.0, 0.0, -5.0])  # still held at the release
        x, dx = ref[:3] + rng.normal(0.0, 1e-3, 3), ref[3:6] + rng.normal(0.0, 1e-2, 3)
        got.append(follower.command(x, dx, f))
        expected.append(control(i, x, dx, f))
        phases.append((follower.phase, control.phases[-1]))
    assert _close(got, expected)
    assert _close([p[0] for p in phases], [p[1] for p in phases])
    rates = np.diff([p[1] for p in phases]) / DT
    assert phases[-1][1] - phases[-500][1] < 0.05  # waits for the release, holding
    assert rates.min() < 0.05 and rates.max() > 1.95  # stopped and caught up, not a clock


def test_models_without_a_per_tick_skill_are_refused_naming_model(rng):
    from compliant.models import TPHSMM

    demos = DemoSet.load(ROOT / "examples" / "transport_demos.npz")
    X, lengths = demos.stack(("t", "x"))
    A, b = demos.stack_frames(("t", "x"))
    not_transport = TPGMM(2).fit(X, A, b, lengths)
    for model, message in [
        (GMM(2).fit(rng.normal(size=(50, 2))), "MODEL: a GMM is a density"),
        (TPHSMM(2), "MODEL: a TPHSMM has no 1 kHz skill"),
        (not_transport, "MODEL: the arm runs a TP-GMM learned on the transport layout"),
        (
            demos,
            "MODEL: export writes a SEDS, LPV-DS, TP-GMM transport, DMP or QuaternionDMP skill; "
            "got a DemoSet",
        ),
    ]:
        with pytest.raises(ValueError, match=re.escape(message)):
            export_skill(model)


def test_a_non_finite_skill_is_not_written(tmp_path):
    path = tmp_path / "s.json"
    with pytest.raises(ValueError, match="non-finite"):
        write_skill({"schema": SCHEMA, "x": [1.0, float("nan")]}, path)
    assert not path.exists()


def test_cli_export_writes_a_skill_the_evaluator_reads_and_keeps_an_existing_file(tmp_path, capsys):
    model, out = tmp_path / "dmp.npz", tmp_path / "skill.json"
    data = ROOT / "examples" / "point_to_point.csv"
    assert main(["fit", "dmp", str(data), "-o", str(model)]) == 0
    assert main(["export", str(model), "--out", str(out)]) == 0
    assert "exported a dmp skill" in capsys.readouterr().out
    doc = ev.load(out)
    assert doc["kind"] == "dmp" and len(doc["weights"]) == 3
    before = out.read_bytes()
    assert main(["export", str(model), "--out", str(out)]) == 2
    assert "--force" in capsys.readouterr().err
    assert out.read_bytes() == before
    assert main(["export", str(model), "--out", str(out), "--force"]) == 0


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--stiffness", "10,20"], "--stiffness: an option of a SEDS or LPV-DS skill"),
        (["--start-pose", "0,0,0"], "--start-pose: an option of a TP-GMM"),
    ],
)
def test_cli_export_refuses_options_of_another_kind(tmp_path, capsys, extra, message):
    model = tmp_path / "dmp.npz"
    data = ROOT / "examples" / "point_to_point.csv"
    assert main(["fit", "dmp", str(data), "-o", str(model)]) == 0
    assert main(["export", str(model), "--out", str(tmp_path / "s.json"), *extra]) == 2
    assert message in capsys.readouterr().err


def test_evaluator_refuses_another_schema_or_version(tmp_path):
    path = tmp_path / "s.json"
    path.write_text(json.dumps({"schema": SCHEMA, "version": VERSION + 1}), encoding="utf-8")
    with pytest.raises(ValueError, match=r"version 3; this reads versions \[1, 2\]"):
        ev.load(path)
    assert VERSION == ev.VERSION == 2
    path.write_text(json.dumps({"schema": "other"}), encoding="utf-8")
    with pytest.raises(ValueError, match=r"not a compliant\.skill"):
        ev.load(path)


def test_version_1_documents_still_load_as_they_were_evaluated(demos, tmp_path, rng):
    """Version 1 had no stiffness.form: its SEDS map was Eq. 19 as printed, so a version-1
    document reads as form "report" and evaluates as the version-2 document of that form; its
    transport table reads as it is; its follower's (older) phase law is refused."""
    seds = _seds(demos, "likelihood")
    printed = export_skill(seds, smap=StiffnessMap(*DEFAULT_STIFFNESS, form="report"))
    old = json.loads(json.dumps(printed))
    old["version"] = 1
    del old["stiffness"]["form"]
    v1 = _round_trip(old, tmp_path)
    assert v1["stiffness"]["form"] == "report"
    X = _points(demos, rng)
    np.testing.assert_array_equal(
        ev.SedsSkill(v1).gains(X)[0], ev.SedsSkill(_round_trip(printed, tmp_path)).gains(X)[0]
    )
    table = {
        "schema": SCHEMA,
        "version": 1,
        "kind": "transport",
        "dt": DT,
        "reference": [[0.0] * 9] * 3,
        "KP": [np.eye(3).tolist()] * 3,
        "KV": [np.eye(3).tolist()] * 3,
        "KF": [np.zeros((3, 3)).tolist()] * 3,
        "u_ff": [[0.0] * 3] * 3,
        "follower": {"stall_force": 30.0},
    }
    doc = _round_trip(table, tmp_path)
    assert ev.TransportSkill(doc).command(1, [0.1, 0, 0], [0, 0, 0], [0, 0, 0])[0] == -0.1
    with pytest.raises(ValueError, match="follower: this document's phase law"):
        ev.PartnerFollower(doc)


def test_seds_export_carries_the_tank_and_the_evaluator_runs_it_as_the_library(
    demos, tmp_path, rng
):
    from compliant.control.energy_tank import EnergyTank

    seds = _seds(demos, "likelihood")
    doc = _round_trip(export_skill(seds), tmp_path)
    t = doc["energy_tank"]
    assert t["stiffness_floor"] == doc["stiffness"]["s_min"] and t["dt"] == DT
    ours = EnergyTank(t["stiffness_floor"], t["energy_min"], t["energy_max"], dt=t["dt"])
    theirs = ev.EnergyTank(doc)
    K, D = ev.SedsSkill(doc).gains(_points(demos, rng))
    refused, capped = 0, 0
    # Errors as the loop sees them, then 10⁴ m ones: the stiffness change cannot be paid (the
    # floor) and the damper's work fills the tank past its cap (energy_max).
    size = np.r_[np.full(len(K) - 40, 0.05), np.full(40, 1e4)]
    for k, d, r in zip(K, D, size, strict=True):
        x_err, v_err = rng.uniform(-r, r, 3), rng.uniform(-6 * r, 6 * r, 3)
        applied, _ = ours.step(x_err, v_err, k, d)
        np.testing.assert_array_equal(theirs.step(x_err, v_err, k, d), applied)
        e = float(rng.uniform(-0.01, 0.02))
        assert theirs.pay(e) == ours.pay(e)
        assert theirs.energy == ours.energy
        refused += not np.array_equal(applied, k)
        capped += theirs.energy == t["energy_max"]
    assert 0 < refused == ours.n_refused < len(K)  # both branches were taken
    assert capped > 0


def test_evaluator_command_line_prints_usage_and_refuses_a_bad_file_in_one_line(tmp_path):
    import subprocess
    import sys

    def run(*args):
        return subprocess.run(
            [sys.executable, str(EVALUATOR), *args], capture_output=True, text=True, timeout=60
        )

    out = run("--help")
    assert out.returncode == 0 and out.stdout.startswith("usage: skill_evaluator.py")
    assert "SKILL.json" in out.stdout and out.stderr == ""
    out = run(str(tmp_path / "missing.json"))
    assert out.returncode == 2 and "Traceback" not in out.stderr
    assert out.stderr.strip().splitlines()[-1].startswith("skill_evaluator.py: error: SKILL.json")
    bad = tmp_path / "old.json"
    bad.write_text(json.dumps({"schema": SCHEMA, "version": 3}), encoding="utf-8")
    out = run(str(bad))
    assert out.returncode == 2 and "version 3" in out.stderr and "Traceback" not in out.stderr


# ------------------------------------------------------------------- quaternion DMP
def _quaternion_demo():
    from compliant.manifolds import quat_exp, quat_multiply

    t = np.linspace(0.0, 1.2, 1201)
    x = t / 1.2
    s = 10 * x**3 - 15 * x**4 + 6 * x**5
    V = np.column_stack([0.5 * s, 0.3 * np.sin(np.pi * x), 2.6 * s])  # a turn of ~150°
    return t, quat_multiply(quat_exp(V), quat_exp([0.1, -0.2, 0.3]))


@pytest.mark.parametrize("formulation", ["koutras", "ude"])
def test_quaternion_dmp_export_reproduces_the_runner_with_goal_switches(formulation, tmp_path):
    """The evaluator's run against QuaternionDMPRunner, tick by tick, to RTOL of the largest
    |q|, |ω|, |ω̇|: at the demonstration, from starts and goals up to 170° away from it, with
    another τ, dt and initial ω, and through goal switches — one to half a turn ahead
    mid-motion (Ude's error crosses π there) and one back."""
    from compliant.manifolds import quat_exp, quat_multiply
    from compliant.models import QuaternionDMP

    t, Q = _quaternion_demo()
    dmp = QuaternionDMP(n_basis=40, formulation=formulation).imitate(t, Q)
    skill = ev.QuaternionDmpSkill(_round_trip(export_skill(dmp), tmp_path))
    assert skill.formulation == formulation
    far_q0 = quat_multiply(quat_exp([2.9, 0.3, -0.4]), Q[0])
    far_goal = quat_multiply(quat_exp([-0.6, 2.7, 0.9]), Q[-1])
    cases = [
        ({}, 1000, DT, {}),
        ({"q0": far_q0, "goal": far_goal, "omega0": [1.0, -2.0, 0.5]}, 1500, DT, {}),
        ({"goal": far_goal, "duration": 2.0}, 600, 0.002, {}),
        ({}, 1600, DT, {400: ("ahead", 181.0), 1200: ("to", Q[-1])}),
        ({"q0": far_q0}, 1200, DT, {300: ("ahead", 120.0), 900: ("ahead", -175.0)}),
    ]
    for kwargs, n, dt, switches in cases:
        ours, theirs = dmp.start(**kwargs), skill.start(**kwargs)
        rows_ours, rows_theirs = [], []
        for k in range(n):
            if k in switches:
                how, value = switches[k]
                goal = (
                    quat_multiply(quat_exp([0.0, 0.0, np.radians(value)]), ours.q)
                    if how == "ahead"
                    else value
                )
                ours.set_goal(goal)
                theirs.set_goal(goal)
            rows_ours.append(np.concatenate(ours.step(dt)))
            rows_theirs.append(np.concatenate(theirs.step(dt)))
        a, b = np.array(rows_theirs), np.array(rows_ours)
        a[:, :4] *= np.sign(np.sum(a[:, :4] * b[:, :4], axis=1))[:, None]
        for sl in (slice(0, 4), slice(4, 7), slice(7, 10)):
            assert _close(a[:, sl], b[:, sl]), (formulation, kwargs.keys(), switches, sl)


# ------------------------------------------------------------------------ full-pose GMM
def _pose_carry(spread_deg, n_demos=4, seed=0, n=40, duration=3.0, frames=False):
    """The flange carried 19 cm, tool down, turning about the base z by 40° ± ``spread_deg``
    (the yaw varies at the goal, the tilt is agreed on); with ``frames`` the goal frame turns
    with the demonstration's yaw."""
    from scipy.spatial.transform import Rotation

    from compliant.data import Demonstration, Frame
    from compliant.manifolds import quat_exp, quat_multiply
    from compliant.sim.arm import REPORT_START, TOOL_DOWN

    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, duration, n)
    s = np.clip(t / (0.85 * duration), 0.0, 1.0)
    s = 3 * s**2 - 2 * s**3
    down = Rotation.from_matrix(TOOL_DOWN)
    out = []
    for yaw in np.radians(40.0 + np.linspace(-spread_deg, spread_deg, n_demos)):
        goal = REPORT_START + np.array([0.1, 0.15, 0.0]) + 0.005 * rng.normal(size=3)
        end = goal + [0.0, 0.0, 0.05]
        x = REPORT_START + np.outer(s, end - REPORT_START) + 0.001 * rng.normal(size=(n, 3))
        turn = Rotation.from_rotvec(np.outer(s * yaw, [0.0, 0.0, 1.0]))
        q = quat_multiply(
            quat_exp(0.003 * rng.normal(size=(n, 3))), (turn * down).as_quat(scalar_first=True)
        )
        q *= np.where(rng.random(n) < 0.3, -1.0, 1.0)[:, None]
        fr = None
        if frames:
            fr = [
                Frame(np.eye(3), REPORT_START.copy()),
                Frame(Rotation.from_euler("z", yaw).as_matrix(), goal),
            ]
        out.append(Demonstration(t, x, quat=q, frames=fr))
    return DemoSet(out)


@pytest.fixture(scope="module")
def pose_models(tmp_path_factory):
    """A full-pose GMM whose yaw spread saturates the rotational map at both ends (0.2° of
    noise: stiff; ±30° at the goal: compliant), and a full-pose TP-GMM in 2 frames."""
    from compliant.skills import load_model

    d = tmp_path_factory.mktemp("pose_export")
    _pose_carry(30.0).save(d / "carry.npz")
    _pose_carry(20.0, frames=True).save(d / "framed.npz")
    for name, data, kind in (("gmm", "carry", "gmm"), ("tp", "framed", "tpgmm")):
        argv = ["fit", kind, str(d / f"{data}.npz"), "-k", "4", "--fields", "t,x,quat"]
        assert main([*argv, "-o", str(d / f"{name}.npz")]) == 0
    return {name: load_model(d / f"{name}.npz") for name in ("gmm", "tp")} | {"dir": d}


def _pose_agrees(sk, gmm, doc, t):
    """The evaluator's x̄, q̄, Σ̂, K, K_R and damping at times t against the library's."""
    from compliant.gains.stiffness import RotationalStiffnessMap, pose_stiffness
    from compliant.sim.pose_skill import pose_gains

    mean, cov = gmm.regress([0], list(range(1, 8))).predict(t[:, None])
    x, q, c = sk.predict(t)
    assert _close(x, mean[:, :3]) and _close(q, mean[:, 3:]) and _close(c, cov)
    K, K_R, D, D_R = sk.gains(c)
    K_lib, KR_lib = pose_gains(cov, doc["stiffness"]["sigma_range"])
    assert _close(K, K_lib) and _close(K_R, KR_lib)
    inertia = doc["damping"]["rotational_inertia"]
    ps = pose_stiffness(
        cov, StiffnessMap(*DEFAULT_STIFFNESS), RotationalStiffnessMap(), inertia=inertia
    )
    assert _close(K_R, ps.K_rot) and _close(D, StiffnessMap().damping(K_lib))
    assert _close(D_R, ps.D_rot)
    return K, K_R


def test_full_pose_gmm_export_reproduces_reference_covariance_and_both_stiffnesses(
    pose_models, tmp_path
):
    """x̄(t), q̄(t) (the manifold GMR), Σ̂(t) and K(t), K_R(t) to 1e-12 on simulate's grid, far
    beyond the demonstrations' time and at both saturations of both maps."""
    from compliant.sim.pose_skill import gmm_reference, time_span

    gmm = pose_models["gmm"]
    doc = export_skill(gmm)
    assert doc["kind"] == "pose_gmm" and doc["version"] == VERSION
    sk = ev.skill(_round_trip(doc, tmp_path))
    ref, _ = gmm_reference(gmm, DT)
    t0, t1 = time_span(gmm)
    assert doc["time_span"] == [t0, t1] and doc["steps"] == len(ref.t) - 1
    grid = ref.t + t0
    # The grid's least and largest position σ: where the rescaled map reaches its bounds.
    grid_cov = gmm.regress([0], list(range(1, 8))).predict(grid[:, None])[1]
    sigma = np.sqrt(np.maximum(np.linalg.eigvalsh(grid_cov[:, :3, :3]), 0.0))
    ends = grid[[int(np.argmin(sigma.min(axis=1))), int(np.argmax(sigma.max(axis=1)))]]
    t = np.concatenate([grid[::25], ends, [t0 - 30.0, t1 + 30.0, t1 + 1e3, -1e3]])
    K, K_R = _pose_agrees(sk, gmm, doc, t)
    # On the grid the evaluator's gains are the ones the arm runs.
    _, _, c = sk.predict(grid[::25])
    Kg, KRg, _, _ = sk.gains(c)
    assert _close(Kg, ref.K[::25]) and _close(KRg, ref.K_R[::25])
    # Both saturations of both maps are among the points compared.
    k, kr = np.linalg.eigvalsh(K), np.linalg.eigvalsh(K_R)
    st, rt = doc["stiffness"], doc["rotational_stiffness"]
    assert np.isclose(k.max(), st["s_max"], rtol=1e-9) and np.isclose(
        k.min(), st["s_min"], rtol=1e-9
    )
    assert np.isclose(kr.max(), rt["s_max"], rtol=1e-9)
    assert np.isclose(kr.min(), rt["s_min"], rtol=1e-9)


def test_full_pose_gmm_export_reproduces_the_commanded_velocities_on_simulates_grid(
    pose_models, tmp_path
):
    """q_d and ω_d as simulate feeds them (its reference's second-order differences on the
    grid) to 1e-12, and ẋ_d to what the difference quotient makes of x̄'s last-digit
    differences (its coefficients sum to at most 2.5/dt): on the whole grid and, at its
    interior rows, on a window of it."""
    from compliant.sim.pose_skill import gmm_reference

    gmm = pose_models["gmm"]
    sk = ev.skill(_round_trip(export_skill(gmm), tmp_path))
    ref, _ = gmm_reference(gmm, DT)
    x, dx, q, omega = sk.reference()
    assert _close(x, ref.x) and _close(omega, ref.omega)
    rounding = 2.5 / DT * np.abs(x - ref.x).max()  # ~1e-13 m/s: x̄ differs in its last bit
    assert np.abs(dx - ref.dx).max() <= RTOL * np.abs(ref.dx).max() + rounding
    sign = 1.0 if q[0] @ ref.quat[0] >= 0.0 else -1.0  # one rotation path either way
    assert _close(sign * q, ref.quat)
    assert np.linalg.norm(ref.omega, axis=1).max() > 0.1  # the skill turns
    window = slice(400, 460)
    _, dx, _, omega = sk.reference(sk.grid()[window])
    inner = slice(window.start + 1, window.stop - 1)
    assert np.abs(dx[1:-1] - ref.dx[inner]).max() <= RTOL * np.abs(ref.dx).max() + rounding
    assert _close(omega[1:-1], ref.omega[inner])
    with pytest.raises(ValueError, match="t: expected at least 3 strictly increasing"):
        sk.reference(sk.grid()[:2])


def test_full_pose_tpgmm_export_is_the_product_at_the_given_poses(pose_models, tmp_path):
    """A full-pose TP-GMM exported at a goal yawed beyond every demonstration is the GMM of its
    product there (what simulate runs), reproduced to 1e-12; another goal is another skill."""
    from compliant.sim.pose_skill import gmm_reference, time_span, tpgmm_product
    from compliant.skills import pose

    tp = pose_models["tp"]
    at = np.array(tp.info["first_demo_frames"][1]["position"])
    given = [at[0] + 0.03, at[1] - 0.02, np.radians(70.0)]  # the demonstrations' yaw: 20–60°
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the product on the manifold converged
        doc = export_skill(tp, poses=(None, pose("goal_pose", given)))
        product = tpgmm_product(tp, None, given)
    assert doc["kind"] == "pose_gmm" and doc["frames"] == product.info["frames"]
    sk = ev.skill(_round_trip(doc, tmp_path))
    t0, t1 = time_span(product)
    t = np.concatenate([np.linspace(t0, t1, 60), [t0 - 20.0, t1 + 20.0]])
    _pose_agrees(sk, product, doc, t)
    ref, _ = gmm_reference(product, DT)
    x, q, _ = sk.predict(ref.t[-1:] + t0)
    sign = np.sign(q[0] @ ref.quat[-1])  # the arm's reference keeps its signs continuous
    assert _close(sign * q[0], ref.quat[-1]) and _close(x[0], ref.x[-1])
    default = ev.skill(_round_trip(export_skill(tp), tmp_path))
    assert not _close(default.predict([t1])[1], q)


def test_a_mutated_full_pose_document_is_refused_or_disagrees(pose_models, tmp_path):
    """The evaluator reads the numbers it is given: a changed prior, a mean turned by 1°, a
    covariance rule or time span changed either fails to load, naming the field, or no
    longer reproduces the library."""
    gmm = pose_models["gmm"]
    doc = _round_trip(export_skill(gmm), tmp_path)
    t = np.linspace(*doc["time_span"], 40)
    mean = gmm.regress([0], list(range(1, 8))).predict(t[:, None], return_cov=False)
    assert _close(ev.skill(doc).predict(t)[1], mean[:, 3:])

    def mutated(change):
        bad = json.loads(json.dumps(doc))
        change(bad)
        return bad

    half = np.radians(0.5)
    turned = mutated(
        lambda d: d["means"][0].__setitem__(slice(4, 8), [np.cos(half), 0.0, 0.0, np.sin(half)])
    )
    reweighted = mutated(lambda d: d["priors"].__setitem__(0, d["priors"][0] * 2.0))
    for bad in (turned, reweighted):
        assert not _close(ev.skill(bad).predict(t)[1], mean[:, 3:])
    for change, field in [
        (lambda d: d["means"][1].__setitem__(4, 2.0), "means"),
        (lambda d: d.__setitem__("covariance_rule", "mean"), "covariance_rule"),
        (lambda d: d.__setitem__("layout", ["t", "quat_w"]), "layout"),
        (lambda d: d["covariances"].pop(), "means, covariances"),
        (
            lambda d: d["rotational_stiffness"].__setitem__("sigma_range", [0.0, 1.0]),
            "rotational_stiffness",
        ),
    ]:
        with pytest.raises(ValueError, match=re.escape(field)):
            ev.skill(mutated(change))


def test_cli_exports_a_full_pose_gmm_and_tpgmm_that_were_refused(pose_models, tmp_path, capsys):
    d = pose_models["dir"]
    for name, extra in (("gmm", []), ("tp", ["--goal-pose", "-0.43,-0.29,1.2"])):
        out = tmp_path / f"{name}.json"
        assert main(["export", str(d / f"{name}.npz"), "--out", str(out), *extra]) == 0
        printed = capsys.readouterr().out
        assert "exported a pose_gmm skill" in printed and "K_R" in printed
        assert ev.load(out)["kind"] == "pose_gmm"
    assert (
        main(
            [
                "export",
                str(d / "gmm.npz"),
                "--out",
                str(tmp_path / "x.json"),
                "--goal-pose",
                "0,0,0",
            ]
        )
        == 2
    )
    assert "--goal-pose: an option of a TP-GMM" in capsys.readouterr().err
    # Without time there is no reference to play: still refused, naming MODEL.
    argv = ["fit", "gmm", str(d / "carry.npz"), "-k", "3", "--fields", "x,quat"]
    assert main([*argv, "-o", str(tmp_path / "no_time.npz")]) == 0
    assert main(["export", str(tmp_path / "no_time.npz"), "--out", str(tmp_path / "n.json")]) == 2
    assert "MODEL: a full-pose GMM runs on the arm as t → [x, quat]" in capsys.readouterr().err


# ------------------------------------------------------------- SEDS with a learned orientation
@pytest.fixture(scope="module")
def seds_tool():
    """A SEDS skill and a GMM on [x, q] of its demonstrations with the tool turning by 40° and
    tilting by a spread that narrows to the target (tests/test_seds_orientation.py's data)."""
    from compliant.manifolds import Euclidean, Product, UnitQuaternion
    from compliant.policies.stiffness import point_to_point_model
    from tests.test_seds_orientation import turning_tool

    demos = turning_tool(point_to_point_3d(random_state=0))
    X = np.vstack([np.hstack([d.x, d.quat]) for d in demos])
    gmm = GMM(4, random_state=0, manifold=Product(Euclidean(3), UnitQuaternion())).fit(X)
    return point_to_point_model(quick=True), gmm, X


def _orientation_agrees(sk, tool, P, robot=None):
    """The evaluator's q̄, Σ_q, K_R and D_R at points P against SedsOrientation's and
    seds_on_arm's per-tick commands (K_R × the wrist factor, D_R = 2√(K_R I_R))."""
    from compliant.sim.pose_tracking import wrist
    from compliant.sim.seds_on_arm import orientation_ticks

    factor, inertia = wrist(robot)
    q, cov, K_R, D_R = sk.orientation(P, rotational_factor=factor, inertia=inertia)
    mean, cov_lib = tool.gmr.predict(P)
    # Both keep w ≥ 0; the tool points down (w ≈ 1e-17), where that sign is rounding's: one
    # rotation either way, so q is compared as a rotation (its sign aligned).
    sign = np.where(np.sum(q * mean, axis=1) < 0.0, -1.0, 1.0)[:, None]
    assert _close(q, sign * mean) and _close(cov, cov_lib)
    ticks = orientation_ticks(tool, P, DT, robot)
    assert _close(K_R, ticks["K_R"]) and _close(D_R, ticks["D_R"])
    return K_R


def test_seds_export_with_orientation_reproduces_the_learned_orientation(seds_tool, tmp_path):
    """q̄(x), Σ_q(x), K_R(x) and D_R of simulate --orientation to 1e-12 at the data and 10⁴ m
    away from it, on the LWR4+ and the WAM (its wrist factor), at both saturations of a
    rotational map whose σ range lies inside the data's."""
    from compliant.gains.stiffness import RotationalStiffnessMap
    from compliant.policies.seds_orientation import SedsOrientation
    from compliant.sim.arm import REPORT_START

    seds, gmm, X = seds_tool
    P = np.vstack([X[::40, :3], X[:3, :3] + 1e4, -1e4 * X[:2, :3]])
    for rmap in (None, RotationalStiffnessMap(sigma_min=0.002, sigma_max=0.05)):
        tool = SedsOrientation(gmm, rmap=rmap)
        doc = export_skill(seds, start=REPORT_START, orientation=tool)
        sk = ev.skill(_round_trip(doc, tmp_path))
        for robot in (None, "wam"):
            _orientation_agrees(sk, tool, P, robot)
        # The position law is today's: the document is the one without orientation, plus it.
        assert {k: v for k, v in doc.items() if k != "orientation"} == export_skill(
            seds, start=REPORT_START
        )
    # The second map's both saturations are among the points compared (the LWR4+'s factor 1).
    kr = np.linalg.eigvalsh(sk.orientation(P)[2])
    rt = doc["orientation"]["rotational_stiffness"]
    assert np.isclose(kr.max(), rt["s_max"], rtol=1e-9)
    assert np.isclose(kr.min(), rt["s_min"], rtol=1e-9)


def test_lpvds_export_carries_the_same_orientation(seds_tool, tmp_path):
    from compliant.policies.seds_orientation import SedsOrientation
    from compliant.sim.arm import REPORT_START
    from compliant.skills import fit_lpvds

    _, gmm, X = seds_tool
    ds = fit_lpvds(point_to_point_3d(random_state=0), n_components=2).model
    doc = export_skill(ds, start=REPORT_START, orientation=gmm)
    assert doc["kind"] == "lpvds"
    sk = ev.skill(_round_trip(doc, tmp_path))
    _orientation_agrees(sk, SedsOrientation(gmm), X[::60, :3])


def _mutated(doc, path, value):
    doc = json.loads(json.dumps(doc))
    block = doc["orientation"]
    for key in path[:-1]:
        block = block[key]
    block[path[-1]] = value
    return doc


@pytest.mark.parametrize(
    ("path", "value", "match"),
    [
        (("means", 0, 3), 0.9, "quaternion columns are not unit"),
        (("layout",), ["x_0", "x_1", "x_2", "quat_x", "quat_y", "quat_z", "quat_w"], "layout"),
        (("rotational_stiffness", "sigma_range"), [0.0, 1.0], "not rescaled"),
        (("covariance_rule",), "mean", "covariance_rule"),
        (("damping", "rotational_inertia"), 0.0, "rotational_inertia"),
        (("covariances", 0, 0, 0), -1.0, "input covariance is not positive"),
    ],
)
def test_a_mutated_orientation_block_is_refused(seds_tool, path, value, match):
    from compliant.sim.arm import REPORT_START

    seds, gmm, _ = seds_tool
    doc = export_skill(seds, start=REPORT_START, orientation=gmm)
    ev.skill(doc)  # the block as written reads
    with pytest.raises(ValueError, match=match):
        ev.skill(_mutated(doc, path, value))


def test_a_mutated_orientation_covariance_disagrees(seds_tool):
    """The comparison can fail: one component's rotational covariance scaled by 1.5 moves
    Σ_q and K_R far beyond 1e-12."""
    from compliant.policies.seds_orientation import SedsOrientation
    from compliant.sim.arm import REPORT_START

    seds, gmm, X = seds_tool
    doc = export_skill(seds, start=REPORT_START, orientation=gmm)
    cov = np.array(doc["orientation"]["covariances"])
    cov[:, 3:, 3:] *= 1.5
    sk = ev.skill(_mutated(doc, ("covariances",), cov.tolist()))
    with pytest.raises(AssertionError):
        _orientation_agrees(sk, SedsOrientation(gmm), X[::40, :3])


def test_orientation_is_refused_for_a_skill_without_a_position_law(seds_tool):
    _, gmm, _ = seds_tool
    dmp = fit_dmp(point_to_point_3d(random_state=0)).model
    with pytest.raises(ValueError, match="orientation: a SEDS or LPV-DS skill's"):
        export_skill(dmp, orientation=gmm)
    with pytest.raises(ValueError, match="orientation: this skill has no orientation block"):
        ev.skill(
            export_skill(
                fit_seds(point_to_point_3d(random_state=0), n_components=2, max_iter=5).model,
                start=[0.5, 0.0, 0.4],
            )
        ).orientation(np.zeros((1, 3)))


def test_cli_exports_a_seds_skill_with_its_orientation(seds_tool, tmp_path, capsys):
    from compliant.sim.arm import REPORT_START

    seds, gmm, X = seds_tool
    seds.save(tmp_path / "seds.npz")
    gmm.save(tmp_path / "gmm.npz")
    out = tmp_path / "s.json"
    start = ",".join(str(v) for v in REPORT_START)
    argv = ["export", str(tmp_path / "seds.npz"), "-o", str(out), "--start", start]
    assert main([*argv, "--orientation", str(tmp_path / "gmm.npz")]) == 0
    assert "orientation: GMM x → q (K = 4)" in capsys.readouterr().out
    doc = ev.load(out)
    assert doc["orientation"]["means"] == gmm.means_.tolist()
    q, _, _, _ = ev.skill(doc).orientation(X[:2, :3])
    assert q.shape == (2, 4)


def test_seds_export_with_orientation_reproduces_the_commanded_angular_velocity(
    seds_tool, tmp_path
):
    """q_d and ω_d along the DS reference x_d(t) — what simulate --orientation commands each
    tick (the second-order time differences of q̄(x_d(t))) — to 1e-12, on the reference
    simulate integrates at the arm's dt and on one 10⁴ m from the data."""
    from compliant.policies.seds_orientation import SedsOrientation
    from compliant.policies.stiffness_skill import seds_reference
    from compliant.sim.arm import REPORT_START
    from compliant.sim.seds_on_arm import orientation_ticks

    seds, gmm, _ = seds_tool
    tool = SedsOrientation(gmm)
    sk = ev.skill(_round_trip(export_skill(seds, start=REPORT_START, orientation=tool), tmp_path))
    smap = StiffnessMap(*DEFAULT_STIFFNESS)
    X_ref, _ = seds_reference(seds, smap, np.asarray(REPORT_START), DT, quick=True)
    X_ref = X_ref[:300]  # its first 0.3 s, where the tool turns fastest (the evaluator loops)
    for path in (X_ref, X_ref + 1e4):
        lib = orientation_ticks(tool, path, DT, None)
        q_d, omega_d = sk.orientation_reference(path, DT)
        # One rotation path either way: its sign is the first row's, which w ≈ 0 leaves to
        # rounding; along the path the signs are continuous in both.
        sign = 1.0 if q_d[0] @ lib["quat_d"][0] >= 0.0 else -1.0
        assert _close(sign * q_d, lib["quat_d"]) and _close(omega_d, lib["omega_d"])
    # The reference turns the tool: ω_d is not trivially zero.
    assert np.abs(lib["omega_d"]).max() > 0.0
    assert np.linalg.norm(orientation_ticks(tool, X_ref, DT, None)["omega_d"], axis=1).max() > 0.1
    with pytest.raises(ValueError, match="X_ref: expected"):
        sk.orientation_reference(X_ref[:2], DT)
    with pytest.raises(ValueError, match="dt: expected"):
        sk.orientation_reference(X_ref, 0.0)
