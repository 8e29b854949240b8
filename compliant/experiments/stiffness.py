"""State-dependent stiffness learned from the variability of demonstrations (report §2.4,
Fig. 3–5) and, on the simulated LWR4+, the arm half (Fig. 6–7; :mod:`.arm_stiffness`).

* Fig. 3: the stiffness eigenvalue ``s(σ)`` of Eq. 19–20 for several ``k0``, with the
  report's tanh centre and with the midpoint: the default continuous map
  (:class:`~compliant.gains.stiffness.StiffnessMap`) and, dashed, Eq. 19 as printed, which
  steps at both saturations. Every stiffness below uses the continuous map.
* Fig. 4: three synthetic planar demonstrations constrained at the start and at the end
  (:func:`compliant.data.synthetic.constrained_ends_2d`), SEDS with K = 3 (likelihood
  objective); the reproduced motion, its Σ̂_x (Eq. 16) and its stiffness (Eq. 17–20).
  ``fig4.stiffness_ends_over_middle`` is the smallest stiffness eigenvalue at the two ends of
  the reproduction (the smaller of the two) over that at its arc-length midpoint.
* Fig. 5: synthetic 3-D point-to-point demonstrations with high variability at the start and
  none at the goal (:func:`compliant.data.synthetic.point_to_point_3d`), SEDS with K = 2;
  the motion generated from the report's x(0) with δt = 0.01 s, the eigenvalues of Σ̂_x along
  it and the stiffness eigenvalues normalised to 1 (σ rescaled into [1, 4] along the motion,
  then Eq. 19 with s ∈ [0, 1], the report's procedure). ``fig5.stiffness_time_correlation``
  is Spearman's ρ between time and the smallest stiffness eigenvalue along the motion.

Stiffness of Fig. 4 uses ``s ∈ [50, 300]`` N/m with the same rescaling of σ into [1, 4]. The
Fig. 4 demonstrations are fitted with ``reg = 1e-4 m²`` (a 1 cm standard-deviation floor, the
positioning accuracy of a human teacher): with the default 1e-6 m² the components at the ends,
where the three paths coincide exactly, collapse onto lines that stretch along the path, and
the ends come out as compliant as the middle. Fig. 5 uses the default ``reg`` (1e-6 m²); with
1e-4 m² its goal component stretches along the path instead. Both sensitivities are
properties of the likelihood optimum of Eq. 15 on so few demonstrations, reported as found.

``model="lpvds"`` runs the same figures, claims and arm half on the LPV-DS of Figueroa &
Billard 2018 (:class:`~compliant.models.LPVDS`, the same K and variance floors): its position
GMM gives the Σ_x^k of Eq. 16, and its stability is that of V = (x − x*)ᵀP(x − x*), checked by
the eigenvalues of A_kᵀP + P A_k (``max_eig_lyapunov``).
"""

from __future__ import annotations

import numpy as np
from scipy.stats import spearmanr

from compliant.checks import check_choice
from compliant.data.synthetic import (
    POINT_TO_POINT_START,
    constrained_ends_2d,
    point_to_point_3d,
)
from compliant.experiments.arm_stiffness import (
    arm_claims,
    arm_summary,
    run_stiffness_on_arm,
    tank_claim,
)
from compliant.gains.stiffness import StiffnessMap
from compliant.models.lpvds import LPVDS
from compliant.models.seds import SEDS
from compliant.policies.stiffness import arm_stiffness_map, fit_seds
from compliant.results import Claim, ExperimentResult

#: Variance floors of the fits [m²] (see the module docstring).
REG_FIG4 = 1e-4
REG_FIG5 = 1e-6
DT = 0.01  # s
FIG3_K0 = (50.0, 100.0, 200.0, 400.0, 1000.0)
FIG4_MIN_RATIO = 2.0
FIG5_MIN_CORRELATION = 0.8
#: The stable dynamical systems the experiment learns (``model=``).
MODELS = ("seds", "lpvds")


def _fit(model: str, demos, k: int, max_iter: int, random_state, reg: float):
    """SEDS (likelihood objective, :func:`~compliant.policies.stiffness.fit_seds`) or LPV-DS
    with K components and the variance floor ``reg`` [m²].

    LPV-DS's gate is EM's, like SEDS's (``min_variance_ratio=0``): the figures are read from
    the responsibilities that blend the Σ_x^k (Eq. 16), and the dilated gate of the LASA
    benchmark blurs that blend (Fig. 5's ρ falls from 0.93 to 0.77 at ``--quick``, seed 0)."""
    if model == "seds":
        return fit_seds(demos, k, max_iter, random_state, reg)
    X, lengths = demos.stack(["x"])
    dX, _ = demos.stack(["dx"])
    return LPVDS(n_components=k, reg=reg, min_variance_ratio=0.0, random_state=random_state).fit(
        X, dX, lengths
    )


