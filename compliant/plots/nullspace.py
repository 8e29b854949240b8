"""Figures of the null-space impedance experiment (report Fig. 8–9 analogues).

Snapshots of the arm are rendered offscreen by MuJoCo when an OpenGL context can be created
(set ``MUJOCO_GL=egl`` or ``osmesa`` before starting Python on a headless machine), otherwise
drawn as 3-D lines (the link chain shoulder–elbow–wrist–flange and the post).
"""

from __future__ import annotations

import warnings

import matplotlib.pyplot as plt
import mujoco
import numpy as np

from compliant.results import ExperimentResult
from compliant.sim.arm import MujocoArm
from compliant.sim.nullspace_scene import POST_NAME, POST_RADIUS, POST_TOP, POST_XY

_COLORS = {"constant": "C3", "learned": "C0", "unobstructed": "0.5"}
_LABELS = {
    "constant": "constant stiffness",
    "learned": "learned (PoWER)",
    "unobstructed": "no post",
}
_CHAIN = ("shoulder", "elbow", "wrist", "flange")


def _label(result: ExperimentResult, policy: str, text: str | None = None) -> str:
    """The run's legend label (``text``, default its name), marked when the run failed."""
    failed = result.metrics.get(policy, {}).get("diverged", False)
    return (text or _LABELS[policy]) + (" (FAILED)" if failed else "")


def _intervals(t: np.ndarray, mask: np.ndarray) -> list[tuple[float, float]]:
    """Contiguous spans of ``t`` where ``mask`` holds."""
    spans, start = [], None
    for ti, m in zip(t, mask, strict=True):
        if m and start is None:
            start = ti
        elif not m and start is not None:
            spans.append((start, ti))
            start = None
    if start is not None:
        spans.append((start, t[-1]))
    return spans


def _shade_unsafe(ax, result: ExperimentResult, policy: str = "learned", label: bool = True):
    tr = result.data[policy].traces
    d_s = result.metrics["reward"]["d_s_m"]
    for n, (a, b) in enumerate(_intervals(tr["t_r"], tr["distance"] < d_s)):
        ax.axvspan(
            a,
            b,
            color="C1",
            alpha=0.12,
            lw=0,
            label=f"d < d_s ({policy})" if n == 0 and label else None,
        )


def snapshot_times(result: ExperimentResult) -> dict[str, float]:
    """Start, first contact (constant stiffness), far end of the stroke and end [s]."""
    cfg = result.data["settings"]
    tr = result.data["constant"].traces
    touching = np.flatnonzero(tr["contact_force"] > 0)
    contact = float(tr["t"][touching[0]]) if touching.size else cfg.out_s
    return {
        "start": 0.0,
        "collision": contact,
        "far end": cfg.out_s + 0.5 * cfg.dwell_s,
        "end": cfg.horizon,
    }


def _configuration(result: ExperimentResult, policy: str, t: float) -> np.ndarray:
    tr = result.data[policy].traces
    j = int(np.argmin(np.abs(tr["t_r"] - t)))
    return tr["q"][j]


def _render_snapshots(result, times, arm) -> np.ndarray | None:
    """Rendered images (2, len(times), H, W, 3) or None without an OpenGL context."""
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    # From the far side of the stroke: the post is seen under the elbow.
    cam.lookat[:] = [-0.35, -0.15, 0.3]
    cam.distance = 1.3
    cam.azimuth = 125.0
    cam.elevation = -18.0
    lo, hi = arm.joint_limits.T
    images = []
    with warnings.catch_warnings():
        # glfw (MuJoCo's default GL) warns before it fails on a headless machine.
        warnings.simplefilter("ignore")
        try:
            for policy in ("constant", "learned"):
                row = []
                for t in times.values():
                    arm.reset(np.clip(_configuration(result, policy, t), lo, hi))
                    row.append(arm.render(480, 360, camera=cam).copy())
                images.append(row)
        except Exception:  # no usable OpenGL, whatever the backend's error: draw lines instead
            return None
    return np.array(images)


def _draw_post(ax):
    theta = np.linspace(0.0, 2.0 * np.pi, 25)
    z = np.linspace(0.0, POST_TOP - POST_RADIUS, 2)
    th, zz = np.meshgrid(theta, z)
    ax.plot_surface(
        POST_XY[0] + POST_RADIUS * np.cos(th),
        POST_XY[1] + POST_RADIUS * np.sin(th),
        zz,
        color="0.5",
        alpha=0.35,
        linewidth=0,
    )
    ax.scatter(*POST_XY, POST_TOP, color="0.3", s=20)


