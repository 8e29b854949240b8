"""Skills out: a fitted model as a versioned JSON document a 1 kHz loop evaluates without
compliant (``compliant export``; the schema is ``docs/skill_schema.md``).

Three kinds of model have a skill that runs tick by tick, and each is exported as exactly the
numbers the library's own per-tick code reads, so that a plain evaluator
(``examples/skill_evaluator.py``, numpy only) reproduces it to rounding:

* **SEDS + stiffness** (report §2, Eq. 13–20): the joint mixture (``priors``, ``means``,
  ``covariances``), ``A``, ``b``, ``target``, the Eq. 16 ``position_covariances`` and the
  stiffness map's parameters (its ``form``: continuous by default, or Eq. 19 as printed) with
  the σ range :class:`~compliant.policies.stiffness.StiffnessPolicy` is calibrated with along
  the reference, as ``compliant simulate`` does; :class:`StiffnessPolicy` (per tick and
  batched) is what the evaluator reproduces, to 1e-12 at the map's saturations too.
* **LPV-DS + stiffness** (Figueroa & Billard 2018, :class:`~compliant.models.LPVDS`): the
  same velocity law and stiffness map from its position GMM (``priors``, ``means``,
  ``covariances``: the gate and the Σ_x^k of Eq. 16), ``A``, ``b``, ``target`` and its Lyapunov
  matrix ``P``; kind ``lpvds``, new within version 2.
* Either with a **learned tool orientation** (``export --orientation GMM.npz``, a GMM on
  [x, q] as ``simulate --orientation`` takes,
  :class:`~compliant.policies.seds_orientation.SedsOrientation`): an ``orientation`` block
  (:func:`orientation_block`); the evaluator's ``SedsSkill.orientation``
  reproduces q̄(x), Σ_q(x), K_R(x) and D_R to 1e-12. Without it the document is as before.
* **A transport skill** (TP-GMM on t, x, ẋ, f in 2 frames, report §1.2, Eq. 1–9): the
  minimal-intervention plan for the demonstrated (or given) object poses as a gain schedule —
  ζ̄_t and K^P_t, K^V_t, K^F_t, u_ff,t on the 1 kHz grid — and the constants of the phase law
  with which the skill that follows its partner indexes the same table
  (:func:`~compliant.policies.transport.partner_controller`). It is exact, not an approximation of
  the controller: Eq. 8 is solved offline at every step of the grid (infinite-horizon LQR with
  that step's Q_t = Σ̂_t⁻¹), and the time-driven controller
  (:func:`~compliant.policies.transport.mi_controller`) reads the same table at every tick; a
  loop needs one table lookup and one (3 × 9)·(9,) product, no Riccati solve. It holds for
  frames that stay where they were when the plan was made: frames that move during the run
  need the online solve (:class:`~compliant.gains.online.OnlineReference`), not exported.
* **A DMP** (report §3.2, Eq. 26–27): its weights and every constant of its integration
  (α, β, γ, centres, widths, start, goal, duration, the amplitude-scaling rule); the
  evaluator's step matches both :meth:`~compliant.models.DMP.rollout` and
  :class:`~compliant.models.dmp.DMPRunner` to 1e-12 (the same recursion, rounded alike).

* **A quaternion DMP** (:class:`~compliant.models.QuaternionDMP`, Ude et al. 2014 or Koutras &
  Doulgeri 2019): its formulation, weights and every constant of its tick; the evaluator's
  ``QuaternionDmpRunner`` reproduces :class:`~compliant.models.dmp.QuaternionDMPRunner` (steps
  and goal switches) to 1e-12. A new ``kind`` within version 2: every other document is as
  before.

* **A full-pose GMM on time** (``fit gmm --fields t,x,quat``, R¹ × R³ × S³; kind
  ``pose_gmm``, new within version 2): its marginal on [t, x, q], the constants of the
  manifold GMR (:mod:`compliant.models.gmr_manifold`: the Fréchet mean's iteration count and
  tolerance), the time span ``simulate`` plays and both stiffness maps with the position σ
  range of that grid (:mod:`compliant.sim.pose_skill`); the evaluator's ``PoseGmmSkill``
  reproduces x̄(t), q̄(t), the tangent covariance, K(t) and K_R(t) to 1e-12, on the grid and
  far from it. A **full-pose TP-GMM** is exported at given object poses as the GMM of its
  product there (Eq. 1 on the manifold), the same kind.

A GMM without orientation, a TP-HSMM or a demonstration set is refused: none of them is
evaluated by a controller at every tick (a GMM is a density; the TP-HSMM's activation does not
follow a partner in closed loop, see :class:`~compliant.policies.transport.TransportSkill`).

Floats are written by Python's :mod:`json`, which prints the shortest ``repr`` that reads back
to the same double: an exported array read with ``json.load`` is bit-for-bit the model's.
"""

