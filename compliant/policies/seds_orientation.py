"""A SEDS skill's tool orientation learned as a function of position (issue 22 §3).

SEDS (report §2.4) learns where the flange goes, x → ẋ; it says nothing about how the tool
is turned. :class:`SedsOrientation` learns that from the same demonstrations: a GMM on
[x, q] ∈ R³ × S³ (``GMM(manifold=Product(Euclidean(3), UnitQuaternion()))``, or ``compliant
fit gmm --fields x,quat``) and GMR on x (Zeestraten et al., RA-L 2017) give the orientation
q̄(x) on S³ and its covariance Σ_q(x) [rad²] in the tangent space at q̄(x). Along a SEDS
reference x_d(t) a tick's desired orientation is q̄(x_d), its angular velocity ω_d is the
change of q̄ along ẋ_d (second-order differences of q̄(x_d(t)) in time,
:func:`~compliant.manifolds.angular_velocity`), and its rotational stiffness is
K_R = :class:`~compliant.gains.stiffness.RotationalStiffnessMap` (Σ_q(x_d)) — Eq. 16–20 on
the orientation covariance, stiff about the axes the demonstrations agreed on at that
position, compliant about those they varied on — beside the translational K(x) of Eq. 16–20
(:class:`~compliant.policies.stiffness.StiffnessPolicy`, unchanged). The rotational damping
is 2√(K_R I_R) (I_R = :data:`~compliant.sim.pose_tracking.ROTATIONAL_INERTIA`, as
:func:`~compliant.sim.pose_tracking.track_pose`).

Everything is evaluated along the precomputed reference x_d (not at the measured flange):
the orientation is a function of where the skill *should* be, so a push on the flange does
not turn the desired orientation.
"""

from __future__ import annotations

import math

import numpy as np

from compliant.gains.stiffness import RotationalStiffnessMap
from compliant.manifolds import angular_velocity, continuous_signs

#: The ambient columns a [x, quat] GMM names in its file (``fit gmm --fields x,quat``).
COLUMNS = ("x_0", "x_1", "x_2", "quat_w", "quat_x", "quat_y", "quat_z")


class SedsOrientation:
    """q̄(x), Σ_q(x) and K_R(x) of a GMM on [x, q] ∈ R³ × S³ (module notes).

    Parameters
    ----------
    gmm : GMM
        Fitted on R³ × S³: positions [m] in the arm's base frame, flange orientations as unit
        quaternions [w, x, y, z]; columns x_0..2, quat_w..z (its file's ``dims``, else the
        first 3 and the last 4 of a 7-column manifold).
    rmap : RotationalStiffnessMap, optional
        Σ_q [rad²] → K_R [N·m/rad]; default ``RotationalStiffnessMap()`` (3–20 N·m/rad over
        σ ∈ [1°, 10°], not rescaled).
    hold : bool
        Control: keep the orientation at q̄ of the reference's first point (ω_d = 0), the
        law before the orientation was learned.
    rotational_stiffness : float, optional
        Control: a constant K_R = value · I [N·m/rad] instead of the learned one (0 leaves the
        orientation free).

    Raises
    ------
    ValueError
        ``orientation``: not a fitted GMM on R³ × S³ with those columns.
    """

    def __init__(self, gmm, rmap=None, hold: bool = False, rotational_stiffness=None):
        self.cols = _layout(gmm)
        self.gmm = gmm
        self.gmr = gmm.regress(self.cols[:3], self.cols[3:])
        self.rmap = RotationalStiffnessMap() if rmap is None else rmap
        if not isinstance(self.rmap, RotationalStiffnessMap):
            raise ValueError(f"rmap: expected a RotationalStiffnessMap, got {self.rmap!r}")
        self.hold = bool(hold)
        self.rotational_stiffness = (
            None if rotational_stiffness is None else float(rotational_stiffness)
        )
        if self.rotational_stiffness is not None and not self.rotational_stiffness >= 0.0:
            raise ValueError(
                f"rotational_stiffness: expected ≥ 0 N·m/rad, got {rotational_stiffness!r}"
            )

    def predict(self, X) -> tuple[np.ndarray, np.ndarray]:
        """q̄(x) (N, 4), sign-continuous along the rows, and Σ_q(x) (N, 3, 3) [rad²]."""
        mean, cov = self.gmr.predict(np.atleast_2d(np.asarray(X, dtype=float)))
        quat, _ = continuous_signs(mean)
        return quat, 0.5 * (cov + np.swapaxes(cov, 1, 2))

    def learned(self, X_ref) -> tuple[np.ndarray, np.ndarray]:
        """The learned q̄(x_d) (N, 4) and K_R(x_d) (N, 3, 3) [N·m/rad] along a reference
        (N, 3) [m], whatever the controls: what a run is judged against."""
        quat, cov = self.predict(X_ref)
        return quat, self.rmap(cov)

    def reference(self, X_ref, dt: float) -> dict:
        """Per tick of a reference x_d (N, 3) [m] at ``dt`` [s]: ``quat_d`` (N, 4),
        ``omega_d`` (N, 3) [rad/s], ``K_R`` (N, 3, 3) [N·m/rad] — the controls applied — and
        the learned ``quat`` (N, 4) the run is scored against."""
        X_ref = np.asarray(X_ref, dtype=float)
        if isinstance(dt, bool) or not (
            isinstance(dt, int | float) and math.isfinite(dt) and dt > 0
        ):
            raise ValueError(f"dt: expected a finite time step > 0 [s], got {dt!r}")
        quat, K_R = self.learned(X_ref)
        t = dt * np.arange(len(X_ref))
        if self.hold:
            quat_d, omega_d = np.repeat(quat[:1], len(quat), axis=0), np.zeros((len(quat), 3))
        else:
            quat_d, omega_d = quat, angular_velocity(t, quat)
        if self.rotational_stiffness is not None:
            K_R = np.broadcast_to(self.rotational_stiffness * np.eye(3), K_R.shape).copy()
        return {"quat_d": quat_d, "omega_d": omega_d, "K_R": K_R, "quat": quat}


def _layout(gmm) -> list[int]:
    """The ambient columns of x (3) and the quaternion (4) of a [x, quat] GMM."""
    from compliant.models import GMM

    if not isinstance(gmm, GMM) or not hasattr(gmm, "means_"):
        raise ValueError(
            f"orientation: expected a fitted GMM on [x, quat] (fit gmm --fields x,quat), "
            f"got {type(gmm).__name__}"
        )
    M = gmm.manifold_
    dims = (getattr(gmm, "info", None) or {}).get("dims")
    if isinstance(dims, list) and set(COLUMNS) <= set(dims) and len(dims) == len(COLUMNS):
        cols = [dims.index(name) for name in COLUMNS]
    elif M.dim == 7 and not dims:
        cols = list(range(7))
    else:
        raise ValueError(
            "orientation: a SEDS skill's orientation is a GMM on x → quat (fit gmm --fields "
            f"x,quat); this one's layout is {dims if dims else M!r}"
        )
    if not any(a.start == cols[3] for a, _ in M.quaternion_blocks):
        raise ValueError("orientation: its quat columns are not its manifold's quaternion block")
    return cols
