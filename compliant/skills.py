"""Users' own skills: fit models to demonstration files, load any saved file, run a learned
skill on the simulated arm (front layer; the logic behind ``compliant fit``, ``plot`` and
``simulate``).

Two kinds of skill run on the built-in KUKA LWR4+ (:meth:`compliant.sim.MujocoArm.lwr4`;
SEDS skills also on the Barrett WAM, :meth:`compliant.sim.MujocoArm.wam`):

* **SEDS + stiffness** (report §2): :func:`run_seds_on_arm`. The DS reference is integrated
  from the start at the arm's 1 kHz, the stiffness K(x) follows Σ̂_x (Eq. 16) at the measured
  flange position through a :class:`~compliant.gains.StiffnessMap` (σ rescaled into
  [σ_min, σ_max] along the reference, the report's procedure), damping with eigenvalues 2√s,
  and the Cartesian impedance law of Eq. 21–22 holds the tool pointing down. Positions are in
  the arm's base frame [m]; the home configuration puts the flange at the report's
  x(0) = [−0.56, −0.42, 0.22] m, so a model learned around there (e.g. on
  :func:`~compliant.data.synthetic.point_to_point_3d`) runs as it is.
* **TP-GMM + minimal intervention** (report §1): :func:`run_tpgmm_on_arm`, a reproduction of
  the collaborative transport for given object poses through
  :func:`compliant.sim.arm_reproductions.run_transport_on_arm`, with a partner as
  demonstrated or at its own pace, pausing or backing off; the same plan is run indexed by the
  clock (the report's time-driven MI) and by the partner's phase (the skill that follows its
  partner, :class:`~compliant.policies.transport.PartnerPhase`), side by side.

Model files are read with :func:`load_model`, which dispatches on the file's ``kind`` and
never unpickles (see :mod:`compliant.data.io`). The ``info`` dict a model file carries is
user-controlled JSON: everything read from it here is checked and a malformed entry raises a
``ValueError`` naming the file.
"""

from __future__ import annotations

import math
import os
import time
import warnings
from dataclasses import dataclass, replace
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from compliant.checks import as_float_array, check_int, check_positive
from compliant.data import DemoSet, load_npz, read_csv
from compliant.gains.passivity import impedance_energy_excess, largest_rise
from compliant.gains.stiffness import StiffnessMap
from compliant.models import DMP, GMM, SEDS, TPGMM, TPHSMM, QuaternionDMP
from compliant.models.guards import DemonstrationDirectionWarning, mean_cosine
from compliant.models.seds import SEDSConvergenceWarning, select_components
from compliant.results import Claim, ExperimentResult

#: What :func:`load_model` reads, by the ``kind`` recorded in the file.
KINDS = {
    "GMM": GMM,
    "TPGMM": TPGMM,
    "TPHSMM": TPHSMM,
    "SEDS": SEDS,
    "DMP": DMP,
    "QuaternionDMP": QuaternionDMP,
    "DemoSet": DemoSet,
}

#: Demonstration paths kept in a model file's info for figures: at most this many
#: demonstrations, each resampled to at most this many points (JSON stays a few tens of kB).
INFO_MAX_DEMOS = 20
INFO_MAX_POINTS = 50

#: The report's arm stiffness settings (§2.4): s ∈ [50, 300] N/m, σ rescaled into [1, 4].
DEFAULT_STIFFNESS = (50.0, 300.0, 1.0, 4.0)
#: The flange must end this close to the model's target for the run to count as reaching it.
GOAL_TOLERANCE = 0.005  # m
#: Longest run without ``duration`` [s] (``quick``: the shorter one).
MAX_DURATION, MAX_DURATION_QUICK = 30.0, 10.0
#: The reference counts as settled within this distance of the target [m] ...
SETTLE_DISTANCE = 1e-3
#: ... and the run goes on this long after that [s] (``quick``: the shorter one).
SETTLE_MARGIN, SETTLE_MARGIN_QUICK = 2.0, 0.5
#: Points of the reference checked for reachability (inverse kinematics, tool down).
N_REACH_CHECKS = 12
#: Steps per timing window of the loop (the fastest window is reported, as in arm_stiffness).
TIMING_WINDOW = 250
#: Duration of a push given without one [s] (the report's 5 ms collision).
DEFAULT_IMPULSE_DURATION = 0.005
#: A transport skill's robot handle must end this close to its target [m]: the transport
#: experiment's arm claim (the grip offsets with which the teacher's hand closed on the handle
#: in the demonstrations spread by about 1 cm).
PLACEMENT_TOLERANCE = 0.01
#: The transport layout a TP-GMM must have to run on the arm.
TRANSPORT_FIELDS = ("t", "x", "dx", "f")
#: The arms a SEDS skill runs on, by their :class:`~compliant.sim.MujocoArm` class method: the
#: name and the :class:`~compliant.control.CartesianImpedance` wrist gains that suit it (the
#: WAM's wrist is far lighter and weaker than the LWR4+'s; see ``assets/wam7.xml``).
ROBOTS = {
    "lwr4": ("KUKA LWR4+", {}),
    "wam": ("Barrett WAM", {"rotational_stiffness": 2.0, "rotational_damping": 0.05}),
}


# ------------------------------------------------------------------------------ files
def load_demos(path: str | os.PathLike) -> DemoSet:
    """Demonstrations from a ``.csv`` (columns of :mod:`compliant.data.tables`) or a ``.npz``
    written by :meth:`DemoSet.save`.

    Raises
    ------
    ValueError
        Naming ``DATA`` for another suffix, or the file and what is wrong with it.
    """
    suffix = Path(path).suffix.lower()
    if suffix == ".csv":
        return read_csv(path)
    if suffix == ".npz":
        return DemoSet.load(path)
    raise ValueError(f"DATA: expected a .csv or .npz file, got {str(path)!r}")


def load_model(path: str | os.PathLike):
    """Any file ``compliant`` writes: a GMM, TPGMM, TPHSMM, SEDS, DMP or DemoSet, by its kind.

    Loading never executes code from the file (``allow_pickle=False``, JSON metadata).

    Raises
    ------
    ValueError
        If the file is missing, truncated, corrupted, of a newer format version, of a kind
        this version does not know, or holds invalid parameters.
    """
    _, meta = load_npz(path)
    kind = meta.get("kind")
    if not isinstance(kind, str) or kind not in KINDS:
        raise ValueError(f"MODEL: {str(path)!r} holds a {kind!r}; expected one of {sorted(KINDS)}")
    return KINDS[kind].load(path)


def velocities_source(path: str | os.PathLike) -> str:
    """Where the demonstrations' velocities come from: ``"file"`` or ``"finite differences"``.

    A CSV without ``dx_*`` columns gets second-order finite differences of x
    (:class:`~compliant.data.Demonstration`); a ``.npz`` always stores the velocities.
    """
    if Path(path).suffix.lower() != ".csv":
        return "file"
    with open(path, encoding="utf-8", newline="") as fh:
        header = [name.strip() for name in fh.readline().split(",")]
    return "file" if "dx_0" in header else "finite differences"


def _resample(X: np.ndarray, n: int) -> np.ndarray:
    """At most ``n`` rows of X (T, d), evenly spaced in index, first and last kept."""
    if len(X) <= n:
        return X
    return X[np.linspace(0, len(X) - 1, n).round().astype(int)]


def demo_info(demos: DemoSet, source: str | os.PathLike) -> dict[str, Any]:
    """The part of a model file's info that describes its demonstrations (JSON-ready).

    ``source``, ``n_demos``, ``n_samples``, ``starts`` (n_demos, d) [m] and ``demo_paths``
    (the positions of the first :data:`INFO_MAX_DEMOS` demonstrations, each resampled to at
    most :data:`INFO_MAX_POINTS` points, for figures).
    """
    return {
        "source": str(source),
        "n_demos": len(demos),
        "n_samples": demos.n_samples,
        "starts": [d.x[0].tolist() for d in demos],
        "demo_paths": [_resample(d.x, INFO_MAX_POINTS).tolist() for d in demos[:INFO_MAX_DEMOS]],
    }