from __future__ import annotations

import json
import os
from typing import Any

import numpy as np

from compliant import __version__
from compliant.data.io import atomic_open
from compliant.gains.stiffness import StiffnessMap
from compliant.models import DMP, GMM, LPVDS, SEDS, TPGMM, TPHSMM, QuaternionDMP
from compliant.skills import (
    DEFAULT_STIFFNESS,
    check_transport_model,
    seds_reference,
    seds_start,
    transport_poses,
)

SCHEMA = "compliant.skill"
#: 2: the SEDS stiffness map's ``form`` (the continuous map by default; version 1 was
#: evaluated with Eq. 19 as printed, which steps at both saturations).
VERSION = 2
#: The control period every exported skill is laid out for [s]: the simulated arms' MuJoCo
#: timestep and the report's 1 kHz loop (``assets/lwr4.xml``, ``assets/wam7.xml``).
DT = 0.001


def export_skill(
    model, start=None, smap: StiffnessMap | None = None, poses=None, orientation=None
) -> dict:
    """The skill document of a fitted model (a JSON-ready dict; see the module notes).

    Parameters
    ----------
    model : SEDS, LPVDS, TPGMM, GMM (full pose), DMP or QuaternionDMP
        As :func:`compliant.skills.load_model` returns it.
    start : array_like, shape (3,), optional
        SEDS, LPVDS: where the reference that calibrates the σ range starts [m]; default the first
        demonstration's start recorded in the model file.
    smap : StiffnessMap, optional
        SEDS, LPVDS: Eq. 19–20 with σ in rescaled units; default ``StiffnessMap(50, 300, 1, 4)``.
    poses : (Pose or None, Pose or None), optional
        Transport and full-pose TP-GMM: the object's initial and target poses (frames 0 and
        1; a full-pose frame at the height of the recorded one); default the first
        demonstration's.
    orientation : GMM or SedsOrientation, optional
        SEDS, LPVDS: the learned tool orientation (a GMM on [x, quat], as ``simulate
        --orientation``): the document gains an ``orientation`` block (:func:`orientation_block`).

    Raises
    ------
    ValueError
        Naming ``MODEL`` for a kind without a per-tick skill or a model that cannot run as
        one, or the option that is wrong.
    """
    if isinstance(model, SEDS | LPVDS):
        write = seds_skill if isinstance(model, SEDS) else lpvds_skill
        doc = write(model, start=start, smap=smap)
        if orientation is not None:
            doc["orientation"] = orientation_block(orientation)
        return doc
    if orientation is not None:
        raise ValueError(
            f"orientation: a SEDS or LPV-DS skill's learned orientation; MODEL holds a "
            f"{type(model).__name__}"
        )
    if _is_full_pose_mixture(model):
        if isinstance(model, TPHSMM):
            pass  # refused below, as every TP-HSMM
        elif isinstance(model, TPGMM):
            return pose_tpgmm_skill(model, *(poses or (None, None)))
        else:
            return pose_gmm_skill(model)
    if isinstance(model, TPHSMM):
        raise ValueError(
            "MODEL: a TPHSMM has no 1 kHz skill to export: its activation does not follow a "
            "partner in closed loop (compliant simulate refuses it too); fit tpgmm and export "
            "that transport skill"
        )
    if isinstance(model, TPGMM):
        start_pose, goal_pose = poses or (None, None)
        return transport_skill(model, start_pose, goal_pose)
    if isinstance(model, DMP):
        return dmp_skill(model)
    if isinstance(model, QuaternionDMP):
        return quaternion_dmp_skill(model)
    if isinstance(model, GMM):
        raise ValueError(
            "MODEL: a GMM is a density, not a skill a controller evaluates at every tick; "
            "export a SEDS, a TP-GMM transport skill or a DMP"
        )
    raise ValueError(
        "MODEL: export writes a SEDS, LPV-DS, TP-GMM transport, DMP or QuaternionDMP skill; "
        "got a "
        f"{type(model).__name__}"
    )


