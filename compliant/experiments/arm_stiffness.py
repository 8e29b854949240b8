"""State-dependent stiffness on the simulated KUKA LWR4+ (report §2.4, Fig. 6–7): the arm half.

The SEDS model (K = 2) and the stiffness map of the point-to-point demonstrations (Fig. 5)
drive the flange of :meth:`compliant.sim.MujocoArm.lwr4` from the report's x(0) =
[−0.56, −0.42, 0.22] m to g = [−0.6, 0.18, 0.25] m at constant orientation (tool down), at
1 kHz. The arm's base frame is the report's: the home keyframe puts the flange at x(0)
(to < 1 µm), so no transform is applied.

One control step at t_i = i δt, δt = 1 ms:

1. the reference: ``ẋ_d = f(x_d)`` (SEDS, Eq. 13) and ``x_d ← x_d + δt ẋ_d`` (explicit Euler
   from x(0), the same integration as :meth:`SEDS.simulate` with ``dt = 1e-3``); x_d does not
   depend on the arm, so the variable and the constant arm follow the same reference;
2. the stiffness at the **measured** flange position x (state-dependent, "given the current
   robot position x", §2.2): Σ̂_x(x) (Eq. 16), its standard deviations σ rescaled into
   [σ_min, σ_max] = [1, 4] by the affine map that sends the smallest and the largest σ along
   the reference to 1 and 4 (the Fig. 5d procedure, frozen once so that K is a function of
   the position alone), Eq. 19–20 with s ∈ [50, 300] N/m, ``K = E S Eᵀ`` (Eq. 18);
3. the damping with K's eigenvectors and eigenvalues ``d = 2√s`` (§2.3,
   :meth:`StiffnessMap.damping`), the report's rule as printed: numerically the critical
   damping of a **1 kg** mass, in N s/m for s in N/m. It is not normalised by the arm's
   Cartesian inertia (about 2 kg along x and y at x(0), 4.4 kg along z), so the flange is
   under-damped (damping ratio ≈ 1/√m ≈ 0.5–0.7); both arms use the same rule;
4. the law ``τ = Jᵀ F + n(q, q̇)`` (Eq. 21–22) with ``F = K (x_d − x) + D (ẋ_d − ẋ)`` by
   :class:`compliant.control.CartesianImpedance` (constant orientation R_d = TOOL_DOWN held by
   its rotational impedance, dynamically consistent null-space posture towards home);
5. one 1 ms physics step of the arm.

The constant arm uses ``K = diag(300, 300, 300)`` N/m and ``D = 2√300 I`` N s/m (same rule).

Metrics (``metrics.json`` of the ``stiffness`` experiment):

* ``variable.final_error_m``, ``constant.final_error_m``: ``|x(T) − g|`` at the end of the
  run (T = 10 s, 8 s with ``quick``);
* ``*.tracking_error_rms_m``: RMS over the run of ``|x(t) − x_d(t)|``;
* ``collision.*``: runs with ``f = [20, 0, 0]`` N at the flange for 5 ms from t = 0.5 s.
  ``peak_deviation_m`` is the largest ``|x_imp(t) − x_free(t)|`` from the start of the impulse
  on, measured against the same arm's **run without impulse** (so the tracking error the
  two arms have anyway is not counted); ``peak_acceleration_mps2`` is the largest
  ``|a_imp(t) − a_free(t)|`` of the flange's linear acceleration **after the impulse has
  ended** (t ≥ 0.505 s): the arm's reaction. During the push itself the acceleration is
  ≈ f / (Cartesian mass) for any stiffness; it is reported as
  ``peak_acceleration_during_impulse_mps2``. Accelerations are second differences of the
  flange positions logged every step (exact for the joints under MuJoCo's semi-implicit
  Euler integrator). The deviation from the reference is ``peak_deviation_from_reference_m``.
* ``safety.limb``: the skill meets a human-limb stand-in (a forearm: ISO/TS 15066's lower
  arm and wrist, its spring and mass) on its path, with the constant arm, the variable one
  and the variable one through an energy tank; per run the contact against the region's
  limits, the approach speed, the arm's effective mass and v_max
  (:mod:`compliant.sim.limb_scene`). Measurements only: no claim uses them.
* ``safety.push``: the Fig. 7 push read as a person's hand pushing the flange (ISO/TS 15066
  hand and fingers, transient): a prescribed 20 N for 5 ms, not a measured force, so its
  ratio to the limit (0.07) holds by construction; it is in the contacts table for
  completeness.
* ``passivity``: the variable arm's translational impedance element (spring K(x) and damper
  D(x) between the flange and the DS reference) run without and with an energy tank
  (``reproduce --tank`` picks which the claims use): per run its energy excess (the largest
  energy it created over any interval, :func:`~compliant.gains.passivity.largest_rise`, 0 when
  passive), the tracking error's RMS and the tank's record; the Kronander–Billard fraction
  of the free run's K(t), D(t) with M the largest Cartesian inertia along it; and ``check``,
  the closed-loop measurement of :func:`compliant.sim.passivity.designed_check` (the designed
  stiffness rise and random schedules at a fixed set point, with and without the tank),
  which the experiment's tank claim reads (:func:`tank_claim`).
  ``constant.energy_excess_J`` is the constant arm's, for comparison.
* ``control_us_per_step``: wall-clock time of one whole loop step (reference query, Σ̂_x,
  stiffness and damping, control law, physics) of the variable-stiffness runs, the fastest
  of 250-step windows (the least disturbed, as in ``benchmarks/bench_arm_loop.py``);
  ``arm.control_us_per_step_mean`` is the plain average. ``realtime_factor = 1 ms /
  control_us_per_step``.

The per-step queries of SEDS and the stiffness map go through
:class:`compliant.policies.stiffness.StiffnessPolicy` (with the Fig. 5 model, the map and the
reference of :mod:`compliant.policies.stiffness`); this module runs the arm and scores it.
"""

