"""Figures of the LASA benchmark: the shapes with their streamlines, and the metrics."""

from __future__ import annotations

import math

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.lines import Line2D

from compliant.plots import captioned
from compliant.results import ExperimentResult

#: Unit of each LASA metric by its prefix (those of ``compliant.experiments.lasa``, which the
#: front layer may not import beyond its entry point).
_UNITS = {"rmse": "mm/s", "edot": "dimensionless", "dtwd": "mm", "K": "components"}
_NAMES = {"seds": "SEDS", "lpvds": "LPV-DS"}
_MEANS = ("rmse_train", "rmse_test", "edot_test", "dtwd_train", "dtwd_test")


def shapes_grid(result: ExperimentResult, n_grid: int = 40, model: str | None = None):
    """Every shape: streamlines of the learned system, training (black) and test (blue)
    demonstrations, reproductions from their 20th points (red). ``model`` ("seds" or
    "lpvds") picks one of a two-model run."""
    if model is None:
        shapes = result.data["shapes"]
        model = result.metrics.get("protocol", {}).get("model", "seds")
    else:
        shapes = result.data["models"][model]["shapes"]
    label = _NAMES[model]
    n = len(shapes)
    cols = min(n, 6)
    rows = math.ceil(n / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3 * cols, 3 * rows), squeeze=False)
    for ax in axes.ravel()[n:]:
        ax.axis("off")
    for ax, (name, entry) in zip(axes.ravel(), shapes.items(), strict=False):
        ds = entry["model"]
        pts = np.vstack(entry["train"] + entry["test"])
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        pad = 0.1 * (hi - lo).max()
        lo, hi = lo - pad, hi + pad
        gx, gy = np.meshgrid(np.linspace(lo[0], hi[0], n_grid), np.linspace(lo[1], hi[1], n_grid))
        vel = ds.predict(np.column_stack([gx.ravel(), gy.ravel()]))
        ax.streamplot(
            gx,
            gy,
            vel[:, 0].reshape(gx.shape),
            vel[:, 1].reshape(gx.shape),
            color="0.75",
            density=0.7,
            linewidth=0.6,
            arrowsize=0.6,
        )
        for x in entry["train"]:
            ax.plot(x[:, 0], x[:, 1], "k", lw=0.8)
        for x in entry["test"]:
            ax.plot(x[:, 0], x[:, 1], color="tab:blue", lw=0.8)
        for r in entry["repro_train"] + entry["repro_test"]:
            ax.plot(r[:, 0], r[:, 1], color="tab:red", lw=0.8)
        ax.plot(*ds.target_, "k*", ms=6)
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_aspect("equal")
        ax.tick_params(labelsize=6)
        ax.set_xlabel("x [mm]", fontsize=7, labelpad=1)
        ax.set_ylabel("y [mm]", fontsize=7, labelpad=1)
        ax.set_title(f"{name} (K={ds.A_.shape[0]})", fontsize=9)
    fig.suptitle(f"{label} on LASA: train (black), test (blue), reproductions (red)")
    fig.tight_layout()
    handles = [
        Line2D([], [], color="k", lw=1, label="training demonstrations"),
        Line2D([], [], color="tab:blue", lw=1, label="test demonstrations"),
        Line2D([], [], color="tab:red", lw=1, label="reproductions from their 20th points"),
        Line2D([], [], color="0.75", lw=1, label="streamlines of the learnt system"),
    ]
    fig.legend(handles=handles, loc="lower center", ncol=4, fontsize=8, frameon=False)
    fig.subplots_adjust(bottom=max(0.06, 0.25 / rows))
    return captioned(
        fig,
        f"Each of the {n} LASA shapes learnt by {label} (K components in its title): streamlines "
        "of the learnt system, the training (black) and test (blue) demonstrations and the "
        "reproductions from their 20th points (red); positions in mm, target starred.",
    )