def _is_full_pose_mixture(model) -> bool:
    manifold = getattr(model, "manifold_", None)
    return isinstance(model, GMM | TPGMM) and bool(getattr(manifold, "quaternion_blocks", ()))


def _header(kind: str, model, units: dict[str, str]) -> dict[str, Any]:
    info = getattr(model, "info", None) or {}
    source = info.get("source")
    return {
        "schema": SCHEMA,
        "version": VERSION,
        "kind": kind,
        "units": units,
        "exported_by": f"compliant {__version__}",
        "source": str(source) if source is not None else None,
    }


def _floats(a) -> list:
    """Nested lists of Python floats (``tolist`` keeps every bit of the doubles)."""
    return np.asarray(a, dtype=float).tolist()


# ---------------------------------------------------------------------------------- SEDS
def seds_skill(seds: SEDS, start=None, smap: StiffnessMap | None = None) -> dict:
    """SEDS + stiffness as a skill document (module notes; ``docs/skill_schema.md``).

    The σ range is that of :meth:`StiffnessPolicy.calibrate` along
    :func:`~compliant.skills.seds_reference` at 1 kHz: what ``simulate`` without ``--quick``,
    ``--duration`` or ``--impulse`` runs.
    """
    doc = _stiffness_skill("seds", seds, start, smap)
    doc.update(
        objective=str(seds.objective),
        priors=_floats(seds.priors_),
        means=_floats(seds.means_),
        covariances=_floats(seds.covariances_),
        A=_floats(seds.A_),
        b=_floats(seds.b_),
        target=_floats(seds.target_),
        position_covariances=_floats(seds.position_covariances_),
    )
    return _stiffness_last(doc)


def lpvds_skill(ds: LPVDS, start=None, smap: StiffnessMap | None = None) -> dict:
    """LPV-DS + stiffness as a skill document (kind ``lpvds``, ``docs/skill_schema.md``): the
    position GMM (``priors``, ``means`` (K, d), ``covariances`` (K, d, d), the gate and the
    Σ_x^k of Eq. 16), ``A``, ``b``, ``target``, the Lyapunov matrix ``P`` and the stiffness
    map calibrated as for :func:`seds_skill`; the same velocity law ẋ = Σ_k h_k A_k (x − x*).
    """
    doc = _stiffness_skill("lpvds", ds, start, smap)
    doc["units"]["P"] = "dimensionless (trace d; V = (x − x*)ᵀP(x − x*) in m²)"
    doc.update(
        priors=_floats(ds.priors_),
        means=_floats(ds.means_),
        covariances=_floats(ds.covariances_),
        A=_floats(ds.A_),
        b=_floats(ds.b_),
        target=_floats(ds.target_),
        P=_floats(ds.P_),
        position_covariances=_floats(ds.position_covariances_),
    )
    return _stiffness_last(doc)


def _stiffness_last(doc: dict) -> dict:
    """The stiffness map and the tank after the model's numbers (the documents' order)."""
    for key in ("stiffness", "energy_tank"):
        doc[key] = doc.pop(key)
    return doc


