"""Figures of saved models and of skills run on the arm (``compliant plot``, ``simulate``).

* :func:`model_figure` draws any file :func:`compliant.skills.load_model` reads: GMM and
  TP-GMM component ellipses (1σ, first two position dimensions; a TP-GMM, and a TP-HSMM's
  states, per frame, in that frame's coordinates), SEDS streamlines with the component
  ellipses and the stiffness eigenvalues along a motion, a DMP's rollout, a demonstration
  set's paths.
* :func:`simulation_figures` draws the result of :func:`compliant.skills.run_seds_on_arm` or
  :func:`compliant.skills.run_tpgmm_on_arm`.
"""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure

from compliant.data import DemoSet
from compliant.gains.stiffness import StiffnessMap
from compliant.models import DMP, GMM, LPVDS, SEDS, STABLE_DS, TPGMM, TPHSMM, QuaternionDMP
from compliant.plots import captioned
from compliant.plots.ellipses import component_ellipses as _ellipses
from compliant.plots.ellipses import gaussian_ellipse as _ellipse
from compliant.results import ExperimentResult
from compliant.skills import DEFAULT_STIFFNESS, info_array, info_paths

#: Time step [s] and longest duration [s] of the SEDS motion drawn by :func:`seds_figure`.
MOTION_DT, MOTION_MAX = 0.01, 30.0


def _object_outline(ax, scene, pose, color: str, style: str = "-") -> None:
    """The transported object as the segment between its two handles, top view."""
    from compliant.sim.transport import handle_points

    ends = [
        handle_points(scene, pose.position[None], np.array([pose.yaw]), side)[0]
        for side in (-1.0, 1.0)
    ]
    ax.plot([ends[0][0], ends[1][0]], [ends[0][1], ends[1][1]], style, color=color, lw=3, alpha=0.6)


def _dim_names(model, n: int) -> list[str]:
    """Names of the model's n dimensions from its info (``dims``), else ``dim 0`` …"""
    dims = (getattr(model, "info", None) or {}).get("dims")
    if isinstance(dims, list) and len(dims) == n and all(isinstance(s, str) for s in dims):
        return dims
    return [f"dim {i}" for i in range(n)]


def plot_dims(names: list[str]) -> tuple[int, int]:
    """The pair of dimensions to draw: x_0, x_1 if the layout has them, else (t, x_0), else
    the first two."""
    if "x_0" in names and "x_1" in names:
        return names.index("x_0"), names.index("x_1")
    if "x_0" in names and "t" in names:
        return names.index("t"), names.index("x_0")
    return 0, 1


def _density_1d(ax, priors, means, covs, name: str):
    sd = np.sqrt(covs[:, 0, 0])
    x = np.linspace((means[:, 0] - 3 * sd).min(), (means[:, 0] + 3 * sd).max(), 400)
    total = np.zeros_like(x)
    for k, (p, m, s) in enumerate(zip(priors, means[:, 0], sd, strict=True)):
        y = p * np.exp(-0.5 * ((x - m) / s) ** 2) / (s * np.sqrt(2 * np.pi))
        total += y
        ax.plot(x, y, color=f"C{k % 10}", lw=1)
    ax.plot(x, total, "k", lw=2)
    ax.set(xlabel=name, ylabel="density")


def gmm_figure(gmm: GMM) -> Figure:
    """Component ellipses (1σ) of a GMM in its first two position dimensions; on R^d × S³
    also its orientation (:func:`compliant.plots.orientation.pose_mixture_figure`)."""
    from compliant.plots import orientation

    if orientation.has_orientation(gmm):
        return orientation.pose_mixture_figure(gmm)
    names = _dim_names(gmm, gmm.n_features_in_)
    fig, ax = plt.subplots(figsize=(6.5, 5.5))
    if gmm.n_features_in_ == 1:
        _density_1d(ax, gmm.priors_, gmm.means_, gmm.covariances_, names[0])
    else:
        i, j = plot_dims(names)
        _ellipses(ax, gmm.means_, gmm.covariances_, i, j, gmm.priors_)
        ax.set(xlabel=names[i], ylabel=names[j])
    ax.set_title(f"GMM, K = {len(gmm.priors_)}: components (1σ), label k (prior)")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def tpgmm_figure(tp: TPGMM) -> Figure:
    """Component ellipses (1σ) of a TP-GMM in each frame's own coordinates; on R^d × S³ also
    its orientation in the first demonstration's frames (:mod:`compliant.plots.orientation`)."""
    from compliant.plots import orientation

    if orientation.has_orientation(tp):
        return orientation.pose_mixture_figure(tp)
    title = f"TP-GMM, K = {len(tp.priors_)}, P = {tp.n_frames_}: components (1σ) per frame"
    return _per_frame_figure(tp, tp.priors_, title)


