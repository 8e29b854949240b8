"""Ellipses of Gaussians on a figure's plane (shared by the model figures)."""

from __future__ import annotations

import numpy as np
from matplotlib.patches import Ellipse


def gaussian_ellipse(ax, mean, cov, n_std: float = 1.0, **kwargs) -> None:
    """Draw the n_std-σ ellipse of a 2-D Gaussian (mean (2,), cov (2, 2)) on ``ax``."""
    lam, vec = np.linalg.eigh(cov)
    lam = np.sqrt(np.maximum(lam, 0.0))
    angle = np.degrees(np.arctan2(vec[1, 1], vec[0, 1]))  # of the major axis
    ax.add_patch(
        Ellipse(mean, 2 * n_std * lam[1], 2 * n_std * lam[0], angle=angle, fill=False, **kwargs)
    )


def component_ellipses(ax, means, covs, i: int, j: int, priors=None):
    """The 1σ ellipses of components (means (K, D), covs (K, D, D)) in columns i, j, coloured
    C0, C1, … and labelled k (or "k (prior)"); the axes limits set to hold them."""
    sel = np.ix_([i, j], [i, j])
    for k, (m, c) in enumerate(zip(means, covs, strict=True)):
        gaussian_ellipse(ax, m[[i, j]], c[sel], color=f"C{k % 10}", lw=1.5)
        label = f"{k}" if priors is None else f"{k} ({priors[k]:.2f})"
        ax.annotate(label, m[[i, j]], fontsize=7, ha="center", va="center")
    # Ellipses are patches: autoscale needs their extent.
    sd = np.sqrt(np.maximum(np.stack([np.diagonal(c[sel]) for c in covs]), 0.0))
    lo = (means[:, [i, j]] - 2 * sd).min(axis=0)
    hi = (means[:, [i, j]] + 2 * sd).max(axis=0)
    pad = 0.05 * np.maximum(hi - lo, 1e-9)
    ax.set_xlim(lo[0] - pad[0], hi[0] + pad[0])
    ax.set_ylim(lo[1] - pad[1], hi[1] + pad[1])