def _stiffness_skill(kind: str, seds, start, smap) -> dict:
    """The header, dimension, stiffness map (σ range calibrated along the reference that
    ``simulate`` runs) and energy tank of a ``seds`` or ``lpvds`` document."""
    from compliant.policies.stiffness import StiffnessPolicy

    d = seds.n_features_in_
    name = "SEDS" if kind == "seds" else "LPV-DS"
    if d != 3:
        raise ValueError(
            f"MODEL: a {name} stiffness skill is Cartesian (3-D flange positions [m]); this "
            f"model is {d}-D"
        )
    smap = StiffnessMap(*DEFAULT_STIFFNESS) if smap is None else smap
    start, start_from = seds_start(seds, start, "--start")
    reference, _ = seds_reference(seds, smap, start, DT)
    policy = StiffnessPolicy.calibrate(seds, smap, reference)
    doc = _header(
        kind,
        seds,
        {
            "position": "m",
            "velocity": "m/s",
            "A": "1/s",
            "stiffness": "N/m",
            "damping": "N s/m (eigenvalues 2√s: critical for a unit mass)",
            "sigma": "m (sigma_range); rescaled units (sigma_min, sigma_max)",
            "energy": "J (energy_tank)",
        },
    )
    doc.update(
        dimension=d,
        stiffness={
            "s_min": float(smap.s_min),
            "s_max": float(smap.s_max),
            "sigma_min": float(smap.sigma_min),
            "sigma_max": float(smap.sigma_max),
            "k0": float(smap.k0),
            "sigma_centre": float(smap.sigma_centre),
            "centre_rule": str(smap.centre),
            "form": str(smap.form),
            "sigma_range": [float(v) for v in policy.sigma_range],
            "calibrated_along": {
                "start": _floats(start),
                "start_from": start_from,
                "dt": DT,
                "steps": len(reference) - 1,
            },
        },
        energy_tank=_tank_parameters(smap.s_min),
    )
    return doc


def _tank_parameters(floor: float) -> dict:
    """What ``simulate --tank on`` runs: the :class:`~compliant.control.EnergyTank` in front
    of the stiffness map (floor s_min I [N/m], bounds and start [J], fill fraction η, tick
    [s]); a controller that wants the tank's guarantee runs it (``docs/skill_schema.md``)."""
    from compliant.control.energy_tank import ENERGY_MAX, ENERGY_MIN, FILL_FRACTION

    return {
        "stiffness_floor": float(floor),
        "energy_min": ENERGY_MIN,
        "energy_max": ENERGY_MAX,
        "energy_initial": ENERGY_MIN,
        "fill_fraction": FILL_FRACTION,
        "dt": DT,
    }


# ----------------------------------------------------------------------------- transport
def transport_skill(model: TPGMM, start=None, goal=None) -> dict:
    """The minimal-intervention gain schedule of a transport skill (module notes).

    Parameters
    ----------
    model : TPGMM
        On t, x, ẋ, f in 2 frames (:func:`compliant.skills.check_transport_model`).
    start, goal : Pose, optional
        Object poses (frames 0 and 1); default the first demonstration's, from the file.
    """
    # The very plan simulate's time-driven MI runs (same grid, floors and input weights).
    from compliant.policies.transport_controllers import transport_plan
    from compliant.sim.transport import TransportScene

    check_transport_model(model)
    poses = transport_poses(model, start, goal, ("--start-pose", "--goal-pose"))
    scene = TransportScene()
    if abs(scene.dt - DT) > 1e-15:
        raise ValueError(f"the transport scene's tick {scene.dt} s is not the export's {DT} s")
    _, plan, inputs = transport_plan(model, scene, poses[0], poses[1])
    doc = _header(
        "transport",
        model,
        {
            "time": "s",
            "position": "m (the arm scene's world frame)",
            "velocity": "m/s",
            "force": "N (sensed at the grasp)",
            "KP": "1/s² (N/m per kg of apparent mass)",
            "KV": "1/s",
            "KF": "1/kg",
            "u": "m/s² (commanded acceleration of Eq. 3)",
            "follower": "push_scale, contact_force N; min_speed m/s; chord_span, speed_span, "
            "rate_time_constant s; rate_bounds, deadband_sigmas 1; force_covariance N²",
        },
    )
    doc.update(
        dimension=3,
        dt=DT,
        steps=len(plan.zeta_bar),
        frames=[
            {"position": _floats(p.position), "yaw": float(p.yaw), "role": role}
            for p, role in zip(poses, ("start", "goal"), strict=True)
        ],
        input_weights={k: v for k, v in inputs.items() if isinstance(v, int | float | str)},
        reference=_floats(plan.zeta_bar),
        KP=_floats(plan.KP),
        KV=_floats(plan.KV),
        KF=_floats(plan.KF),
        u_ff=_floats(plan.u_ff),
        follower={
            **follower_constants(model),
            "force_covariance": _floats(plan.covariance[:, 6:9, 6:9]),
        },
    )
    return doc