def metrics_bars(result: ExperimentResult):
    """Mean metrics and mean K next to the published SEDS values."""
    m = result.metrics
    mean, ref = dict(m["mean"]), dict(m["published_seds"])
    if "published_mean_n_components" in m:
        mean["K"], ref["K"] = m["mean_n_components"], m["published_mean_n_components"]
    keys = list(ref)
    fig, axes = plt.subplots(1, len(keys), figsize=(3 * len(keys), 3))
    for ax, key in zip(axes, keys, strict=True):
        ax.bar(["this run", "published"], [mean[key], ref[key]], color=["tab:red", "0.6"])
        ax.set_title("mean K" if key == "K" else key)
        ax.set_ylabel(f"{'K' if key == 'K' else key} [{_UNITS[key.split('_')[0]]}]")
    name = _NAMES[m.get("protocol", {}).get("model", "seds")]
    fig.suptitle(f"{name} on LASA: means over shapes (lower is better, except K)")
    fig.tight_layout()
    return captioned(
        fig,
        "Means over the shapes of this run's velocity RMSE, velocity-direction error and "
        "DTW distance on the training and test demonstrations (and the mean K), next to the "
        "published SEDS values.",
    )


def comparison_bars(result: ExperimentResult):
    """The five means of SEDS and LPV-DS side by side with the published SEDS values."""
    models = result.metrics["models"]
    ref = models["seds"]["published_seds"]
    fig, axes = plt.subplots(1, len(_MEANS), figsize=(3 * len(_MEANS), 3))
    for ax, key in zip(axes, _MEANS, strict=True):
        ax.bar(
            ["SEDS", "LPV-DS", "published\nSEDS"],
            [models["seds"]["mean"][key], models["lpvds"]["mean"][key], ref[key]],
            color=["tab:red", "tab:green", "0.6"],
        )
        ax.set_title(key)
        ax.set_ylabel(f"{key} [{_UNITS[key.split('_')[0]]}]")
    fig.suptitle("SEDS and LPV-DS on LASA: means over shapes (lower is better)")
    fig.tight_layout()
    return captioned(
        fig,
        "Means over the shapes of the velocity RMSE, velocity-direction error and DTW "
        "distance of this SEDS (red) and LPV-DS (green), same demonstrations and seeds, "
        "next to the published SEDS values (grey).",
    )


def retreat_gain(result: ExperimentResult):
    """Per shape: how far its training demonstrations retreat from the target, against the
    training DTWD that LPV-DS gains over SEDS."""
    comp = result.metrics["comparison"]["per_shape_seds_minus_lpvds"]
    names = list(comp)
    retreat = np.array([comp[s]["regression_mm"] for s in names])
    gain = np.array([comp[s]["dtwd_train"] for s in names])
    fig, ax = plt.subplots(figsize=(7, 4.5))
    ax.axhline(0.0, color="0.6", lw=0.8)
    ax.scatter(retreat, gain, color="tab:green", s=18)
    for s, x, y in zip(names, retreat, gain, strict=True):
        ax.annotate(s, (x, y), fontsize=6, xytext=(2, 2), textcoords="offset points")
    ax.set_xlabel("retreat of the training demonstrations from the target [mm]")
    ax.set_ylabel("training DTWD, SEDS − LPV-DS [mm]")
    rho = result.metrics["comparison"]["dtwd_train_gain_vs_regression_spearman"]
    ax.set_title(f"Where LPV-DS gains over SEDS (Spearman ρ = {rho:.2f})")
    fig.tight_layout()
    return captioned(
        fig,
        "Each shape's retreat (how far its training demonstrations move away from the "
        "target, mean over them; no SEDS can follow it) against the training DTWD of SEDS "
        "minus that of LPV-DS (above 0: LPV-DS reproduces the shape better).",
    )


def figures(result: ExperimentResult) -> dict:
    """Matplotlib Figures of a LASA result: ``{"shapes": …, "metrics": …}`` for one model;
    ``{"shapes_seds", "shapes_lpvds", "metrics", "retreat_gain"}`` for both."""
    if "models" in result.metrics:
        return {
            "shapes_seds": shapes_grid(result, model="seds"),
            "shapes_lpvds": shapes_grid(result, model="lpvds"),
            "metrics": comparison_bars(result),
            "retreat_gain": retreat_gain(result),
        }
    return {"shapes": shapes_grid(result), "metrics": metrics_bars(result)}
