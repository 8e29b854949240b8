"""Figures of models with an orientation (``compliant plot`` of a file fitted with ``quat``).

* :func:`pose_mixture_figure`: a GMM, TP-GMM or TP-HSMM on R^d × S³. Besides the components'
  ellipses (1σ, in two Euclidean columns — for a TP-GMM and a TP-HSMM per frame, in that
  frame's coordinates), the orientation: with a time column, the GMR path x̄(t), q̄(t) seen from
  above with the tool's axes (the columns of the rotation of q̄) drawn as short red, green and
  blue segments along it, and the rotation vector of q̄(t) [deg] against time with its ±2σ band;
  without time, the same at the component means. A TP-GMM or TP-HSMM is drawn in the frames of
  the first demonstration recorded in the file (its product, Eq. 1, on the manifold).
* :func:`quaternion_dmp_figure`: a QuaternionDMP's rollout and the demonstration it imitates.

The band of a rotation vector: GMR returns the orientation's covariance Σ in the tangent space
at q̄ (q = Exp(δ) ⊗ q̄, δ ~ N(0, Σ), base-frame rotation vectors). The rotation vector r of q̄
moves by δr = J_l(r)⁻¹ δ to first order (Exp(r + δr) = Exp(J_l(r) δr) ⊗ Exp(r); J_l(r) =
J_r(−r), :func:`compliant.manifolds.right_jacobian`), so the band of r is ±2 √diag(J_l⁻¹ Σ J_l⁻ᵀ)
(:func:`rotation_vector_band`; a test checks it against samples).
"""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure

from compliant.manifolds import (
    continuous_signs,
    quat_conjugate,
    quat_log,
    quat_log_continuous,
    quat_multiply,
    quat_to_matrix,
    right_jacobian_inverse,
)
from compliant.plots import captioned
from compliant.plots.ellipses import component_ellipses

#: The tool's x, y, z axes and the rotation vector's components about the base's x, y, z.
AXIS_COLOURS = ("tab:red", "tab:green", "tab:blue")
#: Poses at which the tool's axes are drawn along a regressed path.
N_POSES = 12
#: Poses at which the tool's axes are drawn along each demonstration.
N_DEMO_POSES = 6
#: Queries of the GMR path along time.
N_QUERIES = 200
#: Units of the layout's fields, for axis labels.
_UNITS = {"t": "s", "x": "m", "dx": "m/s", "f": "N", "torque": "N m", "omega": "rad/s"}


def has_orientation(model) -> bool:
    """Whether ``model`` is a fitted mixture on a manifold with a unit-quaternion factor."""
    manifold = getattr(model, "manifold_", None)
    return manifold is not None and bool(getattr(manifold, "quaternion_blocks", ()))