def follower_constants(model=None) -> dict:
    """The phase law of the skill that follows its partner (``simulate``'s ``timefree``:
    :class:`~compliant.policies.transport.PartnerPhase` at :data:`DT`, its chord span from
    ``model`` as simulate takes it), which indexes the same table by a phase instead of the
    clock. The skill's document adds the reference's force covariance (T, 3, 3) [N²]."""
    from compliant.policies.transport import PartnerPhase

    phase = PartnerPhase(DT) if model is None else PartnerPhase.from_model(model, DT)
    return {
        "push_scale": float(phase.push_scale),
        "rate_bounds": [float(v) for v in phase.rate_bounds],
        "chord_span": float(phase.chord_span),
        "speed_span": float(phase.SPEED_SPAN),
        "min_speed": float(phase.min_speed),
        "contact_force": float(phase.contact_force),
        "deadband_sigmas": float(phase.deadband_sigmas),
        "rate_time_constant": float(phase.rate_time_constant),
    }


# ----------------------------------------------------------------------------------- DMP
def dmp_skill(dmp: DMP) -> dict:
    """A DMP's weights and every constant of its integration (module notes)."""
    doc = _header(
        "dmp",
        dmp,
        {
            "y": "the demonstration's units (m for positions)",
            "duration": "s",
            "alpha": "1",
            "beta": "1",
            "gamma": "1",
            "weights": "the units of y",
        },
    )
    doc.update(
        dimension=int(dmp.n_dims),
        n_basis=int(dmp.n_basis),
        **_forcing_fields(dmp),
        y0=_floats(dmp.y0_),
        goal=_floats(dmp.goal_),
        duration=float(dmp.duration_),
        demo_range=_floats(dmp.demo_range_),
        scaling=str(dmp.scaling),
        amplitude_tol=float(dmp.amplitude_tol),
    )
    return doc


def _forcing_fields(dmp) -> dict:
    """The transformation system's gains, the phase and the forcing term's basis and weights,
    shared by both DMP kinds (in the documents' key order)."""
    return dict(
        alpha=float(dmp.alpha_),
        beta=float(dmp.beta_),
        gamma=float(dmp.gamma_),
        phase_end=float(dmp.phase_end),
        overlap=float(dmp.overlap),
        centres=_floats(dmp.centres_),
        widths=_floats(dmp.widths_),
        weights=_floats(dmp.weights_),
    )


def quaternion_dmp_skill(dmp: QuaternionDMP) -> dict:
    """An orientation DMP's formulation, weights and every constant of its tick."""
    dmp._check_fitted()
    doc = _header(
        "quaternion_dmp",
        dmp,
        {
            "quaternion": "unit, [w, x, y, z], base frame",
            "e0": "rad (rotation vector of goal ⊗ q0*)",
            "omega": "rad/s, base frame",
            "domega": "rad/s², base frame",
            "duration": "s",
            "weights": "rad",
        },
    )
    doc.update(
        formulation=str(dmp.formulation),
        n_basis=int(dmp.n_basis),
        **_forcing_fields(dmp),
        q0=_floats(dmp.q0_),
        goal=_floats(dmp.goal_),
        e0=_floats(dmp.e0_),
        duration=float(dmp.duration_),
        demo_range=_floats(dmp.demo_range_),
        scaling=str(dmp.scaling),
        amplitude_tol=float(dmp.amplitude_tol),
    )
    return doc