from __future__ import annotations

import time

import numpy as np

from compliant.checks import check_positive
from compliant.control import CartesianImpedance
from compliant.data.synthetic import POINT_TO_POINT_GOAL, POINT_TO_POINT_START
from compliant.gains.passivity import (
    impedance_energy_excess,
    kronander_billard,
    largest_rise,
    passivity_run,
)
from compliant.gains.stiffness import StiffnessMap
from compliant.models.seds import SEDS
from compliant.policies.stiffness import (
    StiffnessImpedance,
    StiffnessPolicy,
    acceleration,
    reference_trajectory,
)
from compliant.results import Claim, void_claims
from compliant.safety import assess_contacts, largest_inertia
from compliant.sim.failure import DEFAULT_LIMITS, FailureLimits, failure_reasons

K_CONSTANT = 300.0  # N/m, the comparison K = diag(300, 300, 300)

FRAME = "flange"
IMPULSE_FORCE = np.array([20.0, 0.0, 0.0])  # N, base frame
IMPULSE_START = 0.5  # s
IMPULSE_DURATION = 0.005  # s
DURATION, DURATION_QUICK = 10.0, 8.0  # s of simulated time per run
TIMING_WINDOW = 250  # steps
GOAL_TOLERANCE = 0.005  # m, the expected outcome "within 5 mm"


# -------------------------------------------------------------------------- the runs
def _controller(arm) -> CartesianImpedance:
    """Eq. 21–22 at the flange, orientation held at TOOL_DOWN, posture at home."""
    from compliant.sim.arm import TOOL_DOWN

    return CartesianImpedance(arm, frame=FRAME, orientation=TOOL_DOWN, posture=arm.home)