def tphsmm_figure(hsmm: TPHSMM) -> Figure:
    """State ellipses (1σ) of a TP-HSMM in each frame's own coordinates, labelled with each
    state's share of the samples (its TP-GMM weight); on R^d × S³ also the states' orientations
    in the first demonstration's frames (:mod:`compliant.plots.orientation`)."""
    from compliant.plots import orientation

    if orientation.has_orientation(hsmm):
        return orientation.pose_mixture_figure(hsmm)
    title = (
        f"TP-HSMM, K = {len(hsmm.priors_)}, P = {hsmm.n_frames_}: states (1σ) per frame "
        "(label: share of samples)"
    )
    return _per_frame_figure(hsmm, hsmm.weights_, title)


def _per_frame_figure(model, weights, title: str) -> Figure:
    names = _dim_names(model, model.n_features_in_)
    P = model.n_frames_
    fig, axes = plt.subplots(1, P, figsize=(5.5 * P, 5), squeeze=False)
    for f, ax in enumerate(axes[0]):
        if model.n_features_in_ == 1:
            _density_1d(ax, weights, model.means_[f], model.covariances_[f], names[0])
        else:
            i, j = plot_dims(names)
            _ellipses(ax, model.means_[f], model.covariances_[f], i, j, weights)
            ax.set(xlabel=f"{names[i]} in frame {f}", ylabel=f"{names[j]} in frame {f}")
        ax.set_title(f"frame {f}")
        ax.grid(alpha=0.3)
    fig.suptitle(title)
    fig.tight_layout()
    return fig


def seds_start(seds: SEDS, start=None) -> tuple[np.ndarray, str]:
    """Where the drawn motion starts and why: ``start``, the first demonstration's start in
    the file's info, or the component mean farthest from the target."""
    d = seds.n_features_in_
    if start is not None:
        return np.asarray(start, dtype=float).reshape(d), "given start"
    starts = info_array(seds, "starts", (None, d))
    if starts is not None and len(starts):
        return starts[0], "first demonstration's start"
    mu = seds.means_[:, :d]
    far = int(np.argmax(np.linalg.norm(mu - seds.target_, axis=1)))
    return mu[far], f"mean of component {far} (farthest from the target)"