# ----------------------------------------------------------------------------- full pose
def pose_gmm_skill(gmm: GMM) -> dict:
    """A full-pose GMM on t → [x, q] as ``simulate`` runs it (kind ``pose_gmm``,
    ``docs/skill_schema.md``; :mod:`compliant.sim.pose_skill`).

    The mixture's marginal on [t, x, q] (``priors``, ``means`` (K, 8) in that order, tangent
    ``covariances`` (K, 7, 7) on [t, x, θ]: exact, a Gaussian's marginal is its sub-block), the
    constants of the manifold GMR (the Fréchet mean's iteration count and tolerance), the time
    span simulate plays, and both stiffness maps with the position σ range of that grid.
    """
    from compliant.models import riemannian
    from compliant.sim import pose_skill
    from compliant.sim.pose_tracking import ROTATIONAL_INERTIA

    it, xcols, qcols = pose_skill._layout(gmm)
    M = gmm.manifold_
    tan = M.tangent_index()
    qt = next(ts for a, ts in M.quaternion_blocks if a.start == qcols[0])
    tcols = [int(tan[it]), *(int(tan[c]) for c in xcols), *range(qt.start, qt.stop)]
    t0, t1 = pose_skill.time_span(gmm)
    steps = round((t1 - t0) / DT)
    t = t0 + DT * np.arange(steps + 1)
    _, cov = gmm.regress([it], xcols + qcols).predict(t[:, None])
    smap = StiffnessMap(*DEFAULT_STIFFNESS)
    rmap = pose_skill.RotationalStiffnessMap()
    _, sigma, _ = smap.decompose(0.5 * (cov + np.swapaxes(cov, 1, 2))[:, :3, :3])
    doc = _header(
        "pose_gmm",
        gmm,
        {
            "time": "s (the model's time: the arm's clock is t - time_span[0])",
            "position": "m (the arm's base frame)",
            "quaternion": "unit, [w, x, y, z], base frame",
            "tangent": "[t s, x m, θ rad]: θ the base-frame rotation vector at the mean",
            "stiffness": "N/m",
            "rotational_stiffness": "N m/rad",
            "sigma": "m (stiffness.sigma_range); rescaled units (stiffness.sigma_min, "
            "sigma_max); rad (rotational_stiffness)",
            "rotational_inertia": "kg m²",
        },
    )
    doc.update(
        dimension=3,
        layout=["t", "x_0", "x_1", "x_2", "quat_w", "quat_x", "quat_y", "quat_z"],
        priors=_floats(gmm.priors_),
        means=_floats(gmm.means_[:, [it, *xcols, *qcols]]),
        covariances=_floats(gmm.covariances_[:, np.array(tcols)[:, None], np.array(tcols)]),
        covariance_rule="total",
        frechet_mean={
            "max_iter": riemannian.MOMENT_ITER,
            "tol": riemannian.MOMENT_TOL,
            "series_below": 1e-8,
        },
        time_span=[t0, t1],
        dt=DT,
        steps=steps,
        stiffness={
            **_map_parameters(smap),
            "sigma_range": [float(sigma.min()), float(sigma.max())],
        },
        rotational_stiffness=_map_parameters(rmap),
        damping={
            "mass": 1.0,
            "rotational_inertia": ROTATIONAL_INERTIA,
            "wrists": {k: list(v) for k, v in pose_skill.WRISTS.items()},
        },
    )
    frames = (getattr(gmm, "info", None) or {}).get("frames")
    if frames is not None:
        doc["frames"] = frames
    return doc