def _run(
    arm,
    policy: StiffnessPolicy,
    n_steps: int,
    constant=None,
    impulse: bool = False,
    limits: FailureLimits = DEFAULT_LIMITS,
    tank_floor: float | None = None,
):
    """One run from home at rest; flange positions, the reference, timing windows, why the
    run failed (``failure``: the arm's :meth:`~compliant.sim.MujocoArm.failure_reasons` plus
    the flange's largest distance from the reference, by ``limits``), and the translational
    impedance element's energy excess (``energy_excess``, (T + 1,) [J],
    :func:`~compliant.gains.passivity.impedance_energy_excess`).

    Parameters
    ----------
    constant : (K, D), optional
        Gains [N/m, N s/m] used instead of the policy's stiffness (the reference still comes
        from the policy).
    impulse : bool
        Push the flange with IMPULSE_FORCE for IMPULSE_DURATION from IMPULSE_START.
    tank_floor : float, optional
        Pay every stiffness change, and the Coriolis compensation, from an energy tank
        (:class:`~compliant.control.energy_tank.TankedImpedance`, ``coriolis="tank"``; bounds
        0.01 J and 1 J, starting at 0.01 J) that falls back to ``tank_floor`` I [N/m].
    """
    arm.reset()
    ctrl = _controller(arm)
    if tank_floor is not None:
        from compliant.control.energy_tank import EnergyTank, TankedImpedance

        ctrl = TankedImpedance(ctrl, EnergyTank(tank_floor, dt=arm.dt), coriolis="tank")
    dt = arm.dt
    i_imp = round(IMPULSE_START / dt) if impulse else -1
    # The whole tick (reference, K and D at the measured x, the law) in one call; its record
    # row (x, x_d, ẋ_d, the applied K and D, the wrench, q) is copied as one array.
    tick = StiffnessImpedance(policy, ctrl, POINT_TO_POINT_START, gains=constant)
    rows = np.empty((n_steps, tick.row.size))
    T = np.zeros(n_steps + 1)  # the tank's energy after each tick [J]
    tank = getattr(ctrl, "tank", None)
    windows = []
    torque, step = tick.torque, arm.step
    tic = time.perf_counter()
    for i in range(n_steps):
        if i == i_imp:
            arm.apply_wrench(FRAME, IMPULSE_FORCE, IMPULSE_DURATION)
        step(torque(arm.q, arm.qd))
        rows[i] = tick.row
        if tank is not None:
            # What the tank paid for the Coriolis term left the element through the arm:
            # counted as stored here, it is the element's work (E then includes it).
            T[i] = tank.energy + tank.energy_extra
        if (i + 1) % TIMING_WINDOW == 0:
            toc = time.perf_counter()
            windows.append((toc - tic) / TIMING_WINDOW)
            tic = toc
    cols = tick.fields(rows)
    X = np.vstack([cols["x"], arm.forward_kinematics(arm.q, FRAME)[0]])
    Xd = np.vstack([cols["x_d"], tick.x_d])
    Q = np.vstack([cols["q"], arm.q])  # for the optional video
    F = cols["F"][:, :3]  # the element's force [N] and the K it applied [N/m]
    K_applied = np.concatenate([cols["K"], cols["K"][-1:]])
    T[n_steps] = T[n_steps - 1]
    report = arm.report()
    failure = arm.failure_reasons(limits)
    deviation = float(np.linalg.norm(X - Xd, axis=1).max())
    failure += ["the flange " + r for r in failure_reasons(limits, deviation_m=deviation)]
    if ctrl.n_refused:
        failure.append(f"the controller refused {ctrl.n_refused} non-finite commands")
    excess = impedance_energy_excess(X - Xd, F, K_applied, T if tank is not None else None)
    return {
        "x": X,
        "x_d": Xd,
        "q": Q,
        "energy_excess": excess,
        "tank": None if tank is None else tank.record(),
        "windows": np.array(windows),
        "saturated_steps": int(report["saturated_steps"]),
        "refused_commands": int(report["refused_commands"] + ctrl.n_refused),
        "failure": failure,
    }