def frames_info(demos: DemoSet) -> list[dict[str, list]]:
    """The first demonstration's frames at its first step: ``[{"position", "rotation"}]``."""
    demo = demos[0]
    out = []
    for frame in demo.frames or ():
        A, b = frame.broadcast(demo.n_steps)
        out.append({"position": b[0].tolist(), "rotation": A[0].tolist()})
    return out


def info_array(model, key: str, shape: tuple[int | None, ...]) -> np.ndarray | None:
    """``model.info[key]`` as a float array of ``shape`` (None entries free), or ``None``.

    The info of a loaded file is user-controlled JSON: a present but malformed entry raises a
    ``ValueError`` naming the entry rather than failing later.
    """
    info = getattr(model, "info", None) or {}
    if key not in info:
        return None
    try:
        return as_float_array(key, info[key], shape=shape)
    except ValueError as exc:
        raise ValueError(f"MODEL: the file's info entry {key!r} is malformed ({exc})") from exc


def info_paths(model, d: int) -> list[np.ndarray]:
    """The demonstration paths kept in ``model.info`` (each (T_i, d) [m]); [] if absent."""
    info = getattr(model, "info", None) or {}
    paths = info.get("demo_paths", [])
    if not isinstance(paths, list):
        raise ValueError("MODEL: the file's info entry 'demo_paths' is not a list")
    out = []
    for i, path in enumerate(paths[:INFO_MAX_DEMOS]):
        try:
            out.append(as_float_array(f"demo_paths[{i}]", path, shape=(None, d)))
        except ValueError as exc:
            raise ValueError(
                f"MODEL: the file's info entry 'demo_paths' is malformed ({exc})"
            ) from exc
    return out


# ------------------------------------------------------------------------------ fitting
@dataclass
class FitReport:
    """What a fit did, for the command line to print."""

    model: Any
    info: dict[str, Any]
    lines: list[str]


def fit_seds(
    demos: DemoSet,
    n_components: int | str = "auto",
    objective: str = "likelihood",
    target=None,
    reg: float = 1e-6,
    init: str = "kbins",
    max_iter: int = 500,
    max_components: int = 15,
    random_state=0,
    source: str | os.PathLike = "",
    velocities: str = "file",
) -> FitReport:
    """Fit :class:`~compliant.models.SEDS` on the positions x and velocities ẋ of ``demos``.

    Parameters
    ----------
    demos : DemoSet
        d-dimensional positions [m] and velocities [m/s] (given or finite differences).
    n_components : int or "auto"
        K, or ``"auto"``: :func:`~compliant.models.seds.select_components` by BIC of a GMM
        on [x, ẋ], K = 1 … ``max_components``.
    objective : {"likelihood", "mse"}
    target : array_like, shape (d,), optional
        Attractor x* [m]; the mean end point of the demonstrations when omitted.
    reg : float
        Variance floor [m², m²/s²] (see :class:`SEDS`).
    init, max_iter, random_state
        As for :class:`SEDS`.
    max_components : int
        Largest K tried by ``"auto"``.
    source : path-like
        Recorded in the info.
    velocities : str
        Where the velocities came from (:func:`velocities_source`), recorded in the info.

    Returns
    -------
    FitReport
        The model, its info (layout ``x``, ``dx``, how K was chosen, the velocities' origin,
        :func:`demo_info`) and printable lines. Stopping at ``max_iter`` is reported there,
        not warned: the model is stable at every iterate. So are demonstrations that move away
        from the target (a ``warning:`` line and ``info["warnings"]``; :meth:`SEDS.fit` warns
        :class:`~compliant.models.guards.DemonstrationDirectionWarning`).

    Raises
    ------
    ValueError
        As :meth:`SEDS.fit`: e.g. velocities pointing against the motion of their positions
        (``dX: ...``) or values whose squares overflow (``X: ...``).
    """
    X, lengths = demos.stack(("x",))
    dX, _ = demos.stack(("dx",))
    d = demos.n_dims
    lines = []
    info: dict[str, Any] = {
        "fields": ["x", "dx"],
        "dims": [f"x_{i}" for i in range(d)] + [f"dx_{i}" for i in range(d)],
        "units": "positions [m], velocities [m/s]",
    }
    if isinstance(n_components, str):
        if n_components != "auto":
            raise ValueError(f"n_components: expected an integer or 'auto', got {n_components!r}")
        k, bic = select_components(
            X,
            dX,
            lengths,
            max_components=max_components,
            target=target,
            init=init,
            random_state=random_state,
        )
        info["components"] = {"selected_by": "BIC of a GMM on [x, dx]", "bic": bic.tolist()}
        lines.append(f"K = {k} by BIC (candidates 1–{len(bic)}: GMM on [x, ẋ])")
    else:
        k = check_int("n_components", n_components)
        info["components"] = {"selected_by": "user"}
    model = SEDS(
        n_components=k,
        objective=objective,
        target=target,
        reg=reg,
        init=init,
        max_iter=max_iter,
        random_state=random_state,
    )
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", SEDSConvergenceWarning)
        warnings.simplefilter("always", DemonstrationDirectionWarning)
        model.fit(X, dX, lengths)
    stopped = any(issubclass(w.category, SEDSConvergenceWarning) for w in caught)
    away = [
        str(w.message).removeprefix("SEDS: ")
        for w in caught
        if issubclass(w.category, DemonstrationDirectionWarning)
    ]
    info.update(demo_info(demos, source))
    info["velocities"] = str(velocities)
    info["target_m"] = model.target_.tolist()
    margin = float(np.linalg.eigvalsh(model.A_ + np.swapaxes(model.A_, 1, 2)).max())
    lines.append(
        f"fitted SEDS with K={k} ({objective}) on {len(demos)} demonstrations, {len(X)} "
        f"samples, d={d}; velocities from the {info['velocities']}"
    )
    lines.append(
        f"L-BFGS-B: {model.n_iter_} iterations in {model.fit_time_:.2f} s, objective "
        f"{model.objective_:.4g}"
        + (
            f" — stopped at --max-iter {max_iter} before its tolerance: a larger --max-iter "
            "may fit the velocities better; the model is stable anyway (the parametrisation "
            "keeps every iterate stable)"
            if stopped
            else ""
        )
    )
    lines.append(
        f"target {np.array2string(model.target_, precision=4)} m; stable: max eig(A_k + A_kᵀ) "
        f"= {margin:.3g} 1/s; mean log-likelihood {model.score(X, dX):.3f} nats/sample"
    )
    # How the fitted system's velocities point at the demonstrated positions: the symptom of
    # a fit that is garbage whatever its likelihood (opposite directions give −1).
    agreement = mean_cosine(model.predict(X), dX)
    info["velocity_agreement_cosine"] = agreement
    lines.append(
        f"the fitted velocities at the demonstrated positions point as the demonstrated ones "
        f"with mean cosine {agreement:.3f} (1: the same directions, −1: opposite)"
    )
    if agreement < 0:
        away.append(
            f"the fitted velocities point against the demonstrated ones on average (mean "
            f"cosine {agreement:.3f}): the model does not imitate these demonstrations"
        )
    for sentence in away:  # in the report (not warned again: SEDS.fit's warning is caught)
        info.setdefault("warnings", []).append(sentence)
        lines.append(f"warning: {sentence}")
    return FitReport(model, info, lines)