def orientation_block(orientation) -> dict:
    """A SEDS (or LPV-DS) skill's learned tool orientation as ``run_seds_on_arm(...,
    orientation=gmm)`` runs it (:class:`~compliant.policies.seds_orientation.SedsOrientation`,
    ``docs/skill_schema.md``): the [x, q] mixture (``priors``, ``means`` (K, 7), tangent
    ``covariances`` (K, 6, 6) on [x, θ]), the manifold GMR's constants, the rotational map
    (Σ_q → K_R, not rescaled), and the damping D_R = 2√(K_R I_R) with the wrists' factors.

    ``orientation``: a GMM on [x, quat] or a SedsOrientation without controls (``hold``,
    ``rotational_stiffness``: those are not the learned skill)."""
    from compliant.models import riemannian
    from compliant.policies.seds_orientation import SedsOrientation
    from compliant.sim.pose_tracking import ROTATIONAL_INERTIA, WRISTS

    tool = orientation if isinstance(orientation, SedsOrientation) else None
    if tool is None:
        tool = SedsOrientation(orientation)
    elif tool.hold or tool.rotational_stiffness is not None:
        raise ValueError(
            "orientation: a SedsOrientation with a control (hold, rotational_stiffness) is not "
            "the learned skill; export its GMM"
        )
    gmm, cols = tool.gmm, tool.cols
    M = gmm.manifold_
    tan = M.tangent_index()
    qt = next(ts for a, ts in M.quaternion_blocks if a.start == cols[3])
    tcols = np.array([*(int(tan[c]) for c in cols[:3]), *range(qt.start, qt.stop)])
    return {
        "layout": ["x_0", "x_1", "x_2", "quat_w", "quat_x", "quat_y", "quat_z"],
        "units": {
            "position": "m (the arm's base frame)",
            "quaternion": "unit, [w, x, y, z], base frame",
            "tangent": "[x m, θ rad]: θ the base-frame rotation vector at the mean",
            "rotational_stiffness": "N m/rad (σ in rad)",
            "rotational_inertia": "kg m²",
        },
        "priors": _floats(gmm.priors_),
        "means": _floats(gmm.means_[:, cols]),
        "covariances": _floats(gmm.covariances_[:, tcols[:, None], tcols]),
        "covariance_rule": "total",
        "frechet_mean": {
            "max_iter": riemannian.MOMENT_ITER,
            "tol": riemannian.MOMENT_TOL,
            "series_below": 1e-8,
        },
        "evaluated_along": "the reference x_d(t) (not the measured flange)",
        "angular_velocity": "second-order differences in time of q̄(x_d(t)) at dt",
        "rotational_stiffness": _map_parameters(tool.rmap),
        "damping": {
            "rotational_inertia": ROTATIONAL_INERTIA,
            "wrists": {k: list(v) for k, v in WRISTS.items()},
            "rule": "D_R = 2 sqrt(K_R I_R); K_R and I_R by the arm's wrist (factor, I_R)",
        },
        "tank_floor": "rotational_stiffness.s_min × the wrist factor [N m/rad]",
    }


def pose_tpgmm_skill(tp: TPGMM, start=None, goal=None) -> dict:
    """A full-pose TP-GMM at given object poses: the ``pose_gmm`` document of its product (Eq. 1
    on the manifold) in those frames, with the frames it was taken in (``frames``).

    ``start``, ``goal``: transport :class:`~compliant.sim.transport.Pose` (``--start-pose``,
    ``--goal-pose``: x, y, yaw) or None for the first demonstration's frame."""
    from compliant.sim import pose_skill

    given = [None if p is None else [p.position[0], p.position[1], p.yaw] for p in (start, goal)]
    return pose_gmm_skill(pose_skill.tpgmm_product(tp, *given))


def _map_parameters(smap: StiffnessMap) -> dict:
    return {
        "s_min": float(smap.s_min),
        "s_max": float(smap.s_max),
        "sigma_min": float(smap.sigma_min),
        "sigma_max": float(smap.sigma_max),
        "k0": float(smap.k0),
        "sigma_centre": float(smap.sigma_centre),
        "centre_rule": str(smap.centre),
        "form": str(smap.form),
    }


# ---------------------------------------------------------------------------------- file
def write_skill(doc: dict, path: str | os.PathLike) -> int:
    """Write ``doc`` as JSON to ``path`` atomically; returns the size [bytes].

    Non-finite numbers are refused (``ValueError``): JSON has none, and a skill with one
    could not run.
    """
    try:
        text = json.dumps(doc, allow_nan=False, separators=(",", ":"))
    except ValueError as exc:
        raise ValueError(
            f"MODEL: the skill holds a non-finite number; nothing written ({exc})"
        ) from exc
    with atomic_open(path, "w", encoding="utf-8") as fh:
        fh.write(text)
        fh.write("\n")
    return len(text) + 1