def _stability(ds) -> dict:
    """The largest eigenvalue of A_k + A_kᵀ (SEDS) or of A_kᵀP + P A_k (LPV-DS) [1/s], and
    SEDS's optimiser iterations."""
    if isinstance(ds, LPVDS):
        return {"max_eig_lyapunov": float(ds.lyapunov_eigenvalues_.max())}
    eig_sym = np.linalg.eigvalsh(ds.A_ + np.swapaxes(ds.A_, 1, 2)).max()
    return {"max_eig_sym_A": float(eig_sym), "n_iter": ds.n_iter_}


def _reproduce(ds: SEDS, x0, n_steps: int) -> np.ndarray:
    return ds.simulate(np.asarray(x0)[None, :], dt=DT, n_steps=n_steps)[0]


def _fig3() -> dict:
    """s(σ) of the default (continuous) map and of Eq. 19 as printed, per centre and k0."""
    sigma = np.linspace(0.0, 5.0, 501)
    curves, printed = {}, {}
    for centre in ("report", "midpoint"):
        curves[centre], printed[centre] = {}, {}
        for k0 in FIG3_K0:
            for form, out in (("continuous", curves), ("report", printed)):
                smap = StiffnessMap(50, 300, 1, 4, k0=k0, centre=centre, form=form)
                out[centre][float(k0)] = smap.eigenvalues(sigma)
    return {"sigma": sigma, "curves": curves, "printed": printed, "s_min": 50.0, "s_max": 300.0}


def _fig4(quick: bool, random_state, demos=None, model: str = "seds") -> tuple[dict, dict]:
    """Fig. 4 on ``demos`` (default :func:`constrained_ends_2d`): fit, reproduce from the
    mean start, stiffness along the reproduction, ends / middle ratio."""
    demos = constrained_ends_2d(random_state=random_state) if demos is None else demos
    ds = _fit(model, demos, 3, 200 if quick else 500, random_state, REG_FIG4)
    x0 = np.mean([d.x[0] for d in demos], axis=0)
    traj = _reproduce(ds, x0, 2000)
    cov = ds.position_covariance(traj)
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(traj, axis=0), axis=1))])
    mid = int(np.argmin(np.abs(arc - arc[-1] / 2)))
    ratios, stiff = {}, {}
    for centre in ("report", "midpoint"):
        smap = StiffnessMap(50.0, 300.0, 1.0, 4.0, centre=centre)
        K = smap(cov, rescale=True)
        s_low = np.linalg.eigvalsh(K)[:, 0]
        ratios[centre] = float(min(s_low[0], s_low[-1]) / s_low[mid])
        stiff[centre] = K
    metrics = {
        "stiffness_ends_over_middle": ratios["report"],
        "stiffness_ends_over_middle_midpoint_centre": ratios["midpoint"],
        "component_sigma_max": np.sqrt(np.linalg.eigvalsh(ds.position_covariances_)[:, -1]),
        "target_error_m": float(np.linalg.norm(traj[-1] - ds.target_)),
        **_stability(ds),
    }
    data = {
        "demos": [d.x for d in demos],
        "model": ds,
        "trajectory": traj,
        "covariance": cov,
        "stiffness": stiff["report"],
        "middle_index": mid,
    }
    return metrics, data


def _fig5(
    quick: bool, random_state, demos=None, start=POINT_TO_POINT_START, model: str = "seds"
) -> tuple[dict, dict]:
    """Fig. 5 on ``demos`` (default :func:`point_to_point_3d`): fit, reproduce from
    ``start``, normalised stiffness along the motion, ρ(time, smallest eigenvalue)."""
    demos = point_to_point_3d(random_state=random_state) if demos is None else demos
    ds = _fit(model, demos, 2, 200 if quick else 500, random_state, REG_FIG5)
    traj = _reproduce(ds, start, 3000)
    t = DT * np.arange(len(traj))
    cov = ds.position_covariance(traj)
    smap = StiffnessMap(0.0, 1.0, 1.0, 4.0)
    _, sigma, s = smap.decompose(cov, rescale=True)
    rho = float(spearmanr(t, s.min(axis=1)).statistic)
    metrics = {
        "stiffness_time_correlation": rho,
        "covariance_eigenvalues_start": sigma[0] ** 2,
        "covariance_eigenvalues_end": sigma[-1] ** 2,
        "target_error_m": float(np.linalg.norm(traj[-1] - ds.target_)),
        **_stability(ds),
        "duration_s": float(t[-1]),
    }
    data = {
        "demos": [d.x for d in demos],
        "model": ds,
        "trajectory": traj,
        "t": t,
        "covariance_eigenvalues": sigma**2,
        "stiffness_eigenvalues": s,
    }
    return metrics, data


def fig4_claim(m4: dict) -> Claim:
    """Fig. 4's finding on the metrics of :func:`_fig4`: stiffer at the constrained ends.

    Demonstrations whose spread is the same everywhere fail it (tested).
    """
    return Claim(
        f"Fig. 4: stiffer at the constrained ends than in the middle (smallest stiffness "
        f"eigenvalue, ends / middle ≥ {FIG4_MIN_RATIO:g})",
        f"{m4['stiffness_ends_over_middle']:.2f} (midpoint centre "
        f"{m4['stiffness_ends_over_middle_midpoint_centre']:.2f})",
        bool(m4["stiffness_ends_over_middle"] >= FIG4_MIN_RATIO),
    )