def fit_dmp(
    demos: DemoSet, n_basis: int = 20, demo: int = 0, source: str | os.PathLike = ""
) -> FitReport:
    """Fit one :class:`~compliant.models.DMP` to the positions of demonstration ``demo``.

    A DMP encodes one movement (Eq. 26–27): it imitates a single demonstration, the first by
    default; the other demonstrations are not used.

    Parameters
    ----------
    demos : DemoSet
    n_basis : int
        Basis functions per dimension.
    demo : int
        Index of the demonstration to imitate, 0 … n_demos − 1 (a negative index is refused:
        ``--demo -1`` silently taking the last one hid typing errors).
    source : path-like
        Recorded in the info.
    """
    n_basis = check_int("n_basis", n_basis)
    index = _demo_index(demo, len(demos))
    one = demos[index]
    model = DMP(n_dims=one.n_dims, n_basis=n_basis).imitate(one.t, one.x)
    info: dict[str, Any] = {
        "fields": ["x"],
        "dims": [f"x_{i}" for i in range(one.n_dims)],
        "units": "positions [m], time [s]",
        "source": str(source),
        "n_demos": len(demos),
        "demo": index,
        "n_samples": one.n_steps,
        "demo_t": _resample(one.t[:, None] - one.t[0], INFO_MAX_POINTS)[:, 0].tolist(),
        "demo_path": _resample(one.x, INFO_MAX_POINTS).tolist(),
        "rmse_m": model.rmse_.tolist(),
    }
    lines = [
        f"fitted DMP with {n_basis} basis functions to demonstration {index} of "
        f"{len(demos)} ({one.n_steps} samples, d={one.n_dims}, duration "
        f"{model.duration_:.3g} s); the other demonstrations are not used",
        f"reproduction RMSE per dimension {np.array2string(model.rmse_, precision=3)} m",
    ]
    return FitReport(model, info, lines)


def _demo_index(demo, n_demos: int) -> int:
    """``demo`` as an index 0 … n_demos − 1 (a negative one refused: ``--demo -1`` silently
    taking the last demonstration hid typing errors)."""
    if isinstance(demo, bool) or not isinstance(demo, int | np.integer):
        raise ValueError(f"demo: expected an integer index, got {demo!r}")
    if not 0 <= demo < n_demos:
        raise ValueError(
            f"demo: index {demo} is out of range for {n_demos} demonstrations; expected "
            f"0 … {n_demos - 1} (a negative index is not counted from the end)"
        )
    return int(demo)


def fit_quaternion_dmp(
    demos: DemoSet, n_basis: int = 20, demo: int = 0, source: str | os.PathLike = ""
) -> FitReport:
    """Fit one :class:`~compliant.models.QuaternionDMP` (Koutras–Doulgeri, the default
    formulation) to the orientations of demonstration ``demo``.

    Like :func:`fit_dmp` it imitates one demonstration (the first by default); the other
    demonstrations are not used. The quaternions are the data layer's, their signs already made
    continuous (:class:`~compliant.data.Demonstration`); the angular velocities are the
    demonstration's ``omega`` (given in the file or differenced from the quaternions).

    Parameters
    ----------
    demos : DemoSet
        With orientation (``quat``).
    n_basis : int
        Basis functions per axis.
    demo : int
        Index of the demonstration to imitate, 0 … n_demos − 1.
    source : path-like
        Recorded in the info.

    Returns
    -------
    FitReport
        The DMP, its info (layout ``quat``, the demonstration's times and quaternions resampled
        for figures, the reproduction's RMS angle [deg]) and printable lines.

    Raises
    ------
    ValueError
        ``demos``: no orientation, or the demonstration turns 2π or more from its goal;
        ``demo``, ``n_basis`` as :func:`fit_dmp`.
    """
    n_basis = check_int("n_basis", n_basis)
    if not demos.has_quat:
        raise ValueError("demos: the demonstrations have no orientation (quat) to imitate")
    index = _demo_index(demo, len(demos))
    one = demos[index]
    try:
        model = QuaternionDMP(n_basis=n_basis).imitate(one.t, one.quat, omega=one.omega)
    except ValueError as exc:
        if not str(exc).startswith(("Q:", "omega:")):
            raise
        _, _, what = str(exc).partition(": ")
        raise ValueError(f"demos: demonstration {index}'s orientation: {what}") from exc
    turn = float(np.degrees(np.linalg.norm(model.e0_)))
    rmse = float(np.degrees(model.rmse_))
    info: dict[str, Any] = {
        "fields": ["quat"],
        "dims": ["quat_w", "quat_x", "quat_y", "quat_z"],
        "units": "orientations: unit quaternions [w, x, y, z] in the base frame; time [s]",
        "source": str(source),
        "n_demos": len(demos),
        "demo": index,
        "n_samples": one.n_steps,
        "demo_t": _resample(one.t[:, None] - one.t[0], INFO_MAX_POINTS)[:, 0].tolist(),
        "demo_quat": _resample(one.quat, INFO_MAX_POINTS).tolist(),
        "rmse_deg": rmse,
        "quat_sign_changes": one.quat_sign_changes,
    }
    lines = [
        f"fitted QuaternionDMP ({model.formulation}) with {n_basis} basis functions per axis "
        f"to demonstration {index} of {len(demos)} ({one.n_steps} samples, duration "
        f"{model.duration_:.3g} s, a turn of {turn:.1f}° from start to goal); the other "
        "demonstrations are not used",
        f"reproduction RMS angle {rmse:.3g}° (rollout from the demonstration's start, goal and "
        "angular velocity)",
    ]
    return FitReport(model, info, lines)


# ---------------------------------------------------------------------- SEDS on the arm
@dataclass(frozen=True)
class Impulse:
    """A push on the flange: force [N] (base frame) from ``time`` [s] for ``duration`` [s]."""

    force: np.ndarray
    time: float
    duration: float = DEFAULT_IMPULSE_DURATION

    def __post_init__(self):
        force = as_float_array("impulse", self.force, shape=(3,))
        object.__setattr__(self, "force", force)
        check_positive("impulse", self.time, allow_zero=True)
        check_positive("impulse_duration", self.duration)


def settle_time(reference: np.ndarray, target: np.ndarray, dt: float) -> float | None:
    """First time [s] from which the reference stays within :data:`SETTLE_DISTANCE` of the
    target, or ``None`` if it never does."""
    far = np.flatnonzero(np.linalg.norm(reference - target, axis=1) > SETTLE_DISTANCE)
    if len(far) == len(reference):
        return None
    return 0.0 if len(far) == 0 else float((far[-1] + 1) * dt)


def _reachable(
    arm,
    points: np.ndarray,
    q0: np.ndarray,
    what: str,
    times=None,
    robot: str = "LWR4+",
    rotation=None,
    held: str = "with the tool pointing down",
) -> np.ndarray:
    """Configurations reaching each point at ``rotation`` (default the tool down), seeded one
    from the last; ``held`` says how the tool is held, for the error."""
    from compliant.sim.arm import TOOL_DOWN

    rotation = TOOL_DOWN if rotation is None else rotation
    qs, q = [], q0
    home = np.round(arm.forward_kinematics(arm.home)[0], 3).tolist()
    for i, p in enumerate(points):
        try:
            q = arm.inverse_kinematics(p, rotation, q0=q, tol=1e-5)
        except ValueError as exc:
            when = "" if times is None else f" (reference at t = {times[i]:.2f} s)"
            raise ValueError(
                f"{what}: {np.round(p, 4).tolist()} m{when} is not reachable by the {robot} "
                f"flange {held}; positions are in the arm's base frame "
                f"[m], the home flange is at {home} ({exc})"
            ) from exc
        qs.append(q)
    return np.array(qs)