def seds_figure(seds: SEDS, start=None, stiffness: bool = True) -> Figure:
    """Streamlines of ``ẋ = f(x)`` with the components' Σ_x^k (1σ), the demonstrations
    recorded in the file, and a motion from ``start`` (see :func:`seds_start`); with
    ``stiffness`` a second panel shows the stiffness eigenvalues along that motion
    (``StiffnessMap(50, 300, 1, 4)`` of Eq. 19–20, σ rescaled into [1, 4] along the motion).

    For d = 3 the streamlines are those of (f_0, f_1) on the plane through the demonstrations'
    mean x_2 (the target's without recorded demonstrations); d = 1 draws f(x) against x.
    """
    d = seds.n_features_in_
    name = "LPV-DS" if isinstance(seds, LPVDS) else "SEDS"
    x0, why = seds_start(seds, start)
    n_steps = int(MOTION_MAX / MOTION_DT)
    motion = seds.simulate(x0[None], dt=MOTION_DT, n_steps=n_steps)[0]
    t = MOTION_DT * np.arange(len(motion))
    paths = info_paths(seds, d)
    ncols = 2 if stiffness else 1
    fig, axes = plt.subplots(1, ncols, figsize=(6.5 * ncols, 5.5), squeeze=False)
    ax = axes[0, 0]
    if d == 1:
        pts = np.concatenate([motion[:, 0], seds.means_[:, 0], seds.target_])
        lo, hi = pts.min(), pts.max()
        pad = 0.1 * max(hi - lo, 1e-9)
        x = np.linspace(lo - pad, hi + pad, 400)[:, None]
        ax.plot(x[:, 0], seds.predict(x)[:, 0], "k")
        ax.axhline(0.0, color="0.7", lw=1)
        ax.plot(seds.target_[0], 0.0, "r*", ms=12)
        ax.set(xlabel="x_0 [m]", ylabel="f(x) [m/s]", title=f"{name} velocity field")
    else:
        pts = [motion[:, :2], seds.means_[:, :2], seds.target_[None, :2]]
        pts += [p[:, :2] for p in paths]
        pts = np.concatenate(pts)
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        pad = 0.1 * np.maximum(hi - lo, 1e-9)
        gx, gy = np.meshgrid(
            np.linspace(lo[0] - pad[0], hi[0] + pad[0], 40),
            np.linspace(lo[1] - pad[1], hi[1] + pad[1], 40),
        )
        grid = np.zeros((gx.size, d))
        grid[:, 0], grid[:, 1] = gx.ravel(), gy.ravel()
        plane = ""
        if d > 2:
            rest = np.concatenate(paths)[:, 2:].mean(axis=0) if paths else seds.target_[2:]
            grid[:, 2:] = rest
            plane = ", plane " + ", ".join(f"x_{k + 2} = {v:.3g}" for k, v in enumerate(rest))
        vel = seds.predict(grid)
        ax.streamplot(
            gx,
            gy,
            vel[:, 0].reshape(gx.shape),
            vel[:, 1].reshape(gx.shape),
            color="0.75",
            density=0.9,
        )
        for n, p in enumerate(paths):
            ax.plot(
                p[:, 0], p[:, 1], color="0.35", lw=1, label="demonstrations" if n == 0 else None
            )
        for k, (m, c) in enumerate(
            zip(seds.means_[:, :2], seds.position_covariances_, strict=True)
        ):
            _ellipse(ax, m, c[:2, :2], color="tab:blue", lw=2)
            ax.annotate(str(k), m, fontsize=8, color="tab:blue")
        ax.plot(
            motion[:, 0], motion[:, 1], color="tab:orange", lw=2, label=f"motion from the {why}"
        )
        ax.plot(*seds.target_[:2], "r*", ms=12, label="target x*")
        ax.set(
            xlabel="x_0 [m]",
            ylabel="x_1 [m]",
            title=f"{name}, K = {len(seds.priors_)}: streamlines{plane}, Σ_x^k (1σ)",
            xlim=(gx.min(), gx.max()),
            ylim=(gy.min(), gy.max()),
        )
        ax.legend(fontsize=7, loc="best")
    if stiffness:
        smap = StiffnessMap(*DEFAULT_STIFFNESS)
        s = np.linalg.eigvalsh(smap(seds.position_covariance(motion), rescale=True))
        ax = axes[0, 1]
        for i in range(s.shape[1]):
            ax.plot(t, s[:, i], lw=1.5, label=f"eigenvalue {i + 1}")
        ax.set(
            xlabel="t [s]",
            ylabel="stiffness eigenvalues [N/m]",
            title="Stiffness along the motion (Eq. 16–20, s ∈ [50, 300] N/m, σ → [1, 4])",
            ylim=(0.0, DEFAULT_STIFFNESS[1] * 1.07),
        )
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def dmp_figure(dmp: DMP) -> Figure:
    """The DMP's rollout from its demonstration's start to its goal, per dimension over time,
    with the demonstration recorded in the file; for d ≥ 2 also x_1 against x_0."""
    d = dmp.n_dims
    t, Y, _, _ = dmp.rollout(dmp.y0_, dmp.goal_, dt=0.001)
    info = getattr(dmp, "info", None) or {}
    demo = info_array(dmp, "demo_path", (None, d))
    demo_t = info_array(dmp, "demo_t", (None,))
    if demo is not None and (demo_t is None or len(demo_t) != len(demo)):
        demo = None
    ncols = 2 if d >= 2 else 1
    fig, axes = plt.subplots(1, ncols, figsize=(6.5 * ncols, 5), squeeze=False)
    ax = axes[0, 0]
    for i in range(d):
        ax.plot(t, Y[:, i], color=f"C{i % 10}", lw=2, label=f"x_{i} rollout")
        if demo is not None:
            ax.plot(demo_t, demo[:, i], "o", color=f"C{i % 10}", ms=3, alpha=0.6)
    ax.set(
        xlabel="t [s]",
        ylabel="position [m]",
        title=f"DMP, {dmp.n_basis} basis functions, τ = {dmp.duration_:.3g} s"
        + (f" (dots: demonstration {info.get('demo', '?')})" if demo is not None else ""),
    )
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    if d >= 2:
        ax = axes[0, 1]
        ax.plot(Y[:, 0], Y[:, 1], "k", lw=2, label="rollout")
        if demo is not None:
            ax.plot(demo[:, 0], demo[:, 1], "o", color="C1", ms=3, label="demonstration")
        ax.plot(*dmp.y0_[:2], "go", label="start")
        ax.plot(*dmp.goal_[:2], "r*", ms=12, label="goal")
        ax.set(xlabel="x_0 [m]", ylabel="x_1 [m]", title="path")
        ax.set_aspect("equal", adjustable="datalim")
        ax.legend(fontsize=7)
    fig.tight_layout()
    return fig


