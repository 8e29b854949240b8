"""What ``compliant show`` prints of a mixture on R^d × S³ (GMM, TP-GMM, TP-HSMM fitted with
``quat`` in the layout): its manifold, and per component the Euclidean means and the
orientation mean as an axis and an angle [deg] with its rotational standard deviations [deg].

A component's covariance lives in the tangent space at its mean (base-frame rotation vectors
[rad] for an orientation, :mod:`compliant.manifolds`): the square roots of the eigenvalues of
its 3×3 orientation block are the standard deviations of the rotation about its principal axes,
shown in degrees.
"""

from __future__ import annotations

import numpy as np


def has_orientation(model) -> bool:
    """Whether ``model`` is a fitted mixture on a manifold with a unit-quaternion factor."""
    manifold = getattr(model, "manifold_", None)
    return manifold is not None and bool(manifold.quaternion_blocks)


def factor_names(model) -> list[str]:
    """A name for each factor of the model's manifold: the layout's fields from its info when
    they match the factors one to one (``t``, ``x``, ``quat``), else the factor's token
    (``R3``, ``S3``)."""
    manifold = model.manifold_
    fields = (getattr(model, "info", None) or {}).get("fields")
    if (
        isinstance(fields, list)
        and len(fields) == len(manifold.manifolds)
        and all(isinstance(f, str) for f in fields)
        and all(
            (f == "quat") == (m.token == "S3")
            for f, m in zip(fields, manifold.manifolds, strict=True)
        )
    ):
        return list(fields)
    return [m.token for m in manifold.manifolds]


def manifold_line(model) -> str:
    """``manifold: R1 (t) × R3 (x) × S3 (quat); …`` — the factors and what the covariances are."""
    manifold = model.manifold_
    names = factor_names(model)
    factors = " × ".join(
        m.token if name == m.token else f"{m.token} ({name})"
        for m, name in zip(manifold.manifolds, names, strict=True)
    )
    return (
        f"manifold: {factors}; means on it, covariances in the tangent space at each mean "
        f"({manifold.tangent_dim} coordinates; an orientation as a base-frame rotation vector)"
    )


def axis_angle(q: np.ndarray) -> tuple[float, np.ndarray]:
    """The rotation of a unit quaternion (4,) as an angle [deg] in [0, 180] and a unit axis (3,)
    (the x axis for no rotation)."""
    from compliant.manifolds import quat_log

    v = quat_log(q)
    angle = float(np.linalg.norm(v))
    axis = v / angle if angle > 0.0 else np.array([1.0, 0.0, 0.0])
    return float(np.degrees(angle)), axis


def rotational_stds(cov: np.ndarray) -> np.ndarray:
    """Standard deviations [deg] (3,), ascending, of a rotation-vector covariance (3, 3) [rad²]:
    the square roots of its eigenvalues."""
    return np.degrees(np.sqrt(np.maximum(np.linalg.eigvalsh(cov), 0.0)))


def component_rows(model, priors, means, covs, label: str = "prior") -> list[str]:
    """One line per component: its weight (``label``); the Euclidean factors' means by name and
    the standard deviations of those coordinates (the range of the square roots of their
    covariance's eigenvalues, in the data's units); each orientation as ``angle° about [axis]``
    and its rotational standard deviations [deg]."""
    manifold = model.manifold_
    names = factor_names(model)
    euclid = manifold.tangent_index()
    euclid = euclid[euclid >= 0]
    rows = []
    for k, (p, m, c) in enumerate(zip(priors, means, covs, strict=True)):
        parts, turns = [], []
        for factor, a, t, name in zip(
            manifold.manifolds,
            manifold.ambient_slices,
            manifold.tangent_slices,
            names,
            strict=True,
        ):
            if factor.token == "S3":
                angle, axis = axis_angle(m[a])
                sd = ", ".join(f"{s:.3g}" for s in rotational_stds(c[t, t]))
                turns.append(
                    f"{name} {angle:.1f}° about {_vector(axis, 2)}, rotational std [{sd}]°"
                )
            else:
                value = f"{m[a][0]:.4g}" if factor.dim == 1 else _vector(m[a], 3)
                parts.append(f"{name} {value}")
        row = f"  k={k}  {label} {p:.3f}"
        if parts:
            sd = np.sqrt(np.maximum(np.linalg.eigvalsh(c[np.ix_(euclid, euclid)]), 0.0))
            row += f"  mean {', '.join(parts)}  std [{sd.min():.3g}, {sd.max():.3g}]"
        rows.append("  ".join([row, *turns]))
    return rows


def _vector(values, precision: int) -> str:
    return np.array2string(
        np.asarray(values), precision=precision, suppress_small=True, max_line_width=10**6
    )