def fig5_claim(m5: dict) -> Claim:
    """Fig. 5's finding on the metrics of :func:`_fig5`: the stiffness grows along the motion.

    Demonstrations whose spread grows towards the goal fail it (tested).
    """
    return Claim(
        f"Fig. 5: stiffness grows as the motion converges (Spearman ρ of time and the "
        f"smallest stiffness eigenvalue ≥ {FIG5_MIN_CORRELATION:g})",
        f"{m5['stiffness_time_correlation']:.3f}",
        bool(m5["stiffness_time_correlation"] >= FIG5_MIN_CORRELATION),
    )


def learning_check(m4: dict, m5: dict) -> Claim:
    """A check, not a finding: SEDS is stable by construction (A_k + A_kᵀ ≺ 0, Eq. 15), and
    LPV-DS by its checked LMIs (A_kᵀP + P A_k ≺ 0), so their reproductions converge to the
    target; this confirms the code keeps that promise."""
    key, text = (
        ("max_eig_sym_A", "A_k + A_kᵀ")
        if "max_eig_sym_A" in m4
        else ("max_eig_lyapunov", "A_kᵀP + P A_k")
    )
    top = max(m4[key], m5[key])
    return Claim(
        f"Fig. 4–5: the learned systems are stable (max eig({text}) < 0) and their "
        "reproductions end within 1 mm of the target",
        f"max eig({text}) {top:.3g} 1/s; target "
        f"errors {m4['target_error_m']:.1e} m, {m5['target_error_m']:.1e} m",
        bool(top < 0 and m4["target_error_m"] < 1e-3 and m5["target_error_m"] < 1e-3),
    )


def run_stiffness(
    quick: bool = False, random_state: int = 0, tank: bool = False, model: str = "seds"
) -> ExperimentResult:
    """The learning half of report §2.4: Fig. 3, 4 and 5 analogues (module docstring).

    Parameters
    ----------
    quick : bool
        Fewer optimiser iterations (200 instead of 500).
    random_state : int
        Seed of the synthetic data and of the fits.
    tank : bool
        The arm's variable stiffness pays every change from an energy tank in the runs the
        claims are judged on (:func:`run_stiffness_on_arm`); the other setting is run too.
    model : {"seds", "lpvds"}
        The stable dynamical system learned (module docstring).

    Returns
    -------
    ExperimentResult
        ``name="stiffness"``; metrics ``fig4.stiffness_ends_over_middle``,
        ``fig5.stiffness_time_correlation`` and more; data for ``compliant.plots.stiffness``.
    """
    model = check_choice("model", model, MODELS)
    m4, d4 = _fig4(quick, random_state, model=model)
    m5, d5 = _fig5(quick, random_state, model=model)
    metrics = {"fig4": m4, "fig5": m5, "fig3": {"k0": list(FIG3_K0)}, "quick": bool(quick)}
    metrics["model"] = model
    claims = [fig4_claim(m4), fig5_claim(m5)]
    checks = [learning_check(m4, m5)]
    learned = (
        "SEDS (likelihood objective, Eq. 15)"
        if model == "seds"
        else "LPV-DS (Figueroa & Billard 2018: position GMM, P by a convex program, A_k by an SDP)"
    )
    summary = (
        f"{learned} learned from synthetic demonstrations; Σ̂_x of "
        "Eq. 16 along the reproduced motion mapped to stiffness by Eq. 17–20 (report's tanh "
        "centre (σ_max − σ_min)/2; the midpoint is reported too) with σ rescaled into [1, 4] "
        "along the motion. Fig. 4: three planar paths constrained at both ends, K = 3 — the "
        "robot is stiff at the ends and compliant in the middle. Fig. 5: a 3-D point-to-point "
        "motion, variable at the start and converging at the goal, K = 2 — the stiffness "
        "eigenvalues grow along the motion. Fig. 3: s(σ) for several k0."
        + (" Quick run: 200 optimiser iterations." if quick and model == "seds" else "")
    )
    data = {"fig3": _fig3(), "fig4": d4, "fig5": d5}
    # The arm half (report §2.3–2.4, Fig. 6–7): the Fig. 5 model drives the simulated LWR4+.
    m_arm, d_arm = run_stiffness_on_arm(d5["model"], arm_stiffness_map(), quick, tank=tank)
    metrics.update(m_arm)
    claims += [*arm_claims(m_arm), tank_claim(m_arm["passivity"]["check"])]
    data["arm"] = d_arm
    summary += " " + arm_summary(m_arm)
    return ExperimentResult(
        "stiffness", metrics, claims=claims, checks=checks, data=data, summary=summary
    )