def demos_figure(demos: DemoSet) -> Figure:
    """Positions of every demonstration (x_1 against x_0, or x_0 against t) and speeds; with an
    orientation also the tool's axes along the paths, the rotation vectors and the angular
    speeds (:func:`compliant.plots.orientation.demos_orientation_figure`)."""
    if demos.has_quat:
        from compliant.plots.orientation import demos_orientation_figure

        return demos_orientation_figure(demos)
    fig, (left, right) = plt.subplots(1, 2, figsize=(12, 5))
    for n, demo in enumerate(demos):
        if demos.n_dims >= 2:
            left.plot(demo.x[:, 0], demo.x[:, 1], lw=1, color=f"C{n % 10}")
            left.plot(*demo.x[0, :2], "o", color=f"C{n % 10}", ms=4)
        else:
            left.plot(demo.t, demo.x[:, 0], lw=1, color=f"C{n % 10}")
        right.plot(demo.t, np.linalg.norm(demo.dx, axis=1), lw=1, color=f"C{n % 10}")
    if demos.n_dims >= 2:
        left.set(xlabel="x_0 [m]", ylabel="x_1 [m]", title="paths (dots: starts)")
        left.set_aspect("equal", adjustable="datalim")
    else:
        left.set(xlabel="t [s]", ylabel="x_0 [m]", title="positions")
    right.set(xlabel="t [s]", ylabel="|ẋ| [m/s]", title="speeds")
    fig.suptitle(f"{len(demos)} demonstrations, {demos.n_samples} samples")
    fig.tight_layout()
    return fig


def model_figure(model, start=None, stiffness: bool = True) -> Figure:
    """The figure of ``compliant plot`` for any loaded file (see the module docstring).

    Parameters
    ----------
    model : GMM, TPGMM, TPHSMM, SEDS, LPVDS, DMP, QuaternionDMP or DemoSet
    start : array_like, shape (d,), optional
        SEDS and LPVDS only: start of the drawn motion [m].
    stiffness : bool
        SEDS and LPVDS only: add the stiffness eigenvalues along the motion.
    """
    if isinstance(model, STABLE_DS):
        return seds_figure(model, start, stiffness)
    if start is not None:
        raise ValueError(
            f"start: only a SEDS or LPVDS model has a motion to start, got {type(model).__name__}"
        )
    if isinstance(model, TPGMM):
        return tpgmm_figure(model)
    if isinstance(model, TPHSMM):
        return tphsmm_figure(model)
    if isinstance(model, GMM):
        return gmm_figure(model)
    if isinstance(model, DMP):
        return dmp_figure(model)
    if isinstance(model, QuaternionDMP):
        from compliant.plots.orientation import quaternion_dmp_figure

        return quaternion_dmp_figure(model)
    if isinstance(model, DemoSet):
        return demos_figure(model)
    raise ValueError(f"model: no figure for a {type(model).__name__}")


