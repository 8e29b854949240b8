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
  :func:`~compliant.data.synthetic.point_to_point_3d`) runs as it is. The run is
  :mod:`compliant.sim.seds_on_arm`'s, its reference and controller
  :mod:`compliant.policies.stiffness_skill`'s.
* **TP-GMM + minimal intervention** (report §1): :func:`run_tpgmm_on_arm`, a reproduction of
  the collaborative transport for given object poses through
  :func:`compliant.sim.arm_reproductions.run_transport_on_arm`, with a partner as
  demonstrated or at its own pace, pausing or backing off; the same plan is run indexed by the
  clock (the report's time-driven MI) and by the partner's phase (the skill that follows its
  partner, :class:`~compliant.policies.transport.PartnerPhase`), side by side. The runs are
  :mod:`compliant.sim.tpgmm_on_arm`'s, the plan and its controllers
  :mod:`compliant.policies.transport_controllers`'.

This module is what a user calls: each run goes down the layers from here and does not come
back. The names of those modules that callers have always imported from here (``Impulse``,
``seds_reference``, ``transport_table``, ...) are handed on (:data:`__all__`).

Model files are read with :func:`load_model`, which dispatches on the file's ``kind`` and
never unpickles (see :mod:`compliant.data.io`). The ``info`` dict a model file carries is
user-controlled JSON: everything read from it is checked (:mod:`compliant.models.info`) and a
malformed entry raises a ``ValueError`` naming the file.
"""

from __future__ import annotations

import os
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from compliant.checks import check_int
from compliant.data import DemoSet, load_npz, read_csv
from compliant.gains.stiffness import StiffnessMap
from compliant.models import DMP, GMM, LPVDS, SEDS, TPGMM, TPHSMM, QuaternionDMP
from compliant.models.guards import DemonstrationDirectionWarning, mean_cosine
from compliant.models.info import INFO_MAX_DEMOS, INFO_MAX_POINTS, info_array, info_paths
from compliant.models.seds import SEDSConvergenceWarning, select_components
from compliant.policies.stiffness_skill import (
    MAX_DURATION,
    MAX_DURATION_QUICK,
    SETTLE_DISTANCE,
    SETTLE_MARGIN,
    SETTLE_MARGIN_QUICK,
    seds_reference,
    settle_time,
)
from compliant.policies.transport_controllers import partner_follower

# Its old private name, for `compliant.export` and the tests that import it from here.
from compliant.policies.transport_controllers import transport_plan as _transport_plan  # noqa: F401
from compliant.results import ExperimentResult
from compliant.sim.pose_skill import is_pose_skill, run_pose_skill
from compliant.sim.seds_on_arm import (
    DEFAULT_IMPULSE_DURATION,
    DEFAULT_STIFFNESS,
    GOAL_TOLERANCE,
    N_REACH_CHECKS,
    ROBOTS,
    TIMING_WINDOW,
    Impulse,
    run_failure,
    run_seds_skill,
    seds_start,
)
from compliant.sim.tpgmm_on_arm import (
    PLACEMENT_TOLERANCE,
    TRANSPORT_CONTROLLERS,
    TRANSPORT_FIELDS,
    check_transport_model,
    describe_partner,
    pose,
    pose_from_info,
    run_transport_skill,
    transport_poses,
    transport_table,
)

__all__ = [
    "DEFAULT_IMPULSE_DURATION",
    "DEFAULT_STIFFNESS",
    "GOAL_TOLERANCE",
    "INFO_MAX_DEMOS",
    "INFO_MAX_POINTS",
    "KINDS",
    "MAX_DURATION",
    "MAX_DURATION_QUICK",
    "N_REACH_CHECKS",
    "PLACEMENT_TOLERANCE",
    "ROBOTS",
    "SETTLE_DISTANCE",
    "SETTLE_MARGIN",
    "SETTLE_MARGIN_QUICK",
    "TIMING_WINDOW",
    "TRANSPORT_CONTROLLERS",
    "TRANSPORT_FIELDS",
    "FitReport",
    "Impulse",
    "StiffnessMap",
    "check_transport_model",
    "demo_info",
    "describe_partner",
    "fit_dmp",
    "fit_lpvds",
    "fit_quaternion_dmp",
    "fit_seds",
    "frames_info",
    "info_array",
    "info_paths",
    "is_pose_skill",
    "load_demos",
    "load_model",
    "partner_follower",
    "pose",
    "pose_from_info",
    "run_failure",
    "run_pose_on_arm",
    "run_seds_on_arm",
    "run_tpgmm_on_arm",
    "seds_reference",
    "seds_start",
    "settle_time",
    "transport_poses",
    "transport_table",
    "velocities_source",
]

#: What :func:`load_model` reads, by the ``kind`` recorded in the file.
KINDS = {
    "GMM": GMM,
    "TPGMM": TPGMM,
    "TPHSMM": TPHSMM,
    "SEDS": SEDS,
    "LPVDS": LPVDS,
    "DMP": DMP,
    "QuaternionDMP": QuaternionDMP,
    "DemoSet": DemoSet,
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


def fit_lpvds(
    demos: DemoSet,
    n_components: int | str = "auto",
    target=None,
    reg: float = 1e-6,
    max_components: int = 15,
    random_state=0,
    source: str | os.PathLike = "",
    velocities: str = "file",
) -> FitReport:
    """Fit :class:`~compliant.models.LPVDS` on the positions x and velocities ẋ of ``demos``
    (K ``"auto"``: the minimum of the BIC curve of a GMM on x, K = 1 … ``max_components``);
    arguments and report as :func:`fit_seds`.

    Raises
    ------
    ValueError
        As :meth:`LPVDS.fit` (a failed solve or stability check included).
    """
    X, lengths = demos.stack(("x",))
    dX, _ = demos.stack(("dx",))
    model = LPVDS(
        n_components=n_components,
        target=target,
        reg=reg,
        max_components=max_components,
        random_state=random_state,
    ).fit(X, dX, lengths)
    d = demos.n_dims
    info: dict[str, Any] = {
        "fields": ["x", "dx"],
        "dims": [f"x_{i}" for i in range(d)] + [f"dx_{i}" for i in range(d)],
        "units": "positions [m], velocities [m/s]",
        "components": (
            {"selected_by": "user"}
            if model.bic_ is None
            else {"selected_by": "BIC minimum of a GMM on x", "bic": model.bic_.tolist()}
        ),
        **demo_info(demos, source),
        "velocities": str(velocities),
        "target_m": model.target_.tolist(),
        "velocity_agreement_cosine": mean_cosine(model.predict(X), dX),
    }
    return FitReport(model, info, _lpvds_lines(model, info, len(demos), len(X)))


def _lpvds_lines(model: LPVDS, info: dict, n_demos: int, n_samples: int) -> list[str]:
    """The printed report of :func:`fit_lpvds` (a warning also kept in ``info``)."""
    k, d = model.A_.shape[:2]
    lines = []
    if model.bic_ is not None:
        lines.append(
            f"K = {k} at the minimum of the BIC curve (candidates 1–{len(model.bic_)}: GMM on x)"
        )
    lines.append(
        f"fitted LPV-DS with K={k} on {n_demos} demonstrations, {n_samples} samples, d={d}; "
        f"velocities from the {info['velocities']}; {model.fit_time_:.2f} s"
    )
    lines.append(
        f"target {np.array2string(model.target_, precision=4)} m; stable with respect to "
        f"V = (x − x*)ᵀP(x − x*), P eigenvalues "
        f"{np.array2string(np.linalg.eigvalsh(model.P_), precision=3)} (α = {model.p_blend_:g} "
        f"of the estimated P): max eig(A_kᵀP + P A_k) = "
        f"{model.lyapunov_eigenvalues_.max():.3g} 1/s, rate {model.stability_rate_:.3g} 1/s"
    )
    agreement = info["velocity_agreement_cosine"]
    lines.append(
        f"the fitted velocities at the demonstrated positions point as the demonstrated ones "
        f"with mean cosine {agreement:.3f} (1: the same directions, −1: opposite)"
    )
    if agreement < 0:
        sentence = (
            f"the fitted velocities point against the demonstrated ones on average (mean "
            f"cosine {agreement:.3f}): the model does not imitate these demonstrations"
        )
        info.setdefault("warnings", []).append(sentence)
        lines.append(f"warning: {sentence}")
    return lines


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


# ---------------------------------------------------------------------- running on the arm
def run_seds_on_arm(
    seds: SEDS,
    smap: StiffnessMap | None = None,
    start=None,
    impulse: Impulse | None = None,
    duration: float | None = None,
    quick: bool = False,
    robot: str = "lwr4",
    tank: bool = False,
    orientation=None,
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
    orientation : GMM or SedsOrientation, optional
        The tool's orientation learned as a function of position
        (:mod:`compliant.policies.seds_orientation`): a GMM on [x, quat] ∈ R³ × S³ fitted to
        the same demonstrations (``fit gmm --fields x,quat``). Each tick the flange is held at
        q̄(x_d) (ω_d from its change along the reference) with K_R =
        ``RotationalStiffnessMap()``(Σ_q(x_d)), beside K(x); the metrics then hold
        ``orientation`` (errors against q̄(x_d) [deg], the turn, the K_R range) and a claim
        (within 5° along the run). With ``tank`` the tank pays K_R's changes too (floor: the
        rotational map's s_min). Default: the tool held pointing down.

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
    return run_seds_skill(seds, smap, start, impulse, duration, quick, robot, tank, orientation)


def run_pose_on_arm(
    model, quick: bool = False, robot="lwr4", tank: bool = False, start=None, goal=None
):
    """Run a learned full-pose skill on a simulated arm: position and orientation tracked by
    the Cartesian impedance (issue 22 §4; :mod:`compliant.sim.pose_skill`).

    Parameters
    ----------
    model : GMM or QuaternionDMP
        A GMM on R¹ × R³ × S³ (``fit gmm --fields t,x,quat``, positions and flange
        orientations in the arm's base frame): GMR on t gives x̄(t), q̄(t) and Σ̂(t), the
        stiffness K(t) comes from its position block (the SEDS skill's map, σ rescaled along
        the path) and K_R(t) from its orientation block (``RotationalStiffnessMap()``). A
        QuaternionDMP: its rollout is the orientation, the flange's position is held at the
        arm's home, K and K_R are constants (the file stores no schedule). A TP-GMM on
        [t, x, quat]: its product (Eq. 1 on the manifold) in the frames below, then as a GMM.
    quick : bool
        Hold the last pose 0.3 s instead of 1 s.
    robot : {"lwr4", "wam"} or path
        As :func:`run_seds_on_arm`; on the WAM K_R is scaled by 0.1 for its light wrist.
    tank : bool
        Pay every change of K and K_R from an energy tank (floors 50 N/m and 3 N·m/rad);
        its record is ``metrics["tank"]["run"]``.
    start, goal : array_like, shape (3,), optional
        A TP-GMM's frames 0 and 1 as x, y, yaw [m, m, rad] in the arm's base frame (turned
        about z, at the height of the first demonstration's frame); default the first
        demonstration's frames recorded in the file.

    Returns
    -------
    ExperimentResult
        ``name="simulate"``; metrics ``position_error_max_m``, ``orientation_error_max_deg``
        (and RMS, final), ``reference_turn_deg``, the stiffness ranges, ``energy_excess_J``,
        ``diverged``, ``failure``, ``settings``; claims: the orientation followed within 5°
        along the run, and the last pose reached (5 mm, 2°); void when the run failed.

    Raises
    ------
    ValueError
        Naming ``MODEL`` for a model that is not a full-pose skill (or whose poses the arm
        cannot reach), ``robot`` for an unknown arm, ``tank`` for a non-bool, ``start_pose``
        or ``goal_pose`` for a bad pose or one given to a skill without frames.
    """
    return run_pose_skill(model, quick, robot, tank, start, goal)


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
    # Looked up here at each call: replacing skills.partner_follower changes the follower run.
    return run_transport_skill(
        model, start, goal, quick, partner, tank, partner_stiffness, follower=partner_follower
    )
