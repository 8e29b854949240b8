"""Figures of the level-tray experiment (issue 22, §5): the hand's orientation along the path
and the rotational trade-off."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from compliant.plots import captioned
from compliant.results import ExperimentResult


def figure_orientation(result: ExperimentResult):
    """The tray's tilt and yaw against time for every reproduction: MI (solid) and the
    softest constant rotational impedance of the sweep (dashed), the goal yaws dotted."""
    fig, (ax_tilt, ax_yaw) = plt.subplots(2, 1, figsize=(7.0, 6.0), sharex=True)
    runs = result.data["runs"]
    bound = np.rad2deg(result.metrics["bounds"]["tilt_rad"])
    k0 = result.metrics["sweep"][0]["stiffness"]
    for n, run in enumerate(runs):
        color = f"C{n}"
        extra = " (beyond the demonstrated yaws)" if n == len(runs) - 1 else ""
        mi, soft = run["logs"]["mi"], run["logs"]["k0"]
        ax_tilt.plot(mi.t, np.rad2deg(mi.tilt), color=color, label=f"reproduction {n + 1}{extra}")
        ax_tilt.plot(soft.t, np.rad2deg(soft.tilt), color=color, ls="--", lw=0.8)
        ax_yaw.plot(mi.t, np.rad2deg(mi.yaw), color=color)
        ax_yaw.plot(soft.t, np.rad2deg(soft.yaw), color=color, ls="--", lw=0.8)
        ax_yaw.axhline(np.rad2deg(run["goal"].yaw), color=color, ls=":", lw=0.8)
    ax_tilt.axhline(bound, color="k", ls=":", lw=1.0, label="bound (demonstrations' median peak)")
    ax_tilt.set_ylabel("tray tilt [°]")
    ax_tilt.set_title(f"MI (solid) and constant K_R = {k0:.0f} 1/s² (dashed)")
    ax_tilt.legend(fontsize=7)
    ax_yaw.set_ylabel("tray yaw [°]")
    ax_yaw.set_xlabel("t [s]")
    return captioned(
        fig,
        "The tray's tilt (top) and yaw (bottom) along the carry of each reproduction under "
        "full-pose MI (solid) and under the softest constant rotational impedance of the sweep "
        "(dashed); dotted: the tilt bound and each goal's yaw.",
    )


def figure_tradeoff(result: ExperimentResult):
    """Carry peak tilt against the partner's carry peak torque: the sweep and MI."""
    fig, ax = plt.subplots(figsize=(5.5, 4.0))
    sweep = result.metrics["sweep"]
    tilt = [np.rad2deg(p["carry_peak_tilt_rad"]) for p in sweep]
    torque = [p["partner_carry_peak_torque_Nm"] for p in sweep]
    ax.plot(tilt, torque, "o-", color="C7", label="constant K_R = k I")
    for p, x, y in zip(sweep, tilt, torque, strict=True):
        ax.annotate(f"{p['stiffness']:.0f}", (x, y), fontsize=7)
    mi = result.metrics["mi"]
    ax.plot(
        np.rad2deg(mi["carry_peak_tilt_rad"]),
        mi["partner_carry_peak_torque_Nm"],
        "*",
        ms=12,
        color="C3",
        label="MI",
    )
    ax.set_xlabel("carry peak tilt [°]")
    ax.set_ylabel("partner's carry peak torque [N·m]")
    ax.legend()
    return captioned(
        fig,
        "Carry peak tilt against the carry peak torque the partner feels (means over the "
        "reproductions): constant rotational impedances K_R = k I (labelled by k in 1/s²) and "
        "full-pose MI.",
    )


def figures(result: ExperimentResult) -> dict:
    """All figures of the tray experiment, keyed by file stem."""
    return {"orientation": figure_orientation(result), "tradeoff": figure_tradeoff(result)}