def _arm_run(arm, ctrl_factory, policy, X_ref, impulse: Impulse | None, q0):
    """One run at rest from ``q0`` following the reference; flange positions, timing, why the
    run failed (:func:`run_failure`), and the largest energy the translational impedance
    element created (:func:`~compliant.gains.passivity.impedance_energy_excess`; what a tank
    paid for the Coriolis term counts as the element's work)."""
    arm.reset(q0)
    ctrl = ctrl_factory()
    dt = arm.dt
    n_steps = len(X_ref) - 1
    i_imp = round(impulse.time / dt) if impulse is not None else -1
    X = np.empty((n_steps + 1, 3))
    F = np.zeros((n_steps, 3))  # the impedance element's force [N], K applied [N/m]
    K_applied = np.zeros((n_steps + 1, 3, 3))
    T = np.zeros(n_steps + 1)  # the tank's energy and what it paid for the Coriolis term [J]
    tank = getattr(ctrl, "tank", None)
    windows = []
    fk, torque, step = arm.forward_kinematics, ctrl.torque, arm.step
    tic = time.perf_counter()
    for i in range(n_steps):
        if i == i_imp:
            arm.apply_wrench("flange", impulse.force, impulse.duration)
        q, qd = arm.q, arm.qd
        x = fk(q, "flange")[0]
        # The reference does not depend on the arm (precomputed); K and D at the measured x.
        v_d, K, D = policy(X_ref[i], x)
        step(torque(q, qd, X_ref[i], v_d, K, D))
        X[i] = x
        F[i] = ctrl.last_wrench[:3]
        if tank is None:
            K_applied[i] = K
        else:
            K_applied[i], T[i] = ctrl.last_stiffness, tank.energy + tank.energy_extra
        if (i + 1) % TIMING_WINDOW == 0:
            toc = time.perf_counter()
            windows.append((toc - tic) / TIMING_WINDOW)
            tic = toc
    X[n_steps] = fk(arm.q, "flange")[0]
    K_applied[n_steps], T[n_steps] = K_applied[n_steps - 1], T[n_steps - 1]
    report = arm.report()
    deviation = float(np.linalg.norm(X - X_ref, axis=1).max())
    excess = impedance_energy_excess(X - X_ref, F, K_applied, None if tank is None else T)
    return {
        "x": X,
        "energy_excess_J": largest_rise(excess),
        "windows": np.array(windows) if windows else np.array([np.nan]),
        "saturated_steps": int(report["saturated_steps"]),
        "refused_commands": int(report["refused_commands"] + ctrl.n_refused),
        "longest_saturation_s": float(report["longest_saturation_s"]),
        "joint_limit_excess_rad": float(report["joint_limit_excess_rad"]),
        "mujoco_warnings": report["mujoco_warnings"],
        "failure": run_failure(arm, deviation, ctrl.n_refused),
    }


def _tank_metrics(tanks, pushed: bool) -> dict:
    """What each run's energy tank did (``run_seds_on_arm(tank=True)``), [J] and ticks."""
    first = tanks[0]
    out = {
        "energy_min_J": first.energy_min,
        "energy_max_J": first.energy_max,
        "energy_initial_J": first.energy_initial,
        "stiffness_floor_N_per_m": float(first.stiffness_floor[0, 0]),
    }
    for name, t in zip(("free", "pushed") if pushed else ("free",), tanks, strict=True):
        out[name] = t.record()
    return out


def run_failure(arm, deviation_m: float, controller_refused: int = 0, limits=None) -> list[str]:
    """Why a run on ``arm`` failed (:mod:`compliant.sim.failure`); empty if it did not.

    The arm's own verdict (:meth:`~compliant.sim.MujocoArm.failure_reasons`: non-finite
    state, MuJoCo warnings, joint limits, torque saturation, refused commands), the hand's
    largest distance ``deviation_m`` [m] from its reference, and the commands the controller
    refused. A push given by ``--impulse`` is the experiment's input, not a measured contact
    force, so it is not compared with ``limits.max_force_N``.
    """
    from compliant.sim.failure import DEFAULT_LIMITS, failure_reasons

    limits = DEFAULT_LIMITS if limits is None else limits
    reasons = arm.failure_reasons(limits)
    reasons += ["the flange " + r for r in failure_reasons(limits, deviation_m=deviation_m)]
    if controller_refused:
        reasons.append(
            f"the controller refused {controller_refused} non-finite commands (it held instead)"
        )
    return reasons


def seds_start(seds: SEDS, start, argument: str) -> tuple[np.ndarray, str]:
    """Where a SEDS skill starts (3,) [m] — ``start`` if given (checked, named ``argument``),
    else the first demonstration's start that ``fit`` recorded — and, in words, which."""
    if start is not None:
        return as_float_array(argument, start, shape=(3,)), "given"
    starts = info_array(seds, "starts", (None, 3))
    if starts is None or len(starts) == 0:
        raise ValueError(
            f"{argument}: the model file records no demonstration start; give one x,y,z [m]"
        )
    return starts[0], "the first demonstration's start"


def seds_reference(
    seds: SEDS,
    smap: StiffnessMap,
    start,
    dt: float,
    quick: bool = False,
    duration: float | None = None,
    impulse: Impulse | None = None,
):
    """The DS reference a SEDS skill runs along, and when it settled.

    Explicit Euler of Eq. 13 at the loop's rate ``dt`` [s] from ``start`` (3,) [m], kept
    ``duration`` [s] or, by default, until it has settled within :data:`SETTLE_DISTANCE` of the
    target plus a margin (:data:`SETTLE_MARGIN`, or :data:`SETTLE_MARGIN_QUICK`; at least 1 s,
    at most :data:`MAX_DURATION` or :data:`MAX_DURATION_QUICK`), and past the end of
    ``impulse``.

    Returns
    -------
    X_ref : ndarray, shape (T + 1, 3)
        Reference positions [m], one per tick.
    settled : float or None
        Time [s] at which it settled, None if it did not within the limit.
    """
    from compliant.policies.stiffness import StiffnessPolicy

    velocity = StiffnessPolicy(seds, smap).velocity
    limit = duration or (MAX_DURATION_QUICK if quick else MAX_DURATION)
    n_max = round(limit / dt)
    X_ref = np.empty((n_max + 1, seds.n_features_in_))
    x = np.array(start, dtype=float)
    for i in range(n_max + 1):
        X_ref[i] = x
        x = x + dt * velocity(x)
    settled = settle_time(X_ref, seds.target_, dt)
    if duration is None:
        margin = SETTLE_MARGIN_QUICK if quick else SETTLE_MARGIN
        run_time = limit if settled is None else min(limit, max(settled + margin, 1.0))
        if impulse is not None:
            run_time = min(limit, max(run_time, impulse.time + impulse.duration + margin))
    else:
        run_time = duration
    return X_ref[: max(round(run_time / dt), 1) + 1], settled