def run_stiffness_on_arm(
    seds: SEDS,
    smap: StiffnessMap,
    quick: bool = False,
    constant_stiffness: float = K_CONSTANT,
    limits: FailureLimits = DEFAULT_LIMITS,
    tank: bool = False,
):
    """Report §2.4 on the LWR4+: variable vs constant stiffness, free and with a collision.

    Parameters
    ----------
    seds : SEDS
        The fitted Fig. 5 model (3-D, metres), e.g.
        :func:`compliant.policies.stiffness.point_to_point_model` or
        ``run_stiffness(...).data["fig5"]["model"]``.
    smap : StiffnessMap
        Eq. 19–20 with σ in rescaled units (module docstring), e.g.
        :func:`compliant.policies.stiffness.arm_stiffness_map`.
    quick : bool
        Runs of 8 s instead of 10 s of simulated time.
    constant_stiffness : float
        Stiffness of the constant arm [N/m] (the report's 300; the tests give it others to
        show the claims failing).
    limits : FailureLimits
        When a run counts as failed (:mod:`compliant.sim.failure`).
    tank : bool
        The variable arm's runs that the claims and figures use pay every stiffness change
        (and the Coriolis compensation) from an energy tank with the floor ``s_min`` I of the
        map. The variable arm is run with the other setting too, for ``passivity``.

    Returns
    -------
    metrics : dict
        JSON-serialisable: ``variable`` and ``constant`` (``final_error_m``,
        ``tracking_error_rms_m``, ..., ``diverged`` and ``failure``: why that arm's free or
        pushed run failed), ``collision.variable`` and ``collision.constant``
        (``peak_deviation_m``, ``peak_acceleration_mps2``, ...), ``diverged`` (any run
        failed), ``control_us_per_step``, ``realtime_factor``, ``arm`` (settings and
        timing details) and ``safety.limb``
        (:func:`compliant.sim.limb_scene.limb_safety`). Definitions in the module docstring.
    data : dict
        For :func:`compliant.plots.arm_stiffness.figures`: ``t`` (T,) [s]; ``x_d`` (T, 3) [m];
        ``goal`` (3,) [m]; ``impulse`` (start, end) [s]; ``impulse_force`` (3,) [N];
        ``stiffness_eigenvalues`` (T, 3) [N/m] of the variable arm's K along its free run;
        and per arm, ``"variable"`` and ``"constant"``: ``x``, ``x_impulse`` (T, 3) [m] of the
        free and the impulse run, ``a``, ``a_impulse`` (T, 3) [m/s²], ``tracking_error`` (T,)
        [m].
    """
    from compliant.sim import MujocoArm  # the simulator is loaded only when the arm runs

    arm = MujocoArm.lwr4()
    dt = arm.dt
    n_steps = round((DURATION_QUICK if quick else DURATION) / dt)
    reference = reference_trajectory(seds, POINT_TO_POINT_START, dt, n_steps)
    policy = StiffnessPolicy.calibrate(seds, smap, reference)
    K_c = check_positive("constant_stiffness", constant_stiffness) * np.eye(3)
    constant = (K_c, smap.damping(K_c))
    goal = np.asarray(POINT_TO_POINT_GOAL, dtype=float)

    runs, other = {}, {}
    for name, gains in (("variable", None), ("constant", constant)):
        floor = smap.s_min if tank and gains is None else None
        runs[name] = {
            "free": _run(arm, policy, n_steps, gains, limits=limits, tank_floor=floor),
            "impulse": _run(
                arm, policy, n_steps, gains, impulse=True, limits=limits, tank_floor=floor
            ),
        }
    floor = None if tank else smap.s_min
    other = {
        "free": _run(arm, policy, n_steps, None, limits=limits, tank_floor=floor),
        "impulse": _run(arm, policy, n_steps, None, impulse=True, limits=limits, tank_floor=floor),
    }

    t = dt * np.arange(n_steps + 1)
    i0 = round(IMPULSE_START / dt)
    i1 = i0 + round(IMPULSE_DURATION / dt)  # first step without the push
    x_d = runs["variable"]["free"]["x_d"]  # the loop's own reference, the same in every run
    metrics: dict = {"collision": {}}
    data: dict = {
        "t": t,
        "x_d": x_d,
        "goal": goal,
        "impulse": (IMPULSE_START, IMPULSE_START + IMPULSE_DURATION),
        "impulse_force": IMPULSE_FORCE.copy(),
    }
    for name, r in runs.items():
        free, imp = r["free"], r["impulse"]
        err = np.linalg.norm(free["x"] - x_d, axis=1)
        a_free, a_imp = acceleration(free["x"], dt), acceleration(imp["x"], dt)
        dev = np.linalg.norm(imp["x"] - free["x"], axis=1)
        da = np.linalg.norm(a_imp - a_free, axis=1)
        metrics[name] = {
            "final_error_m": float(np.linalg.norm(free["x"][-1] - goal)),
            "final_tracking_error_m": float(err[-1]),
            "tracking_error_rms_m": float(np.sqrt(np.mean(err**2))),
            "tracking_error_max_m": float(err.max()),
            "saturated_steps": free["saturated_steps"] + imp["saturated_steps"],
            "refused_commands": free["refused_commands"] + imp["refused_commands"],
            "failure": [f"free run: {r}" for r in free["failure"]]
            + [f"pushed run: {r}" for r in imp["failure"]],
        }
        metrics[name]["diverged"] = bool(metrics[name]["failure"])
        metrics["collision"][name] = {
            "peak_deviation_m": float(dev[i0:].max()),
            "peak_deviation_time_s": float(t[i0 + int(np.argmax(dev[i0:]))]),
            "peak_deviation_from_reference_m": float(
                np.linalg.norm(imp["x"][i0:] - x_d[i0:], axis=1).max()
            ),
            "peak_acceleration_mps2": float(da[i1:].max()),
            "peak_acceleration_during_impulse_mps2": float(da[i0:i1].max()),
            "final_error_m": float(np.linalg.norm(imp["x"][-1] - goal)),
        }
        data[name] = {
            "x": free["x"],
            "q_impulse": imp["q"],
            "x_impulse": imp["x"],
            "a": a_free,
            "a_impulse": a_imp,
            "tracking_error": err,
        }
    # K along the variable arm's free run, recomputed through the public methods.
    _, K_var, _ = policy.batch(x_d, runs["variable"]["free"]["x"])
    s = np.linalg.eigvalsh(K_var)
    data["stiffness_eigenvalues"] = s
    metrics["variable"]["stiffness_eigenvalue_range_N_per_m"] = [float(s.min()), float(s.max())]

    windows = np.concatenate([runs["variable"][k]["windows"] for k in ("free", "impulse")])
    per_step = float(windows.min())
    metrics["diverged"] = metrics["variable"]["diverged"] or metrics["constant"]["diverged"]
    metrics["control_us_per_step"] = per_step * 1e6
    metrics["realtime_factor"] = dt / per_step
    metrics["arm"] = {
        "control_us_per_step_mean": float(windows.mean()) * 1e6,
        "duration_s": float(t[-1]),
        "dt_s": dt,
        "sigma_range_m": list(policy.sigma_range),
        "stiffness_map": repr(smap),
        "constant_stiffness_N_per_m": float(constant_stiffness),
        "reference_vs_seds_predict_max_m": float(np.abs(x_d - reference).max()),
    }
    metrics["passivity"] = _passivity(arm, runs["variable"], other, tank, x_d, policy, dt)
    from compliant.sim.passivity import designed_check

    metrics["passivity"]["check"] = designed_check(arm)
    metrics["constant"]["energy_excess_J"] = largest_rise(runs["constant"]["free"]["energy_excess"])
    # New measurements, no claim: the skill against a human-limb stand-in (ISO/TS 15066), and
    # the Fig. 7 push as a person's hand pushing the flange (a prescribed force, not measured).
    from compliant.sim.limb_scene import limb_safety

    push = np.zeros(n_steps + 1)
    push[i0:i1] = np.linalg.norm(IMPULSE_FORCE)
    (record,) = assess_contacts(t, push, "hand_fingers")
    metrics["safety"] = {
        "limb": limb_safety(policy, reference, constant, smap.s_min, limits=limits),
        "push": record.as_dict() | {"prescribed": True},
    }
    return metrics, data