# --------------------------------------------------------------------------- simulations
def _seds_run_figures(data: dict) -> dict[str, Figure]:
    t, X, Xd = data["t"], data["x"], data["x_d"]
    pushed = data.get("x_impulse")
    fig, (top, side) = plt.subplots(1, 2, figsize=(12, 5))
    for n, p in enumerate(data["demo_paths"]):
        top.plot(p[:, 0], p[:, 1], color="0.75", lw=1, label="demonstrations" if n == 0 else None)
    top.plot(Xd[:, 0], Xd[:, 1], "k:", lw=1.5, label="DS reference x_d")
    top.plot(X[:, 0], X[:, 1], color="C0", lw=1.5, label="flange")
    if pushed is not None:
        top.plot(pushed[:, 0], pushed[:, 1], color="C3", lw=1, label="flange, pushed")
    top.plot(*data["start"][:2], "go", label="start")
    top.plot(*data["target"][:2], "r*", ms=12, label="target")
    top.set(xlabel="x [m]", ylabel="y [m]", title="Top view (arm base frame)")
    top.set_aspect("equal", adjustable="datalim")
    top.legend(fontsize=7)
    for i, axis in enumerate("xyz"):
        side.plot(t, Xd[:, i], ":", color=f"C{i}", lw=1.5)
        side.plot(t, X[:, i], color=f"C{i}", lw=1.2, label=axis)
    side.set(xlabel="t [s]", ylabel="position [m]", title="Flange (solid) and reference (dotted)")
    side.legend(fontsize=8)
    side.grid(alpha=0.3)
    fig.tight_layout()
    figs = {
        "path": captioned(
            fig,
            "The flange's path on the arm and the DS reference seen from above, with the "
            "demonstrations (left), and its x, y, z positions over time (right).",
        )
    }

    fig, (top, bottom) = plt.subplots(2, 1, figsize=(8, 6.5), sharex=True)
    top.plot(t, 1e3 * data["tracking_error"], color="C0", label="free run")
    if pushed is not None:
        top.plot(t, 1e3 * np.linalg.norm(pushed - Xd, axis=1), color="C3", lw=1, label="pushed")
    top.set(ylabel="|x − x_d| [mm]", title="Tracking error to the DS reference")
    top.legend(fontsize=8)
    top.grid(alpha=0.3)
    s = data["stiffness_eigenvalues"]
    for i in range(s.shape[1]):
        bottom.plot(t, s[:, i], lw=1.2, label=f"eigenvalue {i + 1}")
    bottom.set(
        xlabel="t [s]",
        ylabel="eigenvalues of K [N/m]",
        title="Stiffness along the free run (Σ̂_x at the measured position)",
    )
    bottom.legend(fontsize=8)
    bottom.grid(alpha=0.3)
    if pushed is not None:
        for ax in (top, bottom):
            ax.axvspan(*data["impulse"], color="0.8", zorder=0)
    fig.tight_layout()
    figs["stiffness"] = captioned(
        fig,
        "Distance of the flange from the DS reference (top) and the eigenvalues of the "
        "stiffness along the free run (bottom)"
        + ("; the push is shaded." if pushed is not None else "."),
    )

    if pushed is not None:
        t0, t1 = data["impulse"]
        sel = (t >= t0 - 0.1) & (t <= t0 + 1.0)
        fig, ax = plt.subplots(figsize=(8, 3.5))
        ax.plot(t[sel], 1e3 * data["deviation"][sel], color="C3")
        ax.axvspan(t0, t1, color="0.8", zorder=0)
        force = np.round(data["impulse_force"], 2).tolist()
        ax.set(
            xlabel="t [s]",
            ylabel="|x_pushed − x_free| [mm]",
            title=f"Push {force} N for {1e3 * (t1 - t0):g} ms at t = {t0:g} s (shaded)",
        )
        ax.grid(alpha=0.3)
        fig.tight_layout()
        figs["impulse"] = captioned(
            fig,
            "Distance between the pushed run and the free run of the same skill around the "
            "push (shaded).",
        )
    return figs