def run_seds_on_arm(
    seds: SEDS,
    smap: StiffnessMap | None = None,
    start=None,
    impulse: Impulse | None = None,
    duration: float | None = None,
    quick: bool = False,
    robot: str = "lwr4",
    tank: bool = False,
) -> ExperimentResult:
    """Run a learned SEDS + stiffness skill on a simulated arm (module docstring).

    Parameters
    ----------
    seds : SEDS
        Fitted, d = 3, positions in the arm's base frame [m].
    smap : StiffnessMap, optional
        Eq. 19–20 with σ in rescaled units; default ``StiffnessMap(50, 300, 1, 4)``.
    start : array_like, shape (3,), optional
        Where the motion starts [m]; default the first demonstration's start recorded in the
        model's info. The arm starts at rest there (inverse kinematics, tool down; the home
        configuration when the start is the home flange position).
    impulse : Impulse, optional
        A push during the run; the run is then repeated with it and compared with the free run.
    duration : float, optional
        Simulated time [s]; default until the reference has settled within 1 mm of the target,
        plus 2 s (0.5 s with ``quick``), at most 30 s (10 s with ``quick``).
    quick : bool
        Shorter default duration.
    robot : {"lwr4", "wam"} or path
        The arm (:data:`ROBOTS`): the KUKA LWR4+ (default) or the Barrett WAM, each with its
        own base frame, home configuration and wrist gains; or a user's MJCF file ``ARM.xml``,
        loaded and checked by :func:`compliant.sim.user_arm.load_user_arm` (a ``flange`` site,
        torque motors, limits, a home: the keyframe ``home``, else ``qpos0``), run with the
        LWR4+'s wrist gains and the tool held at the flange's orientation at home.
    tank : bool
        Pay every stiffness change from an energy tank
        (:class:`~compliant.control.energy_tank.EnergyTank`, fallback stiffness ``s_min I``
        of the map, bounds 0.01 J and 1 J, starting at 0.01 J; one tank a run). Default
        False: the gains are applied as the map gives them (the report's law). With it the
        metrics hold ``tank`` (per run: ticks refused, energy paid and filled, final [J]).

    Returns
    -------
    ExperimentResult
        ``name="simulate"``. Metrics: ``final_error_m`` (``|x(T) − x*|``),
        ``tracking_error_rms_m``, ``tracking_error_max_m``, ``final_tracking_error_m``
        (``|x − x_d|``), ``reference_final_error_m``, ``stiffness_eigenvalue_range_N_per_m``,
        ``saturated_steps``, ``refused_commands``, ``energy_excess_J`` (the most energy the
        translational impedance element created over any interval of the run, 0 when it was
        passive: :func:`~compliant.gains.passivity.largest_rise`), ``control_us_per_step``
        (fastest 250-step window), ``realtime_factor``, ``settings`` (start, target,
        duration, dt, σ range, stiffness map), and with an impulse ``impulse``
        (``force_N``, ``time_s``, ``duration_s``, ``peak_deviation_m`` against the free
        run, ``peak_deviation_time_s``, ``peak_acceleration_mps2`` after the push,
        ``final_error_m``). Claims: the flange ends within 5 mm of the target (free, and
        after the push). ``data`` holds the time series
        for :func:`compliant.plots.models.simulation_figures`.

    Raises
    ------
    ValueError
        For a model that is not 3-D, a missing or unreachable start, a target or reference the
        arm cannot reach, an impulse after the end of the run, or (naming ``robot``) an
        unknown arm or a user's MJCF that fails its checks.
    """
    from compliant.control import CartesianImpedance
    from compliant.policies.stiffness import StiffnessPolicy, acceleration
    from compliant.results import void_claims

    if not isinstance(seds, SEDS) or not hasattr(seds, "A_"):
        raise ValueError(f"seds: expected a fitted SEDS, got {seds!r}")
    d = seds.n_features_in_
    if d != 3:
        raise ValueError(
            f"MODEL: the arm needs a 3-D SEDS (flange positions in the arm's base frame [m]); "
            f"this one is {d}-D"
        )
    smap = StiffnessMap(*DEFAULT_STIFFNESS) if smap is None else smap
    if not isinstance(smap, StiffnessMap):
        raise ValueError(f"smap: expected a StiffnessMap, got {type(smap).__name__}")
    start, start_from = seds_start(seds, start, "start")
    if duration is not None:
        duration = check_positive("duration", duration)
    if impulse is not None and not isinstance(impulse, Impulse):
        raise ValueError(f"impulse: expected an Impulse, got {type(impulse).__name__}")
    if not isinstance(tank, bool):
        raise ValueError(f"tank: expected True or False, got {tank!r}")

    arm, robot_name, wrist_gains, orientation, held = _arm_for(robot)
    dt = arm.dt
    X_ref, settled = seds_reference(seds, smap, start, dt, quick, duration, impulse)
    target = seds.target_
    n_steps = len(X_ref) - 1
    t = dt * np.arange(n_steps + 1)
    if impulse is not None and impulse.time + impulse.duration > t[-1]:
        raise ValueError(
            f"impulse: the push at t = {impulse.time:g} s for {impulse.duration * 1e3:g} ms ends "
            f"after the run ({t[-1]:.2f} s); push earlier or give a longer duration"
        )

    home_x = arm.forward_kinematics(arm.home)[0]
    reach = dict(robot=robot_name, rotation=orientation, held=held)
    if np.linalg.norm(start - home_x) < 1e-6:
        q0 = arm.home.copy()
    else:
        q0 = _reachable(arm, start[None], arm.home, "start", **reach)[0]
    check_idx = np.linspace(0, n_steps, N_REACH_CHECKS).round().astype(int)
    _reachable(arm, X_ref[check_idx], q0, "MODEL", times=t[check_idx], **reach)
    if np.linalg.norm(X_ref[-1] - target) > SETTLE_DISTANCE:
        _reachable(arm, target[None], q0, "MODEL: the model's target", **reach)

    policy = StiffnessPolicy.calibrate(seds, smap, X_ref)

    tanks: list = []  # one per run, in the order of the runs

    def controller():
        ctrl = CartesianImpedance(
            arm, frame="flange", orientation=orientation, posture=q0, **wrist_gains
        )
        if not tank:
            return ctrl
        from compliant.control.energy_tank import EnergyTank, TankedImpedance

        tanks.append(EnergyTank(smap.s_min, dt=dt))
        # The tank also pays for the Coriolis compensation, the law's other non-passive term.
        return TankedImpedance(ctrl, tanks[-1], coriolis="tank")

    free = _arm_run(arm, controller, policy, X_ref, None, q0)
    err = np.linalg.norm(free["x"] - X_ref, axis=1)
    _, K, _ = policy.batch(X_ref, free["x"])
    s = np.linalg.eigvalsh(K)
    windows = free["windows"]
    metrics: dict[str, Any] = {
        "final_error_m": float(np.linalg.norm(free["x"][-1] - target)),
        "final_tracking_error_m": float(err[-1]),
        "tracking_error_rms_m": float(np.sqrt(np.mean(err**2))),
        "tracking_error_max_m": float(err.max()),
        "reference_final_error_m": float(np.linalg.norm(X_ref[-1] - target)),
        "stiffness_eigenvalue_range_N_per_m": [float(s.min()), float(s.max())],
        "saturated_steps": free["saturated_steps"],
        "refused_commands": free["refused_commands"],
        "longest_saturation_s": free["longest_saturation_s"],
        "joint_limit_excess_rad": free["joint_limit_excess_rad"],
        "mujoco_warnings": free["mujoco_warnings"],
        "energy_excess_J": free["energy_excess_J"],
        "diverged": bool(free["failure"]),
        "failure": list(free["failure"]),
    }
    data: dict[str, Any] = {
        "t": t,
        "x_d": X_ref,
        "x": free["x"],
        "tracking_error": err,
        "stiffness_eigenvalues": s,
        "target": target.copy(),
        "start": np.array(start, dtype=float),
        "demo_paths": info_paths(seds, 3),
    }
    claims = [
        Claim(
            f"the flange reaches the model's target (final error ≤ {GOAL_TOLERANCE * 1e3:g} mm)",
            f"{metrics['final_error_m'] * 1e3:.3f} mm after {t[-1]:.2f} s",
            bool(metrics["final_error_m"] <= GOAL_TOLERANCE),
        )
    ]
    if impulse is not None:
        pushed = _arm_run(arm, controller, policy, X_ref, impulse, q0)
        windows = np.concatenate([windows, pushed["windows"]])
        i0 = round(impulse.time / dt)
        i1 = i0 + round(impulse.duration / dt)
        dev = np.linalg.norm(pushed["x"] - free["x"], axis=1)
        a_free, a_imp = acceleration(free["x"], dt), acceleration(pushed["x"], dt)
        da = np.linalg.norm(a_imp - a_free, axis=1)
        after = da[i1:] if i1 < len(da) else da[-1:]
        metrics["impulse"] = {
            "force_N": impulse.force.tolist(),
            "time_s": float(impulse.time),
            "duration_s": float(impulse.duration),
            "peak_deviation_m": float(dev[i0:].max()),
            "peak_deviation_time_s": float(t[i0 + int(np.argmax(dev[i0:]))]),
            "peak_acceleration_mps2": float(after.max()),
            "final_error_m": float(np.linalg.norm(pushed["x"][-1] - target)),
            "saturated_steps": pushed["saturated_steps"],
            "refused_commands": pushed["refused_commands"],
            "longest_saturation_s": pushed["longest_saturation_s"],
            "joint_limit_excess_rad": pushed["joint_limit_excess_rad"],
            "mujoco_warnings": pushed["mujoco_warnings"],
            "energy_excess_J": pushed["energy_excess_J"],
            "diverged": bool(pushed["failure"]),
            "failure": list(pushed["failure"]),
        }
        data.update(
            x_impulse=pushed["x"],
            deviation=dev,
            impulse=(float(impulse.time), float(impulse.time + impulse.duration)),
            impulse_force=impulse.force.copy(),
        )
        claims.append(
            Claim(
                "after the push the flange still reaches the target "
                f"(final error ≤ {GOAL_TOLERANCE * 1e3:g} mm)",
                f"{metrics['impulse']['final_error_m'] * 1e3:.3f} mm; peak deviation "
                f"{metrics['impulse']['peak_deviation_m'] * 1e3:.2f} mm from the free run",
                bool(metrics["impulse"]["final_error_m"] <= GOAL_TOLERANCE),
            )
        )
        # The pushed run is judged on its own; the free run's failure voids both claims.
        claims[1:] = void_claims(claims[1:], pushed["failure"], "the pushed run")
        metrics["failure"] = [f"free run: {r}" for r in free["failure"]] + [
            f"pushed run: {r}" for r in pushed["failure"]
        ]
        metrics["diverged"] = bool(metrics["failure"])
    claims = void_claims(claims, free["failure"], "the free run")
    if tank:
        metrics["tank"] = _tank_metrics(tanks, impulse is not None)
    per_step = float(np.nanmin(windows)) if np.isfinite(windows).any() else float("nan")
    metrics["control_us_per_step"] = per_step * 1e6
    metrics["realtime_factor"] = dt / per_step if per_step > 0 else float("nan")
    metrics["settings"] = {
        "robot": os.fspath(robot),
        "start_m": [float(v) for v in start],
        "start_from": start_from,
        "target_m": target.tolist(),
        "duration_s": float(t[-1]),
        "reference_settle_time_s": settled,
        "dt_s": dt,
        "sigma_range_m": list(policy.sigma_range),
        "stiffness_map": repr(smap),
        "n_components": len(seds.priors_),
        "source": str((getattr(seds, "info", None) or {}).get("source", "")),
    }
    push = (
        ""
        if impulse is None
        else f" A {np.linalg.norm(impulse.force):g} N push for {impulse.duration * 1e3:g} ms at "
        f"t = {impulse.time:g} s is compared with the free run."
    )
    if tank:
        m = metrics["tank"]
        push += (
            f" Every stiffness change is paid from an energy tank (floor {smap.s_min:g} N/m, "
            f"{m['energy_min_J']:g} J to {m['energy_max_J']:g} J); it refused "
            f"{m['free']['refused_ticks']} of {n_steps} ticks of the free run."
        )
    summary = (
        f"A SEDS + stiffness skill (K = {len(seds.priors_)}) on the simulated {robot_name} at "
        f"{_rate(dt)} from {np.round(start, 3).tolist()} m ({start_from}) to the target "
        f"{np.round(target, 3).tolist()} m, tool held {held.removeprefix('with the tool ')}; "
        f"K(x) from Σ̂_x at the measured flange position through {smap!r} (σ rescaled along "
        f"the reference), D with eigenvalues 2√s.{push}" + _failure_sentence(metrics["failure"])
    )
    return ExperimentResult("simulate", metrics, claims=claims, data=data, summary=summary)


