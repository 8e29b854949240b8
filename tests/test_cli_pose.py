"""The full pose through the command line (issue 22, §2): ``fit gmm|tpgmm|tphsmm`` with ``quat``
in ``--fields`` fit on R^d × S³, ``fit dmp --fields quat`` a QuaternionDMP, and ``show`` and
``plot`` show the orientation of demonstrations and of full-pose models."""

from __future__ import annotations

import json
import re
import zipfile

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from compliant.cli import main
from compliant.data import Demonstration, DemoSet, Frame, write_csv
from compliant.manifolds import (
    Euclidean,
    Product,
    UnitQuaternion,
    quat_exp,
    quat_log,
    quat_multiply,
)
from compliant.models import DMP, GMM, TPGMM, TPHSMM, QuaternionDMP
from compliant.plots import figure_problems
from compliant.plots.models import model_figure
from compliant.plots.orientation import rotation_vector_band
from compliant.skills import fit_quaternion_dmp, load_model

S3 = UnitQuaternion()
START = Rotation.from_euler("xyz", [0.3, -0.2, 0.1]).as_quat(scalar_first=True)
END_LOCAL = Rotation.from_euler("xyz", [0.0, 0.5, 0.2]).as_quat(scalar_first=True)
N = 40


def angle_deg(p, q) -> np.ndarray:
    """Angles [deg] between the rotations of quaternions p and q (..., 4), by SciPy."""
    rp, rq = (Rotation.from_quat(np.reshape(v, (-1, 4)), scalar_first=True) for v in (p, q))
    return np.degrees((rp * rq.inv()).magnitude())