def figure_snapshots(result: ExperimentResult, render: bool = True):
    """Fig. 8 analogue: the arm at the start, the first contact, the far end and the end.

    Top row: constant stiffness; bottom row: the learned behaviour.
    """
    times = snapshot_times(result)
    arm = MujocoArm.lwr4(obstacles=[result.data["scene"].obstacle])
    images = _render_snapshots(result, times, arm) if render else None
    n = len(times)
    if images is not None:
        fig, axes = plt.subplots(2, n, figsize=(3.2 * n, 5.4))
        for r, policy in enumerate(("constant", "learned")):
            for c, (name, t) in enumerate(times.items()):
                ax = axes[r, c]
                ax.imshow(images[r, c])
                ax.set_xticks([])
                ax.set_yticks([])
                ax.set_title(f"{name}, t = {t:.2f} s", fontsize=9)
            axes[r, 0].set_ylabel(_label(result, policy))
    else:
        fig = plt.figure(figsize=(3.4 * n, 6.4))
        for r, policy in enumerate(("constant", "learned")):
            for c, (name, t) in enumerate(times.items()):
                ax = fig.add_subplot(2, n, r * n + c + 1, projection="3d")
                q = _configuration(result, policy, t)
                arm.reset(np.clip(q, *arm.joint_limits.T))
                pts = np.array(
                    [[0.0, 0.0, 0.0]] + [arm.forward_kinematics(arm.q, f)[0] for f in _CHAIN]
                )
                ax.plot(*pts.T, "-o", color=_COLORS[policy], lw=3, ms=4)
                _draw_post(ax)
                ax.set(xlim=(-0.8, 0.1), ylim=(-0.6, 0.3), zlim=(0.0, 0.7))
                ax.view_init(elev=18, azim=125 - 180)
                ax.set_title(f"{_label(result, policy)}: {name}, t = {t:.2f} s", fontsize=8)
                ax.tick_params(labelsize=6)
    fig.suptitle(
        f"Elbow against the post ({POST_NAME}): constant stiffness (top), learned (bottom)"
    )
    fig.tight_layout()
    return fig


def figure_task_error(result: ExperimentResult):
    """Fig. 9a analogue: norm of the end-effector position error over time."""
    fig, ax = plt.subplots(figsize=(8, 3.6))
    _shade_unsafe(ax, result)
    for policy in ("constant", "learned", "unobstructed"):
        tr = result.data[policy].traces
        ls = ":" if policy == "unobstructed" else "-"
        ax.plot(
            tr["t"],
            1000.0 * tr["ee_error"],
            ls,
            color=_COLORS[policy],
            lw=1.2,
            label=_label(result, policy),
        )
    ax.set(xlabel="t [s]", ylabel="‖x − x_d‖ [mm]", title="End-effector position error")
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def figure_stiffness(result: ExperimentResult):
    """Fig. 9b analogue: constant and learned null-space stiffness over time."""
    fig, ax = plt.subplots(figsize=(8, 3.6))
    _shade_unsafe(ax, result)
    tr = result.data["learned"].traces
    k0 = result.metrics["constant"]["stiffness_N_per_m"]
    ax.axhline(k0, color=_COLORS["constant"], lw=1.5, label=f"constant ({k0:g} N/m)")
    for j in range(3):
        ax.plot(
            tr["t_r"],
            tr["stiffness"][:, j],
            "--",
            color=_COLORS["learned"],
            lw=0.7,
            alpha=0.7,
            label="learned k_x, k_y, k_z" if j == 0 else None,
        )
    ax.plot(
        tr["t_r"],
        tr["stiffness"].mean(axis=1),
        color=_COLORS["learned"],
        lw=2,
        label="learned, mean of the axes",
    )
    ax.set(xlabel="t [s]", ylabel="K_ns [N/m]", title="Null-space stiffness at the elbow")
    ax.legend(fontsize=8, loc="lower left")
    fig.tight_layout()
    return fig