def _rate(dt: float) -> str:
    """The control rate of a time step [s], as a sentence says it: "1 kHz", "500 Hz"."""
    hz = 1.0 / dt
    return f"{hz / 1e3:g} kHz" if hz >= 1e3 else f"{hz:.4g} Hz"


def _arm_for(robot):
    """The arm ``robot`` names, its display name, wrist gains, the flange orientation held and
    how that orientation reads in a sentence."""
    from compliant.sim.arm import TOOL_DOWN
    from compliant.sim.user_arm import TASK_DOF, load_arm

    if isinstance(robot, str) and robot in ROBOTS:
        name, gains = ROBOTS[robot]
        return load_arm(robot), name, gains, TOOL_DOWN, "with the tool pointing down"
    arm = load_arm(robot, argument="robot", task_dof=TASK_DOF)
    # A user's flange frame has its own convention: hold the orientation it has at home.
    rotation = arm.forward_kinematics(arm.home)[1]
    name = f"arm {Path(os.fspath(robot)).name}"
    return arm, name, {}, rotation, "with the tool at its home orientation"


def _failure_sentence(reasons: list[str]) -> str:
    """The summary's account of a failed run (empty for a run that did not fail)."""
    if not reasons:
        return ""
    why = "; ".join(reasons)
    return f" THE RUN FAILED (diverged: true), and the claims of a failed run do not hold: {why}."


# -------------------------------------------------------------------- TP-GMM on the arm
def pose_from_info(model, index: int):
    """Frame ``index`` of the model's ``first_demo_frames`` info as a transport Pose, or None.

    The rotation must be about z (an object standing on the table); its yaw is read off it.
    """
    from compliant.sim.transport import Pose

    info = getattr(model, "info", None) or {}
    frames = info.get("first_demo_frames")
    if frames is None:
        return None
    if not isinstance(frames, list) or len(frames) <= index or not isinstance(frames[index], dict):
        raise ValueError("MODEL: the file's info entry 'first_demo_frames' is malformed")
    try:
        p = as_float_array("position", frames[index].get("position"), shape=(3,))
        R = as_float_array("rotation", frames[index].get("rotation"), shape=(3, 3))
    except ValueError as exc:
        raise ValueError(
            f"MODEL: the file's info entry 'first_demo_frames' is malformed ({exc})"
        ) from exc
    yaw = math.atan2(R[1, 0], R[0, 0])
    c, s = math.cos(yaw), math.sin(yaw)
    if np.abs(R - np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])).max() > 1e-6:
        raise ValueError(
            f"MODEL: frame {index} of the first demonstration is not a rotation about z; give "
            "the object poses explicitly"
        )
    return Pose(p, yaw)


def pose(name: str, value):
    """A transport :class:`~compliant.sim.transport.Pose` from ``(x, y, yaw)`` [m, m, rad]."""
    from compliant.sim.transport import Pose

    v = as_float_array(name, value, shape=(3,))
    return Pose(np.array([v[0], v[1], 0.0]), float(v[2]))


def check_transport_model(model: TPGMM) -> None:
    """Raise unless ``model`` is a TP-GMM on [t, x, ẋ, f] (D = 10) in 2 frames."""
    if not isinstance(model, TPGMM) or not hasattr(model, "means_"):
        raise ValueError(f"model: expected a fitted TPGMM, got {model!r}")
    fields = (getattr(model, "info", None) or {}).get("fields")
    if (
        model.n_frames_ != 2
        or model.n_features_in_ != 10
        or (fields is not None and list(fields) != list(TRANSPORT_FIELDS))
    ):
        raise ValueError(
            "MODEL: the arm runs a TP-GMM learned on the transport layout t,x,dx,f (D = 10, "
            f"3-D positions) in 2 frames (initial, target); this one has D = "
            f"{model.n_features_in_}, P = {model.n_frames_}, layout {fields}"
        )


#: The controllers :func:`run_tpgmm_on_arm` runs side by side, by their metrics key.
TRANSPORT_CONTROLLERS = {
    "mi": "the time-driven MI (the plan indexed by the clock, report §1.2)",
    "timefree": "the skill that follows its partner (the same plan indexed by the partner's phase)",
}


def partner_follower(plan, dt: float, model=None):
    """The controller of the skill that follows its partner: ``plan`` indexed by a
    :class:`~compliant.policies.transport.PartnerPhase` of tick ``dt`` [s] instead of the
    clock (:func:`~compliant.policies.transport.partner_controller`); its chord span from
    ``model`` (:meth:`PartnerPhase.from_model`) when given."""
    from compliant.policies.transport import PartnerPhase, partner_controller

    phase = PartnerPhase(dt) if model is None else PartnerPhase.from_model(model, dt)
    return partner_controller(plan, phase)


def describe_partner(variation, stiffness: float | None = None) -> str:
    """The partner of a run in words: ``"as demonstrated"`` or its departures (its grip
    ``stiffness`` [N/m] too, when it is not the demonstrations' 400 N/m)."""
    from compliant.sim.transport import TransportScene

    parts = []
    if variation.time_scale != 1.0:
        parts.append(f"carry {variation.time_scale:g}× the demonstrated duration")
    if variation.pause > 0:
        parts.append(f"a {variation.pause:g} s pause mid-carry")
    if variation.back > 0:
        parts.append(f"{variation.back * 1e3:g} mm back along the path mid-carry, then on")
    if stiffness is not None and stiffness != TransportScene.partner_stiffness:
        parts.append(f"a grip of {stiffness:g} N/m")
    return ", ".join(parts) if parts else "as demonstrated (its nominal plan)"


def _as_demonstrated(variation) -> bool:
    return variation.time_scale == 1.0 and variation.pause == 0 and variation.back == 0