def _transport_run_figures(data: dict) -> dict[str, Figure]:
    log, zeta_bar, scene = data["log"], data["zeta_bar"], data["scene"]
    if log is None:
        return {}
    n = int(log.report.get("steps", len(log.t))) if hasattr(log, "report") else len(log.t)
    n = max(min(n, len(log.t)), 1)
    fig, (top, side) = plt.subplots(1, 2, figsize=(12, 5))
    top.plot(zeta_bar[:, 0], zeta_bar[:, 1], "k:", lw=1.5, label="reference x̄ (GMR)")
    top.plot(log.x[:n, 0], log.x[:n, 1], color="C0", lw=1.5, label="robot hand")
    top.plot(
        log.object_position[:n, 0],
        log.object_position[:n, 1],
        color="C2",
        lw=1,
        label="object centre",
    )
    _object_outline(top, scene, data["start"], "C2")
    _object_outline(top, scene, data["goal"], "C2", "--")
    top.set(xlabel="x [m]", ylabel="y [m]", title="Top view: initial (solid), target (dashed)")
    top.set_aspect("equal", adjustable="datalim")
    top.legend(fontsize=7)
    side.plot(log.t[:n], zeta_bar[:n, 2], "k:", lw=1.5, label="reference")
    side.plot(log.t[:n], log.x[:n, 2], color="C0", label="robot hand")
    side.set(xlabel="t [s]", ylabel="z [m]", title="Height of the robot hand")
    side.legend(fontsize=8)
    fig.tight_layout()
    figs = {
        "paths": captioned(
            fig,
            "The robot's hand, the GMR reference and the object's centre seen from above, "
            "with the object at its initial (solid) and target (dashed) pose (left), and the "
            "hand's height over time (right).",
        )
    }
    fig, ax = plt.subplots(figsize=(8, 3.5))
    for i, axis in enumerate("xyz"):
        ax.plot(log.t[:n], log.f[:n, i], color=f"C{i}", lw=1, label=f"f_{axis} (wrist sensor)")
        ax.plot(log.t[:n], zeta_bar[:n, 6 + i], ":", color=f"C{i}", lw=1.5)
    ax.set(xlabel="t [s]", ylabel="force [N]", title="Sensed force (solid) and expected f̄ (dotted)")
    ax.legend(fontsize=7, ncol=3)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    figs["forces"] = captioned(
        fig,
        "The force the wrist sensor measured along x, y, z (solid) and the force the skill "
        "expected from the demonstrations (dotted).",
    )
    return figs


def simulation_figures(result: ExperimentResult, note: str = "") -> dict[str, Figure]:
    """Figures of a ``simulate`` result, keyed by file stem.

    SEDS runs: ``path`` (top view and positions over time), ``stiffness`` (tracking error and
    the stiffness eigenvalues), ``impulse`` (deviation from the free run, with a push).
    TP-GMM runs: ``paths`` (hand, reference and object) and ``forces``. Full-pose runs:
    ``orientation`` (orientation, its error and K_R along the run; beside the SEDS figures
    for a SEDS skill with a learned orientation). ``note`` (a
    sentence, e.g. which of two skills ran) is added to every caption.
    """
    if "orientation_error" in result.data:  # a full-pose skill (compliant.sim.pose_skill)
        from compliant.plots.orientation import pose_run_figures

        figures = pose_run_figures(result.data)
        if "x_d" in result.data:  # a SEDS skill with a learned orientation: both
            figures = {**_seds_run_figures(result.data), **figures}
    elif "log" in result.data:
        figures = _transport_run_figures(result.data)
    else:
        figures = _seds_run_figures(result.data)
    if note:
        for fig in figures.values():
            captioned(fig, f"{fig.compliant_caption} {note}")
    return figures