def _passivity(arm, claimed: dict, other: dict, tank: bool, x_d, policy, dt) -> dict:
    """``metrics["passivity"]``: the variable arm's translational impedance element with and
    without the tank (free and pushed runs), and the Kronander–Billard certificate of the
    schedule K(t), D(t) of the free run without the tank with the largest Cartesian inertia
    along it as M (the certificate is for that impedance model, not the arm)."""
    with_tank, without = (claimed, other) if tank else (other, claimed)
    free = without["free"]
    _, K, D = policy.batch(x_d, free["x"])
    q = free["q"][:: max(1, len(free["q"]) // 200)]
    mass = max(largest_inertia(arm.jacobian(qi, FRAME)[:3], arm.mass_matrix(qi)) for qi in q)
    certificate = kronander_billard(K, D, dt, mass=mass)
    out = {
        "tank": bool(tank),
        "element": "the flange's translational impedance K(x), D(x) between x and the DS "
        "reference x_d (the tank also pays the Coriolis compensation, counted as the "
        "element's work); tracking error |x − x_d|",
        "runs": {},
        "kronander_billard_mass_kg": mass,
    }
    for name, key in (("variable", "free"), ("variable, pushed", "impulse")):
        a, b = without[key], with_tank[key]
        rms = [float(np.sqrt(np.mean(np.sum((r["x"] - r["x_d"]) ** 2, axis=1)))) for r in (a, b)]
        out["runs"][name] = passivity_run(
            {
                "energy_excess_J": largest_rise(a["energy_excess"]),
                "tracking_error_rms_m": rms[0],
                "diverged": bool(a["failure"]),
            },
            {
                "energy_excess_J": largest_rise(b["energy_excess"]),
                "tracking_error_rms_m": rms[1],
                "diverged": bool(b["failure"]),
                "tank": b["tank"],
            },
            certificate if key == "free" else None,
            dt,
        )
    return out


def arm_claims(metrics: dict) -> list[Claim]:
    """The Fig. 6–7 claims of report §2.4 checked on ``metrics`` of :func:`run_stiffness_on_arm`.

    Each is a finding that a wrong controller fails (tested): a model with a wrong target
    fails "both reach the goal", a constant arm softer than the variable one fails "the
    constant arm tracks more closely", and a variable stiffness that is not more compliant
    than the constant one fails both Fig. 7 claims. If any of the four runs failed
    (``diverged``), none of the claims holds.

    The loop's speed is a goal of ours, not a claim of the report: it is measured in
    ``benchmarks/bench_arm_loop.py`` (and reported here as ``realtime_factor``), never asserted
    by a run whose machine may be busy.
    """
    claims = [
        reach_claim(metrics),
        tracking_claim(metrics),
        deviation_claim(metrics),
        acceleration_claim(metrics),
    ]
    reasons = [
        f"{name} arm, {r}" for name in ("variable", "constant") for r in metrics[name]["failure"]
    ]
    return void_claims(claims, reasons, "a run")


def tank_claim(check: dict) -> Claim:
    """Ours, not the report's: the designed stiffness rise makes the arm non-passive (energy
    excess above the tolerance) and the energy tank keeps it passive, as it does every random
    schedule (:func:`compliant.sim.passivity.designed_check`). Fails for a "tank" that is
    none (tested), or a schedule that is passive anyway."""
    d = check["designed"]
    tol = check["tolerance_J"]
    randoms = check["random"]
    held = sum(r["with_tank"]["holds"] for r in randoms)
    return Claim(
        "An energy tank keeps the LWR4+ passive under a stiffness rise of 100 → 1000 N/m in "
        f"10 ms at a 5 cm offset (max H(t) − H(0) − W(t) ≤ {tol:g} J), which is not passive "
        "without it; and under random stiffness schedules with pushes",
        f"without the tank {d['without_tank']['max_excess_J']:.3f} J, with it "
        f"{d['with_tank']['max_excess_J']:.4f} J ({d['with_tank']['refused_ticks']} ticks "
        f"refused); random schedules passive with it: {held} of {len(randoms)}",
        bool(not d["without_tank"]["holds"] and d["with_tank"]["holds"] and held == len(randoms)),
    )


def reach_claim(metrics: dict) -> Claim:
    """Fig. 6: both arms end within :data:`GOAL_TOLERANCE` of the goal (free runs)."""
    v, c = metrics["variable"], metrics["constant"]
    return Claim(
        f"Fig. 6: both arms reach the goal (final error ≤ {GOAL_TOLERANCE * 1e3:g} mm)",
        f"variable {v['final_error_m'] * 1e3:.3f} mm, constant {c['final_error_m'] * 1e3:.3f} mm",
        bool(max(v["final_error_m"], c["final_error_m"]) <= GOAL_TOLERANCE),
    )


def tracking_claim(metrics: dict) -> Claim:
    """Fig. 6: the constant stiff arm's RMS |x − x_d| is the smaller one."""
    v, c = metrics["variable"], metrics["constant"]
    return Claim(
        "Fig. 6: the constant stiff arm tracks the DS reference more closely (RMS |x − x_d|)",
        f"constant {c['tracking_error_rms_m'] * 1e3:.2f} mm, variable "
        f"{v['tracking_error_rms_m'] * 1e3:.2f} mm",
        bool(c["tracking_error_rms_m"] < v["tracking_error_rms_m"]),
    )


def deviation_claim(metrics: dict) -> Claim:
    """Fig. 7: the push moves the variable arm farther from its own free run."""
    cv, cc = metrics["collision"]["variable"], metrics["collision"]["constant"]
    return Claim(
        "Fig. 7: after the impulse the variable-stiffness arm deviates more (peak |x − x_free|)",
        f"variable {cv['peak_deviation_m'] * 1e3:.2f} mm, constant "
        f"{cc['peak_deviation_m'] * 1e3:.2f} mm",
        bool(cv["peak_deviation_m"] > cc["peak_deviation_m"]),
    )


def acceleration_claim(metrics: dict) -> Claim:
    """Fig. 7: once the push has ended the variable arm's reaction accelerates it less."""
    cv, cc = metrics["collision"]["variable"], metrics["collision"]["constant"]
    return Claim(
        "Fig. 7: after the impulse the variable-stiffness arm accelerates less (peak "
        "|a − a_free| once the push has ended)",
        f"variable {cv['peak_acceleration_mps2']:.2f} m/s², constant "
        f"{cc['peak_acceleration_mps2']:.2f} m/s²",
        bool(cv["peak_acceleration_mps2"] < cc["peak_acceleration_mps2"]),
    )


def arm_summary(metrics: dict) -> str:
    """A few sentences for ``report.md`` on the arm half."""
    return (
        "On the simulated LWR4+ the Fig. 5 SEDS drives the flange from x(0) to g at 1 kHz "
        "(reference integrated from x(0) at δt = 1 ms; orientation held constant); K(x) from "
        "Σ̂_x at the measured position (σ rescaled into [1, 4] along the reference, s ∈ "
        "[50, 300] N/m), D with eigenvalues 2√s (the report's unit-mass rule), compared "
        "with K = diag(300, 300, 300) N/m. A 20 N push along x₁ for 5 ms at t = 0.5 s "
        "tests the collision; deviation and acceleration are measured against the same "
        f"arm's run without the push. Loop: {metrics['control_us_per_step']:.1f} µs per step, "
        f"{metrics['realtime_factor']:.1f}× real time."
        + _failure_sentence(metrics)
        + _passivity_sentence(metrics.get("passivity"))
        + _limb_sentence(metrics.get("safety", {}).get("limb"))
    )


def _passivity_sentence(p: dict | None) -> str:
    """What the tank did and cost on the free run, and the closed-loop check."""
    if p is None:
        return ""
    free = p["runs"]["variable"]
    a, b = free["without_tank"], free["with_tank"]
    d = p["check"]["designed"]
    return (
        f" Passivity: the variable impedance element's largest energy excess is "
        f"{a['energy_excess_J']:.2g} J without a tank and {b['energy_excess_J']:.2g} J with "
        f"one, which refused {b['tank']['refused_ticks']} ticks and changed the tracking RMS "
        f"by {free['tracking_cost_m'] * 1e3:.3g} mm (the claims use the run "
        f"{'with' if p['tank'] else 'without'} it); Kronander–Billard holds on "
        f"{100 * free['kronander_billard_fraction']:.1f}% of the schedule. At a fixed set "
        f"point a stiffness rise of 100 → 1000 N/m in 10 ms creates "
        f"{d['without_tank']['max_excess_J']:.2f} J without the tank and "
        f"{d['with_tank']['max_excess_J']:.3f} J with it."
    )


def _limb_sentence(limb: dict | None) -> str:
    """The limb stand-in's impacts against ISO/TS 15066 (:mod:`compliant.sim.limb_scene`)."""
    if limb is None:
        return ""
    names = {"constant": "constant", "variable": "variable", "variable_tank": "variable + tank"}
    parts = []
    for key, label in names.items():
        r = limb[key]
        if r["n_contacts"] == 0:
            parts.append(f"{label} no contact")
            continue
        failed = " (RUN FAILED)" if r["diverged"] else ""
        parts.append(
            f"{label} {r['impact_peak_force_N']:.1f} N at {r['approach_speed_m_per_s']:.3f} m/s "
            f"(v_max {r['v_max_m_per_s']:.2f} m/s){failed}"
        )
    k, m_h = limb["limb"]["stiffness_N_per_m"] / 1e3, limb["limb"]["mass_kg"]
    return (
        f" A forearm stand-in (ISO/TS 15066 {limb['region']}: {k:g} N/mm, {m_h:g} kg) on "
        "the path takes impact peaks of "
        + "; ".join(parts)
        + f", against a transient limit of {limb['transient_limit_N']:g} N (measurements, no "
        "claim; a simulation is not a safety certification)."
    )


def _failure_sentence(metrics: dict) -> str:
    reasons = [
        f"{name} arm, {r}" for name in ("variable", "constant") for r in metrics[name]["failure"]
    ]
    if not reasons:
        return " No run failed (no MuJoCo warning, joint limit, saturation or divergence)."
    return " A RUN FAILED (diverged), so the arm's claims do not hold: " + "; ".join(reasons) + "."