def transport_poses(model, start, goal, names=("start_pose", "goal_pose")):
    """The object's initial and target Poses: as given, or the first demonstration's; errors
    name ``names`` (the arguments, or the CLI's flags)."""
    from compliant.sim.transport import Pose

    poses = []
    for name, value, index in ((names[0], start, 0), (names[1], goal, 1)):
        if value is None:
            value = pose_from_info(model, index)
            if value is None:
                raise ValueError(
                    f"{name}: the model file records no frames of a demonstration; give the "
                    "object's initial and target poses (x, y, yaw)"
                )
        elif not isinstance(value, Pose):
            raise ValueError(f"{name}: expected a Pose, got {type(value).__name__}")
        poses.append(value)
    return poses


def _transport_plan(model, scene, start, goal):
    """ζ̄_t on the scene's grid, the minimal-intervention plan (the transport experiment's
    settings) and the record of its input weights."""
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


def _run_controller(model, scene, run: dict, make, quick: bool) -> tuple[dict, Any, Any]:
    """One controller on the arm (``make(plan)`` builds it): its metrics (those of
    ``run_transport_on_arm`` plus ``wall_time_s``, and ``diverged`` / ``failure`` from the
    log's own verdict), its log and the controller object."""
    from compliant.sim.arm_reproductions import run_transport_on_arm

    made, logs = [], []

    def build(plan):
        made.append(make(plan))
        return made[-1]

    tic = time.perf_counter()
    metrics = run_transport_on_arm(model, scene, [run], quick=quick, logs=logs, controller=build)
    metrics["wall_time_s"] = time.perf_counter() - tic
    log = logs[0] if logs else None
    failure = list(log.report["failure"]) if log is not None else list(metrics["failure"])
    metrics["diverged"], metrics["failure"] = bool(failure), failure
    return metrics, log, made[0] if made else None


def transport_table(metrics: dict) -> list[str]:
    """The two controllers of a :func:`run_tpgmm_on_arm` result side by side, as the lines
    of a Markdown table: placement error [mm], carry peak force [N], phase delay [s], run
    time [s], whether the run failed and why."""
    lines = [
        "| controller | placement error | carry peak force | phase delay | run time | failed |",
        "|---|---|---|---|---|---|",
    ]
    for key, what in (("mi", "time-driven MI"), ("timefree", "follows its partner")):
        run = metrics[key]
        delay = run.get("phase_delay_s")
        lines.append(
            f"| `{key}` ({what}) | {run['placement_error_m'] * 1e3:.1f} mm | "
            f"{run['carry_peak_force_N']:.1f} N | "
            + ("— (the clock)" if delay is None else f"{delay:.2f} s")
            + f" | {run['wall_time_s']:.1f} s | "
            + ("yes: " + "; ".join(run["failure"]) if run["diverged"] else "no")
            + " |"
        )
    return lines


def _phase_ticks(phase: np.ndarray, dt: float, n: int) -> np.ndarray:
    """The plan step a phase-indexed controller used at each of ``n`` ticks (its phase
    before the tick, in steps of ``dt``; the last one held after a stop); the clock when no
    phase was recorded."""
    if not phase.size:
        return np.arange(n)
    ticks = np.round(np.concatenate([[0.0], phase[:-1]]) / dt).astype(int)
    return np.concatenate([ticks, np.full(max(n - len(ticks), 0), ticks[-1])])[:n]


def _held(rows: np.ndarray, index: np.ndarray) -> np.ndarray:
    """``rows`` at ``index`` clipped to its last row: the reference a plan-indexed controller
    used at each tick (a plan's last step is held past its end)."""
    return rows[np.minimum(index, len(rows) - 1)]


def _placement_text(metrics: dict, log, goal) -> str:
    """How far a run placed the robot's handle, or where the object was when it stopped."""
    err = metrics["placement_error_m"]
    if np.isfinite(err):
        return f"{err * 1e3:.1f} mm, carry peak force {metrics['carry_peak_force_N']:.1f} N"
    if log is not None and log.report["steps"]:
        last = log.object_position[log.report["steps"] - 1]
        return (
            f"the object was {np.linalg.norm(last - goal.position) * 1e3:.1f} mm from the target "
            "when the run stopped"
        )
    return "not measured"


