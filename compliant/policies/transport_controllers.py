"""A user's TP-GMM transport skill (report §1) made ready for the arm: the plan for new object
poses and the controllers that follow it tick by tick.

:func:`transport_plan` adapts the model to the poses (Eq. 1, :func:`~.transport.reference`)
and plans its minimal-intervention gains (Eq. 2–9) with the transport experiment's settings;
:func:`partner_follower` and :func:`tanked_transport` make the controllers run on that plan —
indexed by the clock or by the partner's phase, with or without an energy tank. The runs
themselves are :mod:`compliant.sim.tpgmm_on_arm`'s.
"""

from __future__ import annotations


def transport_plan(model, scene, start, goal):
    """ζ̄_t on the scene's grid, the minimal-intervention plan (the transport experiment's
    settings) and the record of its input weights.

    Parameters
    ----------
    model : TPGMM
        On [t, x, ẋ, f] in the initial and target frames.
    scene : TransportScene
        Its time grid ``times`` [s] and step ``dt`` [s].
    start, goal : Pose
        The object's initial and target poses.

    Returns
    -------
    zeta_bar : ndarray, shape (T, 9)
        The reference [x, ẋ, f] per step of the grid.
    plan : MIPlan
        K^P, K^V and u_ff per step.
    inputs : dict
        Rᵛ (``r_v``) and where it came from (``source``): the demonstrations' peaks that
        ``fit tpgmm`` recorded, or the reference for an older file.
    """
    from compliant.gains.minimal_intervention import (
        REPORT_R,
        MinimalIntervention,
        force_input_weight,
    )
    from compliant.policies.transport import MI_FLOORS, reference

    zeta_bar, cov = reference(model, scene, start, goal)
    r = REPORT_R
    inputs = dict((getattr(model, "info", None) or {}).get("force_input_weight") or {})
    if "r_v" in inputs:
        inputs["source"] = "the demonstrations (recorded by fit tpgmm)"
    else:  # an older model file: the reference is the demonstrations' mean
        inputs = {**force_input_weight(r, [scene.times], [zeta_bar[:, 3:6]], [zeta_bar[:, 6:9]])[1]}
        inputs["source"] = "the reference (the model file records no demonstration peaks)"
    planner = MinimalIntervention(
        dim=3, r=r, r_v=float(inputs["r_v"]), reg=MI_FLOORS, couple_force=False
    )
    return zeta_bar, planner.plan(zeta_bar, cov, scene.dt), inputs


def partner_follower(plan, dt: float, model=None):
    """The controller of the skill that follows its partner: ``plan`` indexed by a
    :class:`~compliant.policies.transport.PartnerPhase` of tick ``dt`` [s] instead of the
    clock (:func:`~compliant.policies.transport.partner_controller`); its chord span from
    ``model`` (:meth:`PartnerPhase.from_model`) when given."""
    from compliant.policies.transport import PartnerPhase, partner_controller

    phase = PartnerPhase(dt) if model is None else PartnerPhase.from_model(model, dt)
    return partner_controller(plan, phase)


def tanked_transport(dt: float, follow: bool, model=None):
    """``make(plan)`` of a transport controller whose element is paid from a tank
    (:class:`~compliant.policies.transport.MIElement`): time-driven or, with
    ``follow``, indexed by the partner's phase (its chord span from ``model``)."""
    from compliant.policies.transport import MIElement, PartnerPhase, mi_tank

    def make(plan):
        phase = None
        if follow:
            phase = PartnerPhase(dt) if model is None else PartnerPhase.from_model(model, dt)
        return MIElement(plan, dt, mi_tank(plan, dt), phase)

    return make