def figure_learning_curve(result: ExperimentResult):
    """Return of every rollout, the mean of every batch, the initial and learned policy."""
    m = result.metrics
    r = np.asarray(m["returns"])
    b = m["batch_size"]
    failed = np.asarray(m.get("rollout_diverged", [False] * len(r)), dtype=bool)
    fig, ax = plt.subplots(figsize=(8, 3.6))
    index = np.arange(1, len(r) + 1)
    ax.plot(index[~failed], r[~failed], ".", color="0.6", ms=4, label="rollout")
    if failed.any():
        ax.plot(
            index[failed],
            r[failed],
            "x",
            color="C3",
            ms=5,
            label=f"failed rollout ({failed.sum()}; scored at Eq. 29's floor from the failure)",
        )
    means = [r[i : i + b].mean() for i in range(0, len(r), b)]
    ax.plot(
        np.arange(len(means)) * b + 0.5 * (b + 1),
        means,
        "-o",
        color="C0",
        ms=4,
        label=f"mean of each batch of {b}",
    )
    ax.axhline(
        m["constant"]["return"],
        color=_COLORS["constant"],
        ls="--",
        lw=1,
        label=_label(result, "constant", "initial policy (constant)"),
    )
    ax.axhline(
        m["learned"]["return"],
        color=_COLORS["learned"],
        ls="--",
        lw=1,
        label=_label(result, "learned", "learned policy (mean)"),
    )
    ax.set(xlabel="rollout", ylabel="return (Eq. 29)", title="PoWER learning curve")
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def figure_clearance(result: ExperimentResult):
    """Why the collision is unavoidable: clearances and the elbow's swivel over time."""
    scene = result.data["scene"]
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(8, 6.4), sharex=True)
    top.plot(
        scene.knots, 1000 * scene.nominal_clearance, color="0.4", label="nominal posture (geometry)"
    )
    top.plot(
        scene.knots,
        1000 * scene.best_clearance,
        color="k",
        lw=2,
        label="best over the reachable swivel arc",
    )
    for policy in ("constant", "learned"):
        tr = result.data[policy].traces
        top.plot(
            tr["t_r"],
            1000 * tr["distance"],
            color=_COLORS[policy],
            lw=1,
            label=f"{_label(result, policy)} (simulated)",
        )
    top.axhline(0.0, color="0.3", lw=0.8)
    top.axhline(1000 * result.metrics["reward"]["d_s_m"], color="C1", ls=":", lw=1, label="d_s")
    top.set(ylabel="clearance to the post [mm]", ylim=(-80, 160))
    top.legend(fontsize=7, ncol=2)
    bottom.fill_between(
        scene.knots,
        np.degrees(scene.arc[:, 0]),
        np.degrees(scene.arc[:, 1]),
        color="0.9",
        label="reachable arc (joints 2° inside limits; searched to ±90°)",
    )
    for policy in ("constant", "learned"):
        tr = result.data[policy].traces
        bottom.plot(
            tr["t_r"],
            np.degrees(tr["swivel_ref"]),
            "--",
            color=_COLORS[policy],
            lw=1,
            label=f"{_label(result, policy)}: reference",
        )
        bottom.plot(
            tr["t_r"],
            np.degrees(tr["swivel"]),
            color=_COLORS[policy],
            lw=1.5,
            label=f"{_label(result, policy)}: actual",
        )
    bottom.set(xlabel="t [s]", ylabel="elbow swivel φ [°]", ylim=(-70, 95))
    bottom.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    return fig


def figure_contact_force(result: ExperimentResult):
    """Force of the post on the arm over time (per 1 ms step)."""
    fig, ax = plt.subplots(figsize=(8, 3.4))
    for policy in ("constant", "learned"):
        tr = result.data[policy].traces
        ax.plot(
            tr["t"], tr["contact_force"], color=_COLORS[policy], lw=1, label=_label(result, policy)
        )
    ax.set(xlabel="t [s]", ylabel="|f| [N]", title="Contact force between the post and the arm")
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def figures(result: ExperimentResult) -> dict:
    """All figures of the null-space experiment, keyed by file stem."""
    return {
        "fig8_snapshots": figure_snapshots(result),
        "fig9a_task_error": figure_task_error(result),
        "fig9b_stiffness": figure_stiffness(result),
        "learning_curve": figure_learning_curve(result),
        "clearance_and_swivel": figure_clearance(result),
        "contact_force": figure_contact_force(result),
    }