def run_tpgmm_on_arm(
    model: TPGMM,
    start=None,
    goal=None,
    quick: bool = False,
    partner=None,
    tank: bool = False,
    partner_stiffness: float | None = None,
) -> ExperimentResult:
    """One reproduction of the collaborative transport with the LWR4+ (report §1.3), by two
    controllers side by side: the time-driven MI and the skill that follows its partner.

    Eq. 1 adapts the model to the object's initial (frame 0) and target (frame 1) poses, GMR
    on time gives ζ̄_t and Σ̂_t on the scene's 10 s grid and the minimal-intervention plan
    (Eq. 2–9, the transport experiment's settings) its gains. The simulated partner carries
    the other end (:func:`compliant.sim.arm_reproductions.run_transport_on_arm`), on its
    nominal plan or departing from it as ``partner`` says. The same plan is run twice: indexed
    by the clock (``mi``, the report's method: a partner slower or faster than the
    demonstrations is pulled or pushed along) and by the partner's phase (``timefree``,
    :func:`partner_follower`: the phase slows, stops or catches up with the force the partner
    adds along the path).

    Parameters
    ----------
    model : TPGMM
        On [t, x, ẋ, f] in 2 frames (:func:`check_transport_model`).
    start, goal : Pose, optional
        Object poses on the table (positions in the arm scene's world frame [m], yaw [rad]);
        default the first demonstration's frames recorded in the model's info.
    quick : bool
        Passed on (one reproduction either way).
    partner : Variation, optional
        The partner's pace (``time_scale``), pause [s] and back-off [m]
        (:class:`compliant.sim.transport.Variation`); as demonstrated by default.
    partner_stiffness : float, optional
        The partner's grip stiffness [N/m] (``TransportScene.partner_stiffness``; 400 by
        default, the demonstrations').
        Both controllers pay their element's stiffness changes (and the work of K^P's skew
        part) from an energy tank (:class:`~compliant.policies.transport.MIElement`, floor
        the plan's smallest eigenvalue of sym(K^P), bounds 0.01 J and 1 J per kg, starting
        at 0.01 J; one tank a run). Default off: the report's law. With it, metrics hold
        ``tank``: the bounds, the floor [1/s²] and per controller (``mi``, ``timefree``) the
        tank's record (:meth:`~compliant.control.energy_tank.EnergyTank.record`; its
        ``coriolis_*`` fields count the skew part of K^P) and ``energy_excess_J`` (the
        most energy the element created over any interval of the run,
        :func:`~compliant.gains.passivity.largest_rise`).

    Returns
    -------
    ExperimentResult
        ``name="simulate"``; metrics ``mi`` and ``timefree``, each those of
        ``run_transport_on_arm`` (``placement_error_m``, ``carry_peak_force_N``, ...) with
        ``diverged``, ``failure`` (why that run failed, :mod:`compliant.sim.failure`) and
        ``wall_time_s``; ``timefree`` also ``phase_delay_s`` (how far its phase fell behind
        the clock by the end [s]: the time it waited for its partner). At the top level the
        ``mi`` scores (the report's method, as this command reported before it ran both),
        except ``diverged`` and ``failure``, which cover both runs; ``partner`` (the
        variation, with ``stiffness_N_per_m``), ``input_weights``, ``settings``. Every
        controller's metrics hold ``partner_peak_force_N`` (the largest force on the
        partner's hand; a contact above its ISO/TS 15066 limit fails the run). Claims: the
        skill that follows its partner places the robot's handle within
        :data:`PLACEMENT_TOLERANCE`; with the partner as demonstrated the time-driven MI does
        too, and with a partner who departs from it, the follower's carry peak force is
        below the time-driven MI's. A claim does not hold when a run it rests on failed.
        ``data``: ``log``, ``zeta_bar`` (the reference the time-driven MI used at each tick),
        ``scene``, ``start``, ``goal`` and ``timefree`` (the same for the follower, with
        ``phase`` [s] per tick).
    """
    from compliant.policies.transport import mi_controller
    from compliant.sim.arm_transport import ArmTransportWorld
    from compliant.sim.transport import TransportScene, Variation, pregrasp

    if not isinstance(tank, bool):
        raise ValueError(f"tank: expected True or False, got {tank!r}")
    check_transport_model(model)
    if partner is None:
        partner = Variation()
    elif not isinstance(partner, Variation):
        raise ValueError(f"partner: expected a Variation, got {type(partner).__name__}")
    start, goal = transport_poses(model, start, goal)
    scene = TransportScene()
    if partner_stiffness is not None:
        if not (isinstance(partner_stiffness, int | float) and partner_stiffness > 0):
            raise ValueError(
                f"partner_stiffness: expected a grip stiffness > 0 N/m, got {partner_stiffness!r}"
            )
        scene = replace(scene, partner_stiffness=float(partner_stiffness))
    world = ArmTransportWorld(scene)
    for name, p in (("start_pose", start), ("goal_pose", goal)):
        try:  # where the robot's hand waits before the grasp and after the release
            world.hand_configuration(pregrasp(scene, p, -1.0))
        except ValueError as exc:
            raise ValueError(
                f"{name}: the robot's handle of an object at {np.round(p.position, 3).tolist()} m,"
                f" yaw {math.degrees(p.yaw):.1f}° is out of the arm's reach ({exc})"
            ) from exc
    zeta_bar, plan, inputs = _transport_plan(model, scene, start, goal)
    run = {"start": start, "goal": goal, "zeta_bar": zeta_bar, "plan": plan, "partner": partner}
    lead = _tanked_transport(scene.dt, follow=False) if tank else mi_controller
    mi, mi_log, leader = _run_controller(model, scene, run, lead, quick)
    if tank:
        follow = _tanked_transport(scene.dt, follow=True, model=model)
    else:
        follow = partial(partner_follower, dt=scene.dt, model=model)
    tf, tf_log, follower = _run_controller(model, scene, run, follow, quick)
    phase = np.asarray(getattr(follower, "phases", []), dtype=float)
    if phase.size:
        tf["phase_delay_s"] = float(tf_log.t[len(phase) - 1] + scene.dt - phase[-1])
    failure = [f"mi: {r}" for r in mi["failure"]] + [f"timefree: {r}" for r in tf["failure"]]
    metrics = {**mi, "mi": mi, "timefree": tf, "diverged": bool(failure), "failure": failure}
    metrics["partner"] = {
        "pace": float(partner.time_scale),
        "pause_s": float(partner.pause),
        "back_m": float(partner.back),
        "stiffness_N_per_m": float(scene.partner_stiffness),
        "description": describe_partner(partner, scene.partner_stiffness),
    }
    metrics["input_weights"] = inputs
    if tank:
        metrics["tank"] = _transport_tank_metrics(plan, {"mi": leader, "timefree": follower})
    metrics["settings"] = {
        "robot": "lwr4",
        "start_pose": [*start.position.tolist(), float(start.yaw)],
        "goal_pose": [*goal.position.tolist(), float(goal.yaw)],
        "partner": describe_partner(partner, scene.partner_stiffness),
        "controllers": dict(TRANSPORT_CONTROLLERS),
        "duration_s": float(mi_log.t[-1]) if mi_log is not None else float(scene.duration),
        "dt_s": float(scene.dt),
    }
    metrics["carry_peak_force_ratio"] = float(
        tf["carry_peak_force_N"] / mi["carry_peak_force_N"]
        if mi["carry_peak_force_N"] > 0
        else float("nan")
    )
    claims = _transport_claims(mi, tf, mi_log, tf_log, goal, _as_demonstrated(partner))
    data = {"log": mi_log, "scene": scene, "start": start, "goal": goal}
    n = len(mi_log.t) if mi_log is not None else len(zeta_bar)
    data["zeta_bar"] = _held(zeta_bar, np.arange(n))
    n = len(tf_log.t) if tf_log is not None else len(zeta_bar)
    data["timefree"] = {
        **{k: data[k] for k in ("scene", "start", "goal")},
        "log": tf_log,
        "zeta_bar": _held(zeta_bar, _phase_ticks(phase, scene.dt, n)),  # the followed ζ̄
        "phase": phase,
    }
    summary = (
        "A TP-GMM + minimal-intervention transport skill on the simulated LWR4+: the model "
        "adapted to the object's initial and target poses (Eq. 1), GMR on time, the MI plan "
        "through the operational-space law. The partner: "
        + describe_partner(partner, scene.partner_stiffness)
        + ". Two controllers on the same plan: "
        + "; ".join(f"`{k}`, {v}" for k, v in TRANSPORT_CONTROLLERS.items())
        + ". The phase delay is how far the follower's phase fell behind the clock by the "
        "end: the time it waited for its partner."
        + (_transport_tank_sentence(metrics["tank"]) if tank else "")
        + _failure_sentence(failure)
        + "\n\n"
        + "\n".join(transport_table(metrics))
    )
    return ExperimentResult("simulate", metrics, claims=claims, data=data, summary=summary)


def _tanked_transport(dt: float, follow: bool, model=None):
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


def _transport_tank_metrics(plan, elements: dict) -> dict:
    """``run_tpgmm_on_arm(tank=True)``'s ``metrics["tank"]``: bounds [J per kg], floor
    [1/s²], and per controller the tank's record and the element's energy excess [J]."""
    from compliant.policies.transport import MI_TANK_ENERGY, mi_stiffness_floor

    out = {
        "energy_min_J": MI_TANK_ENERGY[0],
        "energy_max_J": MI_TANK_ENERGY[1],
        "energy_initial_J": MI_TANK_ENERGY[0],
        "stiffness_floor_per_s2": mi_stiffness_floor(plan)[0],
    }
    for name, element in elements.items():
        if element is None:  # the pose was out of reach: nothing ran
            out[name] = None
            continue
        E = element.energy_excess()
        out[name] = {
            **element.record(),
            "energy_excess_J": largest_rise(E),
        }
    return out


def _transport_tank_sentence(m: dict) -> str:
    runs = {k: m[k] for k in ("mi", "timefree") if m.get(k)}
    return (
        " Both controllers pay every change of their stiffness sym(K^P) and the work of its "
        f"skew part from an energy tank (floor {m['stiffness_floor_per_s2']:.0f} 1/s², "
        f"{m['energy_min_J']:g} to {m['energy_max_J']:g} J per kg), and apply the damper's "
        "drift K^V(x̄̇ − dx̄/dt) only from what the tank discards at its cap; it refused "
        + ", ".join(f"{r['refused_ticks']} ticks ({k})" for k, r in runs.items())
        + "."
    )


def _transport_claims(mi, tf, mi_log, tf_log, goal, as_demonstrated: bool) -> list[Claim]:
    """The claims of :func:`run_tpgmm_on_arm`, each void when a run it rests on failed."""
    from compliant.results import void_claims

    tol = f"{PLACEMENT_TOLERANCE * 1e3:g} mm"
    claims = void_claims(
        [
            Claim(
                f"the skill that follows its partner places the robot's handle within {tol} "
                "of its target",
                _placement_text(tf, tf_log, goal),
                bool(tf["placement_error_m"] <= PLACEMENT_TOLERANCE),
            )
        ],
        tf["failure"],
        "the follower's run",
    )
    if as_demonstrated:
        claim = Claim(
            f"the time-driven MI places the robot's handle within {tol} of its target",
            _placement_text(mi, mi_log, goal),
            bool(mi["placement_error_m"] <= PLACEMENT_TOLERANCE),
        )
        return claims + void_claims([claim], mi["failure"], "the time-driven MI's run")
    mi_f, tf_f = mi["carry_peak_force_N"], tf["carry_peak_force_N"]
    claim = Claim(
        "with a partner who departs from the demonstrations, following it lowers the carry "
        "peak force below the time-driven MI's",
        f"{tf_f:.1f} N against {mi_f:.1f} N (the time-driven MI places the handle "
        f"{mi['placement_error_m'] * 1e3:.1f} mm off)",
        bool(tf_f < mi_f),
    )
    claim = void_claims([claim], mi["failure"], "the time-driven MI's run")
    return claims + void_claims(claim, tf["failure"], "the follower's run")