def pose_transport(n_demos: int = 4, seed: int = 0) -> DemoSet:
    """A hand carried from the origin to an object yawed by −30° … 30°, turning from START to
    the object's END_LOCAL; frames: the start (identity) and the object. Signs flipped at
    random, as recorded streams are."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 2.0, N)
    s = np.clip(t / 1.6, 0.0, 1.0)
    s = 3 * s**2 - 2 * s**3
    demos = []
    for theta in np.radians(np.linspace(-30.0, 30.0, n_demos)):
        goal = np.array([0.5, 0.1, 0.0]) + 0.05 * rng.normal(size=3)
        R = Rotation.from_euler("z", theta)
        x_end = goal + R.apply([0.1, 0.0, 0.05])
        q_end = (R * Rotation.from_quat(END_LOCAL, scalar_first=True)).as_quat(scalar_first=True)
        x = np.outer(s, x_end) + 0.002 * rng.normal(size=(N, 3))
        q = quat_multiply(quat_exp(s[:, None] * S3.log(START, q_end)), START)
        q = quat_multiply(quat_exp(0.003 * rng.normal(size=(N, 3))), q)
        q *= np.where(rng.random(N) < 0.3, -1.0, 1.0)[:, None]
        frames = [Frame.identity(3), Frame(R.as_matrix(), goal)]
        demos.append(Demonstration(t, x, quat=q, frames=frames))
    return DemoSet(demos)


@pytest.fixture(scope="module")
def fitted(tmp_path_factory):
    """The data (CSV) and every full-pose model fitted from it by the command line."""
    d = tmp_path_factory.mktemp("pose")
    demos = pose_transport()
    write_csv(demos, d / "pose.csv")
    demos.save(d / "pose.npz")
    data = str(d / "pose.csv")
    runs = {
        "gmm": ["fit", "gmm", data, "-k", "3", "--fields", "t,x,quat"],
        "plain": ["fit", "gmm", data, "-k", "3", "--fields", "t,x"],
        "tpgmm": ["fit", "tpgmm", data, "-k", "4", "--fields", "t,x,quat"],
        "tphsmm": ["fit", "tphsmm", data, "-k", "4", "--fields", "x,quat"],
        "qdmp": ["fit", "dmp", data, "--fields", "quat", "--demo", "1"],
        "dmp": ["fit", "dmp", data],
    }
    for name, argv in runs.items():
        assert main([*argv, "-o", str(d / f"{name}.npz")]) == 0, name
    return d, demos


def _header(path) -> dict:
    with zipfile.ZipFile(path) as z, z.open("__meta__.npy") as fh:
        return json.loads(str(np.lib.format.read_array(fh)[()]))


# --------------------------------------------------------------------------------- fit
def test_fit_gmm_with_quat_fits_on_the_layouts_manifold_as_the_api_does(fitted):
    d, demos = fitted
    gmm = GMM.load(d / "gmm.npz")
    M = Product(Euclidean(1), Euclidean(3), UnitQuaternion())
    assert gmm.manifold_ == M
    assert _header(d / "gmm.npz")["version"] == 2
    X, lengths = demos.stack(("t", "x", "quat"))
    api = GMM(3, manifold=M, init="kbins", random_state=0).fit(X, lengths)
    np.testing.assert_allclose(gmm.means_, api.means_, rtol=0, atol=1e-12)
    np.testing.assert_allclose(gmm.covariances_, api.covariances_, rtol=0, atol=1e-12)
    # Without quat: the Euclidean fit and file, as before.
    assert _header(d / "plain.npz")["version"] == 1
    assert not GMM.load(d / "plain.npz").manifold_.quaternion_blocks


def test_fit_tpgmm_with_quat_reproduces_the_first_demonstrations_final_orientation(fitted):
    d, demos = fitted
    tp = TPGMM.load(d / "tpgmm.npz")
    assert tp.manifold_ == Product(Euclidean(1), Euclidean(3), UnitQuaternion())
    assert _header(d / "tpgmm.npz")["version"] == 2
    first = demos[0]
    A, b = first.frame_arrays(("t", "x", "quat"))
    mean, _ = tp.product(A[-1], b[-1]).regress([0], [4, 5, 6, 7]).predict(first.t[-1:, None])
    # The demonstrations agree on the object-relative end pose up to 0.2° of noise per sample.
    assert angle_deg(mean[0], first.quat[-1])[0] < 2.0


def test_fit_tphsmm_with_quat_has_its_states_on_the_manifold(fitted):
    d, _ = fitted
    hsmm = TPHSMM.load(d / "tphsmm.npz")
    assert hsmm.manifold_ == Product(Euclidean(3), UnitQuaternion())
    assert _header(d / "tphsmm.npz")["version"] == 2
    np.testing.assert_allclose(np.linalg.norm(hsmm.means_[:, :, 3:], axis=-1), 1.0, atol=1e-12)


def test_fit_dmp_fields_quat_imitates_the_orientation_of_the_chosen_demonstration(fitted):
    d, demos = fitted
    dmp = QuaternionDMP.load(d / "qdmp.npz")
    one = demos[1]
    assert angle_deg(dmp.goal_, one.quat[-1])[0] < 1e-9
    assert angle_deg(dmp.q0_, one.quat[0])[0] < 1e-9
    _, Q, _, _ = dmp.rollout(dmp.q0_, dmp.goal_, dt=float(one.t[1] - one.t[0]))
    n = min(len(Q), one.n_steps)
    rms = np.sqrt(np.mean(angle_deg(Q[:n], one.quat[:n]) ** 2))
    assert rms < 3.0  # the 40-sample demonstration: 20 basis functions follow it closely
    assert dmp.info["demo"] == 1 and dmp.info["fields"] == ["quat"]
    assert 0.0 < dmp.info["rmse_deg"] < 3.0
    # Without --fields the position DMP, as before.
    assert isinstance(load_model(d / "dmp.npz"), DMP)


def test_fit_quaternion_dmp_refuses_demonstrations_without_orientation_naming_demos():
    from compliant.data.synthetic import point_to_point_3d

    with pytest.raises(ValueError, match=r"^demos: the demonstrations have no orientation"):
        fit_quaternion_dmp(point_to_point_3d(random_state=0))
    with pytest.raises(ValueError, match=r"^demo: index 4 is out of range for 4"):
        fit_quaternion_dmp(pose_transport(), demo=4)


def test_fit_quaternion_dmp_names_the_demonstration_a_full_turn_from_its_goal():
    t = np.linspace(0.0, 1.0, 30)
    Q = quat_exp(np.outer(np.radians(359.5) * t, [0.0, 0.0, 1.0]))
    demos = DemoSet([Demonstration(t, np.zeros((30, 3)), quat=Q)])
    with pytest.raises(ValueError, match=r"^demos: demonstration 0's orientation: row 0 is"):
        fit_quaternion_dmp(demos)


# -------------------------------------------------------------------------------- show
def _rows(text: str) -> list[str]:
    return [line for line in text.splitlines() if line.lstrip().startswith("k=")]


def test_show_prints_the_manifold_and_each_components_orientation_as_axis_and_angle(fitted, capsys):
    d, _ = fitted
    assert main(["show", str(d / "gmm.npz")]) == 0
    text = capsys.readouterr().out
    assert "manifold: R1 (t) × R3 (x) × S3 (quat)" in text
    gmm = GMM.load(d / "gmm.npz")
    rows = _rows(text)
    assert len(rows) == 3
    for row, mean, cov in zip(rows, gmm.means_, gmm.covariances_, strict=True):
        found = re.search(r"quat (\S+)° about \[([^\]]+)\], rotational std \[([^\]]+)\]°", row)
        assert found, row
        v = quat_log(mean[4:])
        assert float(found[1]) == pytest.approx(np.degrees(np.linalg.norm(v)), abs=0.05)
        axis = np.array(found[2].split(), dtype=float)
        np.testing.assert_allclose(axis, v / np.linalg.norm(v), atol=0.006)
        stds = np.array(found[3].split(","), dtype=float)
        want = np.degrees(np.sqrt(np.linalg.eigvalsh(cov[4:, 4:])))
        np.testing.assert_allclose(stds, want, rtol=5e-3)  # printed to 3 digits


def test_show_of_a_tpgmm_and_a_tphsmm_prints_orientations_in_each_frame(fitted, capsys):
    d, _ = fitted
    for name, count in (("tpgmm", 2 * 4), ("tphsmm", 2 * 4 + 4)):
        assert main(["show", str(d / f"{name}.npz")]) == 0
        text = capsys.readouterr().out
        assert "S3 (quat)" in text
        assert "orientations relative to the frame's rotation" in text
        rows = _rows(text)
        assert len(rows) == count
        assert sum("° about [" in row for row in rows) == 8, text


def test_show_of_a_quaternion_dmp_says_what_it_imitates_and_how_well(fitted, capsys):
    d, _ = fitted
    assert main(["show", str(d / "qdmp.npz")]) == 0
    text = capsys.readouterr().out
    dmp = QuaternionDMP.load(d / "qdmp.npz")
    assert "QuaternionDMP (koutras)" in text
    assert "(demonstration 1 of 4, 40 samples)" in text
    assert f"reproduction RMS angle: {dmp.info['rmse_deg']:.3g} deg" in text


# -------------------------------------------------------------------------------- plot
def _ylabels(fig) -> list[str]:
    return [ax.get_ylabel() for ax in fig.axes]


@pytest.mark.parametrize(
    ("name", "ylabel"),
    [
        ("gmm", "rotation vector of q̄(t) [deg]"),
        ("tpgmm", "rotation vector of q̄(t) [deg]"),
        ("tphsmm", "rotation vector of the mean [deg]"),
        ("qdmp", "rotation from the start q0 [deg]"),
        ("pose.npz", "rotation vector of q(t) [deg]"),
    ],
)
def test_plot_draws_the_orientation_of_full_pose_files(fitted, name, ylabel):
    import matplotlib.pyplot as plt

    d, _ = fitted
    fig = model_figure(load_model(d / (name if name.endswith(".npz") else f"{name}.npz")))
    try:
        assert ylabel in _ylabels(fig)
        assert figure_problems(fig) == []
    finally:
        plt.close(fig)


def test_plot_writes_the_orientation_figure(fitted, tmp_path):
    d, _ = fitted
    out = tmp_path / "tp.png"
    assert main(["plot", str(d / "tpgmm.npz"), "-o", str(out)]) == 0
    assert out.stat().st_size > 10_000


def test_plot_draws_a_demonstration_csv_as_its_npz(fitted, tmp_path):
    """The user's CSV is drawn as DemoSet.save's file of it: the same orientation panels."""
    d, _ = fitted
    out = tmp_path / "demos.png"
    assert main(["plot", str(d / "pose.csv"), "-o", str(out)]) == 0
    assert out.stat().st_size > 10_000


def test_the_rotation_vector_band_is_the_spread_of_sampled_rotation_vectors():
    # A mean turned by 120° (where J_l⁻¹ and J_r⁻¹ differ by much), an anisotropic Σ.
    rng = np.random.default_rng(0)
    q_mean = quat_exp(np.radians(120.0) * np.array([0.6, 0.0, 0.8]))
    cov = np.diag(np.radians([4.0, 1.0, 2.0]) ** 2)
    delta = rng.multivariate_normal(np.zeros(3), cov, size=40_000)
    samples = quat_multiply(quat_exp(delta), q_mean)  # q = Exp(δ) ⊗ q̄
    spread = np.degrees(quat_log(samples)).std(axis=0)
    r, sd = rotation_vector_band(q_mean[None], cov[None])
    np.testing.assert_allclose(r[0], np.degrees(quat_log(q_mean)), atol=1e-12)
    np.testing.assert_allclose(sd[0], spread, rtol=0.03)


def test_the_rotation_vector_of_a_path_stays_continuous_through_a_half_turn():
    t = np.linspace(0.0, 1.0, 200)
    Q = quat_exp(np.outer(np.radians(270.0) * t, [0.0, 0.0, 1.0]))
    r, _ = rotation_vector_band(Q, np.zeros((200, 3, 3)))
    np.testing.assert_allclose(r[:, 2], 270.0 * t, atol=1e-9)