def rotation_vector_band(Q: np.ndarray, cov: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The rotation vectors [deg] (N, 3) of a sign-continuous path of unit quaternions Q (N, 4)
    and their standard deviations [deg] (N, 3) for tangent covariances ``cov`` (N, 3, 3) [rad²]
    at Q (module notes: δr = J_l(r)⁻¹ δ). The path's signs are made continuous first, and the
    rotation vector is taken with its sign (:func:`~compliant.manifolds.quat_log_continuous`),
    so it stays continuous through a rotation by π."""
    Q = continuous_signs(np.asarray(Q, dtype=float))[0]
    r = quat_log_continuous(Q)
    J = right_jacobian_inverse(-r)  # J_l(r)⁻¹ = J_r(−r)⁻¹
    var = np.einsum("nij,njk,nik->ni", J, np.asarray(cov, dtype=float), J)
    return np.degrees(r), np.degrees(np.sqrt(np.maximum(var, 0.0)))


# ------------------------------------------------------------------------- the layout
def column_names(model) -> list[str]:
    """The model's ambient column names: its info's ``dims`` when they fit, else ``dim i`` for
    a Euclidean column and ``quat_w`` … ``quat_z`` for a quaternion's."""
    M = model.manifold_
    dims = (getattr(model, "info", None) or {}).get("dims")
    if isinstance(dims, list) and len(dims) == M.dim and all(isinstance(s, str) for s in dims):
        return dims
    names = [f"dim {i}" for i in range(M.dim)]
    for a, _ in M.quaternion_blocks:
        names[a] = ["quat_w", "quat_x", "quat_y", "quat_z"]
    return names


def _label(name: str, where: str = "") -> str:
    """``x_0 in frame 1 [m]``: a column's name (and where) with the unit of its field."""
    field = name.rsplit("_", 1)[0] if name != "t" else "t"
    return f"{name}{where} [{_UNITS.get(field, 'data units')}]"


def _euclidean_pair(M, names: list[str]) -> tuple[int, int] | None:
    """Two Euclidean ambient columns to draw the ellipses in: x_0, x_1 if there, else t, x_0,
    else the first two; None with fewer than two."""
    euclid = [i for i, t in enumerate(M.tangent_index()) if t >= 0]
    for pair in (("x_0", "x_1"), ("t", "x_0")):
        if all(p in names and names.index(p) in euclid for p in pair):
            return names.index(pair[0]), names.index(pair[1])
    return (euclid[0], euclid[1]) if len(euclid) >= 2 else None


def _xy(names: list[str]) -> list[int]:
    """The ambient columns of the positions x_0, x_1 (the top view), or [] without them."""
    return [names.index("x_0"), names.index("x_1")] if {"x_0", "x_1"} <= set(names) else []


def _quaternion_columns(M) -> tuple[list[int], slice]:
    """The first quaternion block's ambient columns and tangent slice."""
    a, t = M.quaternion_blocks[0]
    return list(range(a.start, a.stop)), t


# ---------------------------------------------------------------------------- panels
def _ellipse_panel(
    ax, M, names, means, covs, weights, frame: int | None, what: str = "component"
) -> None:
    """The components' 1σ ellipses in two Euclidean columns (their tangent coordinates)."""
    pair = _euclidean_pair(M, names)
    where = "" if frame is None else f" in frame {frame}"
    if pair is None:
        ax.set_axis_off()
        ax.set_title(f"no two Euclidean columns to draw the {what}s in{where}")
        return
    i, j = pair
    ti, tj = M.tangent_index()[[i, j]]
    sub = covs[:, [ti, tj]][:, :, [ti, tj]]
    component_ellipses(ax, means[:, [i, j]], sub, 0, 1, weights)
    ax.set(xlabel=_label(names[i], where), ylabel=_label(names[j], where))
    ax.set_title(f"{what}s (1σ)" + ("" if frame is None else f", frame {frame}"))
    ax.grid(alpha=0.3)


def _tool_axes(ax, P: np.ndarray, Q: np.ndarray, length: float, labelled: bool = True) -> None:
    """Short segments from the points P (n, 2) along the tool's x, y, z axes (the columns of
    the rotation of Q (n, 4)), projected on the drawn plane (in the legend if ``labelled``)."""
    R = quat_to_matrix(Q)
    for i, colour in enumerate(AXIS_COLOURS):
        for n, (p, axis) in enumerate(zip(P, R[:, :2, i], strict=True)):
            end = p + length * axis
            label = f"tool {'xyz'[i]} axis (projected)" if n == 0 and labelled else None
            ax.plot([p[0], end[0]], [p[1], end[1]], color=colour, lw=2, label=label)


def _arrow_length(P: np.ndarray) -> float:
    """A tenth of the points' extent on the plane (1 mm at least) [m]."""
    return 0.1 * max(float(np.ptp(P, axis=0).max()) if len(P) > 1 else 0.0, 0.01)


def _time_range(gmm, it: int, ti: int) -> np.ndarray:
    """Queries over the components' time spans: μ_t ± √3 σ_t (a time bin of uniform samples
    has σ = width/√12, so this spans the bin)."""
    sd = np.sqrt(gmm.covariances_[:, ti, ti])
    mu = gmm.means_[:, it]
    return np.linspace((mu - np.sqrt(3) * sd).min(), (mu + np.sqrt(3) * sd).max(), N_QUERIES)


def _path_panels(ax_top, ax_rot, gmm, names: list[str]) -> str:
    """The GMR path on time: top view with the tool's axes, rotation vector with its band.
    Returns the caption's sentence."""
    M = gmm.manifold_
    it = names.index("t")
    ti = int(M.tangent_index()[it])
    qcols, _ = _quaternion_columns(M)
    xy = _xy(names)
    t = _time_range(gmm, it, ti)
    mean, cov = gmm.regress([it], xy + qcols).predict(t[:, None])
    Q = mean[:, len(xy) :]
    r, sd = rotation_vector_band(Q, cov[:, len(xy) :, len(xy) :])
    for i, colour in enumerate(AXIS_COLOURS):
        ax_rot.fill_between(
            t, r[:, i] - 2 * sd[:, i], r[:, i] + 2 * sd[:, i], color=colour, alpha=0.15, lw=0
        )
        ax_rot.plot(t, r[:, i], color=colour, lw=2, label=f"r_{'xyz'[i]} ± 2σ")
    ax_rot.set(
        xlabel="t [s]",
        ylabel="rotation vector of q̄(t) [deg]",
        title="GMR orientation q̄(t): axis × angle, base frame",
    )
    ax_rot.legend(fontsize=8)
    ax_rot.grid(alpha=0.3)
    if not xy:
        return "the rotation vector of the GMR orientation q̄(t) with its ±2σ band."
    P = mean[:, :2]
    ax_top.plot(P[:, 0], P[:, 1], color="0.3", lw=1.5, label="GMR path x̄(t)")
    ax_top.plot(*P[0], "ko", ms=5, label="start")
    ax_top.plot(*P[-1], "k*", ms=10, label="end")
    at = np.linspace(0, len(t) - 1, N_POSES).round().astype(int)
    _tool_axes(ax_top, P[at], Q[at], _arrow_length(P))
    ax_top.set(
        xlabel=_label(names[xy[0]]),
        ylabel=_label(names[xy[1]]),
        title=f"top view: the tool's axes at {N_POSES} times along the path",
    )
    ax_top.set_aspect("equal", adjustable="datalim")
    ax_top.legend(fontsize=7, loc="best")
    ax_top.grid(alpha=0.3)
    return (
        "the GMR path from time seen from above with the tool's x, y, z axes (red, green, "
        "blue) at equal steps in time, and the rotation vector of its orientation q̄(t) with "
        "its ±2σ band."
    )


def _means_panels(ax_top, ax_rot, gmm, names: list[str], what: str) -> str:
    """Without time: the component means' tool axes from above and their rotation vectors with
    ±2σ error bars. Returns the caption's sentence."""
    M = gmm.manifold_
    qcols, qt = _quaternion_columns(M)
    Q = M.canonical(gmm.means_)[:, qcols]
    cov = gmm.covariances_[:, qt, qt]
    k = np.arange(len(Q))
    # Each mean on its own (not a path): the shorter way, angles in [0, 180]°.
    r = quat_log(Q)
    J = right_jacobian_inverse(-r)
    sd = np.degrees(np.sqrt(np.maximum(np.einsum("nij,njk,nik->ni", J, cov, J), 0.0)))
    for i, colour in enumerate(AXIS_COLOURS):
        ax_rot.errorbar(
            k + (i - 1) * 0.12,
            np.degrees(r[:, i]),
            2 * sd[:, i],
            fmt="o",
            color=colour,
            capsize=3,
            label=f"r_{'xyz'[i]} ± 2σ",
        )
    ax_rot.set(
        xlabel=f"{what} k [index]",
        ylabel="rotation vector of the mean [deg]",
        title=f"orientation of each {what}'s mean: axis × angle, base frame",
        xticks=k,
    )
    ax_rot.legend(fontsize=8)
    ax_rot.grid(alpha=0.3)
    xy = _xy(names)
    if not xy:
        return f"the rotation vector of each {what}'s mean orientation with ±2σ error bars."
    P = gmm.means_[:, xy]
    ax_top.plot(P[:, 0], P[:, 1], color="0.6", lw=1, ls="--", label=f"{what} means in order")
    for n, p in enumerate(P):
        ax_top.annotate(str(n), p, fontsize=8, xytext=(4, 4), textcoords="offset points")
    _tool_axes(ax_top, P, Q, _arrow_length(P))
    ax_top.set(
        xlabel=_label(names[xy[0]]),
        ylabel=_label(names[xy[1]]),
        title=f"top view: the tool's axes at each {what}'s mean",
    )
    ax_top.set_aspect("equal", adjustable="datalim")
    ax_top.legend(fontsize=7, loc="best")
    ax_top.grid(alpha=0.3)
    return (
        f"each {what}'s mean seen from above with the tool's x, y, z axes (red, green, blue), "
        f"and the rotation vector of its orientation with ±2σ error bars."
    )


def _orientation_panels(axes, gmm, names: list[str], what: str) -> str:
    """Draw the orientation into ``axes``: [top view, rotation vector] with positions x_0, x_1
    in the layout, else [rotation vector]. Returns the caption's sentence."""
    ax_top, ax_rot = (None, axes[0]) if len(axes) == 1 else axes
    if "t" in names and gmm.manifold_.tangent_index()[names.index("t")] >= 0:
        return _path_panels(ax_top, ax_rot, gmm, names)
    return _means_panels(ax_top, ax_rot, gmm, names, what)


# --------------------------------------------------------------------------- figures
def pose_mixture_figure(model) -> Figure:
    """The figure of a GMM, TP-GMM or TP-HSMM on R^d × S³ (module notes)."""
    from compliant.models import TPHSMM

    names = column_names(model)
    M = model.manifold_
    k = len(model.priors_)
    n_orientation = 2 if _xy(names) else 1
    if not hasattr(model, "n_frames_"):  # a GMM
        ellipses = _euclidean_pair(M, names) is not None
        n = n_orientation + ellipses
        fig, axes = plt.subplots(1, n, figsize=(6 * n, 5.5), layout="constrained", squeeze=False)
        axes = list(axes[0])
        if ellipses:
            _ellipse_panel(axes[0], M, names, model.means_, model.covariances_, model.priors_, None)
        sentence = _orientation_panels(axes[ellipses:], model, names, "component")
        fig.suptitle(f"GMM on {_spec(M)}, K = {k}" + (": label k (prior)" if ellipses else ""))
        first = "The GMM's components (1σ, left) and " if ellipses else "The GMM: "
        return captioned(fig, first + sentence)
    hsmm = isinstance(model, TPHSMM)
    weights = model.weights_ if hsmm else model.priors_
    what = "state" if hsmm else "component"
    P = model.n_frames_
    fig = plt.figure(figsize=(max(6.0 * P, 13.0), 11.0), layout="constrained")
    top, bottom = fig.subfigures(2, 1)
    for j, ax in enumerate(np.atleast_1d(top.subplots(1, P))):
        _ellipse_panel(ax, M, names, model.means_[j], model.covariances_[j], weights, j, what)
    product = first_demo_product(model)
    axes = list(bottom.subplots(1, n_orientation, squeeze=False)[0])
    kind = "TP-HSMM" if hsmm else "TP-GMM"
    top.suptitle(f"{kind} on {_spec(M)}, K = {k}, P = {P}: {what}s per frame (label: weight)")
    if product is None:
        for ax in axes:
            ax.set_axis_off()
        bottom.suptitle("the file records no frames of a demonstration: no product to draw")
        return captioned(fig, f"The {kind}'s {what}s (1σ) in each frame's coordinates.")
    sentence = _orientation_panels(axes, product, names, what)
    bottom.suptitle("in the first demonstration's frames (the product of Eq. 1 on the manifold)")
    return captioned(
        fig,
        f"The {kind}'s {what}s (1σ) in each frame's coordinates (top); in the first "
        f"demonstration's frames (bottom), {sentence}",
    )


def _spec(M) -> str:
    return " × ".join(m.token for m in M.manifolds)


def first_demo_product(model):
    """The model's mixture (a GMM on its manifold) in the frames of the first demonstration
    recorded in its info (``first_demo_frames``), or None without them.

    Raises
    ------
    ValueError
        ``MODEL``: the entry or the layout (``fields``) is malformed, or the frames do not fit
        the model.
    """
    from compliant.data import Frame

    info = getattr(model, "info", None) or {}
    frames, fields = info.get("first_demo_frames"), info.get("fields")
    if frames is None or fields is None:
        return None
    try:
        if not isinstance(frames, list) or len(frames) != model.n_frames_:
            raise ValueError(f"expected {model.n_frames_} frames")
        expanded = [
            Frame(
                np.asarray(f["rotation"], dtype=float), np.asarray(f["position"], dtype=float)
            ).expand(fields)
            for f in frames
        ]
        A = np.stack([f.A for f in expanded])
        b = np.stack([f.b for f in expanded])
        return model.product(A, b)
    except (ValueError, TypeError, KeyError) as exc:
        raise ValueError(
            f"MODEL: the file's info entry 'first_demo_frames' does not fit the model ({exc})"
        ) from exc


def quaternion_dmp_figure(dmp) -> Figure:
    """A QuaternionDMP's rollout from its demonstration's start to its goal: the rotation from
    the start (rotation vector of q(t) ⊗ q0*, base frame) [deg] and the angle still to go to the
    goal [deg] against time, with the demonstration recorded in the file (dots)."""
    from compliant.manifolds import check_unit_quaternions
    from compliant.models.info import info_array

    t, Q, _, _ = dmp.rollout(dmp.q0_, dmp.goal_, dt=0.001)
    demo_t = info_array(dmp, "demo_t", (None,))
    demo = info_array(dmp, "demo_quat", (None, 4))
    if demo is not None:
        try:
            demo = continuous_signs(check_unit_quaternions("demo_quat", demo))[0]
        except ValueError as exc:
            raise ValueError(
                f"MODEL: the file's info entry 'demo_quat' is malformed ({exc})"
            ) from exc
        if demo_t is None or len(demo_t) != len(demo):
            demo = None
    fig, (left, right) = plt.subplots(1, 2, figsize=(13, 5), layout="constrained")

    def from_start(Qs):
        return np.degrees(
            quat_log_continuous(continuous_signs(quat_multiply(Qs, quat_conjugate(dmp.q0_)))[0])
        )

    def to_goal(Qs):
        return np.degrees(
            np.linalg.norm(quat_log(quat_multiply(dmp.goal_, quat_conjugate(Qs))), axis=1)
        )

    r = from_start(Q)
    for i, colour in enumerate(AXIS_COLOURS):
        left.plot(t, r[:, i], color=colour, lw=2, label=f"rollout, about base {'xyz'[i]}")
    right.plot(t, to_goal(Q), color="k", lw=2, label="rollout")
    if demo is not None:
        rd = from_start(demo)
        for i, colour in enumerate(AXIS_COLOURS):
            left.plot(demo_t, rd[:, i], "o", color=colour, ms=3, alpha=0.6)
        right.plot(demo_t, to_goal(demo), "o", color="0.4", ms=3, label="demonstration")
    info = getattr(dmp, "info", None) or {}
    dots = f" (dots: demonstration {info.get('demo', '?')})" if demo is not None else ""
    left.set(
        xlabel="t [s]",
        ylabel="rotation from the start q0 [deg]",
        title=f"QuaternionDMP ({dmp.formulation}), {dmp.n_basis} basis functions per axis, "
        f"τ = {dmp.duration_:.3g} s{dots}",
    )
    right.set(xlabel="t [s]", ylabel="angle to the goal [deg]", title="rotation still to go")
    for ax in (left, right):
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
    return captioned(
        fig,
        "The orientation DMP's rollout from its demonstration's start to its goal: the rotation "
        "from the start as a rotation vector in the base frame (left) and the angle still to "
        "go to the goal (right), with the demonstration it imitates as dots.",
    )


def demos_orientation_figure(demos) -> Figure:
    """Demonstrations with an orientation (``compliant plot DEMOS.npz``): the paths seen from
    above with the tool's x, y, z axes at equal steps in time (3-D positions; else x_0 against
    t), the speeds, the rotation vector of each demonstration's q(t) [deg] in the base frame
    (its signs continuous, :func:`~compliant.manifolds.quat_log_continuous`) and the angular
    speeds |ω| [rad/s]."""
    fig, axes = plt.subplots(2, 2, figsize=(13, 10), layout="constrained")
    (paths, speeds), (turns, spins) = axes
    three_d = demos.n_dims == 3
    for n, demo in enumerate(demos):
        colour = f"C{n % 10}"
        label = f"demonstration {n}" if n < 10 else None
        if three_d:  # grey paths: red, green and blue are the tool's axes here
            P = demo.x[:, :2]
            paths.plot(P[:, 0], P[:, 1], lw=1, color="0.4", label="paths" if n == 0 else None)
            paths.plot(*P[0], "ko", ms=4)
            at = np.linspace(0, demo.n_steps - 1, N_DEMO_POSES).round().astype(int)
            _tool_axes(paths, P[at], demo.quat[at], _arrow_length(P), labelled=n == 0)
        else:
            paths.plot(demo.t, demo.x[:, 0], lw=1, color=colour, label=label)
        speeds.plot(demo.t, np.linalg.norm(demo.dx, axis=1), lw=1, color=colour, label=label)
        r = np.degrees(quat_log_continuous(continuous_signs(demo.quat)[0]))
        for i, axis_colour in enumerate(AXIS_COLOURS):
            first = n == 0
            turns.plot(
                demo.t,
                r[:, i],
                lw=1,
                color=axis_colour,
                label=f"r_{'xyz'[i]} (about base {'xyz'[i]})" if first else None,
            )
        spins.plot(demo.t, np.linalg.norm(demo.omega, axis=1), lw=1, color=colour, label=label)
    if three_d:
        paths.set(xlabel="x_0 [m]", ylabel="x_1 [m]")
        paths.set_title(f"paths from above (dots: starts), the tool's axes at {N_DEMO_POSES} times")
        paths.set_aspect("equal", adjustable="datalim")
    else:
        paths.set(xlabel="t [s]", ylabel="x_0 [m]", title="positions")
    speeds.set(xlabel="t [s]", ylabel="|ẋ| [m/s]", title="speeds")
    turns.set(
        xlabel="t [s]",
        ylabel="rotation vector of q(t) [deg]",
        title="orientation: axis × angle, base frame (one line per demonstration)",
    )
    spins.set(xlabel="t [s]", ylabel="|ω| [rad/s]", title="angular speeds")
    for ax in axes.ravel():
        ax.legend(fontsize=7, loc="best")
        ax.grid(alpha=0.3)
    fig.suptitle(f"{len(demos)} demonstrations, {demos.n_samples} samples, with orientation")
    tools = (
        "with the tool's x, y, z axes (red, green, blue) at equal steps in time, "
        if three_d
        else ""
    )
    return captioned(
        fig,
        f"The demonstrations' paths {tools}their speeds, the rotation vector of each "
        "demonstration's orientation q(t) in the base frame and the angular speeds.",
    )


def pose_run_figures(data: dict) -> dict[str, Figure]:
    """Figures of a full-pose ``simulate`` run (:mod:`compliant.sim.pose_skill`): ``orientation``
    — the flange's rotation vector against the reference's (top), the orientation error with
    the claim's bound (middle; a pushed SEDS run's beside it, ``orientation_error_impulse``)
    and the eigenvalues of the K_R applied (bottom)."""
    t = data["t"]
    fig, (top, mid, bottom) = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    r, r_d = np.degrees(data["rotation_vector"]), np.degrees(data["rotation_vector_d"])
    for i, colour in enumerate(AXIS_COLOURS):
        top.plot(t, r_d[:, i], ":", color=colour, lw=1.8, label=f"reference r_{'xyz'[i]}")
        top.plot(t, r[:, i], color=colour, lw=1, label=f"flange r_{'xyz'[i]}")
    top.set(
        ylabel="rotation vector [deg]",
        title="Flange orientation about the reference's first, base-frame axes",
    )
    top.legend(fontsize=7, ncol=3)
    mid.plot(t, np.degrees(data["orientation_error"]), color="C3", lw=1.2, label="error")
    pushed = data.get("orientation_error_impulse")  # a SEDS run's pushed twin, if any
    if pushed is not None:
        mid.plot(t, np.degrees(pushed), color="C1", lw=1, label="error, pushed")
        mid.axvspan(*data["impulse"], color="C1", alpha=0.3, label="push")
    mid.axhline(np.degrees(data["orientation_bound"]), color="k", ls="--", lw=1, label="bound")
    mid.set(ylabel="orientation error [deg]", title="Angle between flange and reference")
    mid.legend(fontsize=8)
    s = data["rotational_stiffness_eigenvalues"]
    for i in range(s.shape[1]):
        bottom.plot(t, s[:, i], lw=1.2, label=f"eigenvalue {i + 1}")
    bottom.set(
        xlabel="t [s]", ylabel="eigenvalues of K_R [N m/rad]", title="Rotational stiffness applied"
    )
    bottom.legend(fontsize=8)
    for ax in (top, mid, bottom):
        ax.grid(alpha=0.3)
    fig.tight_layout()
    caption = (
        "The flange's orientation as the rotation vector from the reference's first "
        "orientation (base-frame axes) against the reference's (dotted, top), "
        "the angle between them with the claim's bound (dashed, middle"
        + ("; the pushed run's in orange, the push shaded" if pushed is not None else "")
        + "), and the eigenvalues of the rotational stiffness K_R the law applied along the run "
        "(bottom)."
    )
    return {"orientation": captioned(fig, caption)}
