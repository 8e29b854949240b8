"""Per-tick transport policies (report §1.2): a learnt model and its gains → u at every step.

``u = controller(step, x, ẋ, f)`` is the robot's input of Eq. 3 [m/s²], for the task-space
world (:func:`compliant.sim.transport.simulate`) and the arm
(:func:`compliant.sim.arm_transport.simulate_on_arm`) alike.
"""

from __future__ import annotations

import math
from typing import Protocol

import numpy as np

from compliant.checks import as_float_array, check_positive
from compliant.data.frame import pose_frames
from compliant.gains.minimal_intervention import MIPlan
from compliant.gains.online import OnlineReference
from compliant.models import TPGMM, TPHSMM


class Pose(Protocol):  # the simulation's Pose is one; that layer is above this one
    position: np.ndarray  # (d,) [m]

    def rotation(self) -> np.ndarray: ...  # (d, d)


class TimeGrid(Protocol):  # what reference() reads of a scene
    times: np.ndarray  # (T,) [s]


#: The transport data layout: time, hand position, velocity and sensed force.
FIELDS = ("t", "x", "dx", "f")
#: The time-free layout of the TP-HSMM: the same without time.
STATE_FIELDS = ("x", "dx", "f")

#: Variances added to Σ̂_t before inversion (Eq. 5) [m², m²/s², N²]: the resolution below
#: which a demonstrated variability is not believed: 1 mm, 3 cm/s and 0.2 N. Hands guided by
#: people differ in speed by more than 3 cm/s between repetitions of the same path; trusting
#: a smaller velocity spread makes K^V several hundred 1/s (see the closing note of issue 3).
MI_FLOORS = np.array([1e-6] * 3 + [9e-4] * 3 + [0.04] * 3)


def frames_for(start: Pose, goal: Pose, fields=FIELDS) -> tuple[np.ndarray, np.ndarray]:
    """Frame arrays of the [t, x, ẋ, f] layout (or ``fields``): A (2, D, D), b (2, D).

    Each pose is read through its ``position`` (d,) and ``rotation()`` (d, d): the arrays are
    those of ``pose.frame().expand(fields)`` (``Pose.frame`` is ``Frame.from_pose(position,
    rotation())``), bit for bit, with the same refusals, built by
    :func:`compliant.data.frame.pose_frames` without the Frame objects — a loop that reads the
    frames from measured poses calls this every tick.
    """
    return pose_frames((start.position, goal.position), (start.rotation(), goal.rotation()), fields)


def reference(model: TPGMM, scene: TimeGrid, start: Pose, goal: Pose):
    """ζ̄_t and Σ̂_t on the simulation grid for new frames: Eq. 1, then GMR on time."""
    A, b = frames_for(start, goal)
    gmr = model.product(A, b).regress([0], list(range(1, 10)))
    return gmr.predict(scene.times[:, None])


def mi_controller(plan: MIPlan):
    """Eq. 7 along a time-driven plan; past the plan's end (a partner slower than the
    demonstrations) its clock has run out and it holds its last step."""
    from compliant.policies.transport_kernel import measured, mi_command, plan_arrays

    K, zeta_bar, u_ff = plan_arrays(plan)
    last = len(zeta_bar) - 1

    def control(i, x, dx, f):
        return mi_command(K, zeta_bar, u_ff, min(i, last), 1.0, *measured(x, dx, f))

    return control


class PartnerPhase:
    """The phase of a learnt transport set by the partner's progress, not by a clock.

    φ [s] is a point of the demonstrated timeline: the reference, its covariance and the
    minimal-intervention gains at φ are those the time-driven plan has at t = φ. The phase is a
    passive first-order admittance on its rate ρ = dφ/dt, driven by the force at the grasp that
    the demonstrations did not predict, read along the direction the partner can push the
    reference along::

        τ_ρ ρ̇ = ρ* − ρ,   ρ* = clip(1 + p/F₀, ρ_min, ρ_max),   φ̇ = ρ,

        q = e_h·ĉ_h + e_z ĉ_z,   but q = e_h·ĉ_h where e pulls down (e_z ≤ 0),
                                 |e_h·ĉ_h| > κσ and e_z ĉ_z has the other sign,   e = f − f̄(φ),
        p = sign(q) max(|q| − κ σ(φ), 0),   σ(φ)² = ĉᵀ Σ̂_ff(φ) ĉ,

    while the reference moves at φ (its local speed ‖x̄(φ+g) − x̄(φ−g)‖ / 2g above v_min,
    g = :attr:`SPEED_SPAN`) and the robot holds something (‖f‖ > f_c); ρ* = 1 where it
    holds nothing (nobody but the robot moves the phase: the reach, a free hand) or the
    reference rests; and ρ* = 0 where the robot still holds something within Δ of the
    demonstrations' release (the last step of ζ̄ with ‖f̄‖ > f_c, :func:`released_step`;
    within Δ of it GMR's mean already blends in the retreat): the phase waits for the partner
    to let go instead of retreating with the object (a partner faster than the demonstrations
    puts the object down early and holds it until the demonstrated release: measured, seed 3,
    pace 0.7, the handle dragged 20 mm off without this rule, 5.2 mm with it). Subscripts h
    and z are the horizontal (x, y) and vertical parts (z up, as in both transport worlds).

    **The direction.** A partner ahead of (or behind) the robot's phase by δ holds the object
    where the reference would put it at φ + δ: the object is displaced along the chord
    x̄(φ + δ) − x̄(φ), not along a tangent at φ. ĉ is the unit chord across [φ − Δ, φ + Δ]
    (``chord_span`` Δ; the lead's chord and the lag's, summed). The tangents the former law
    used misread the partner: GMR's velocity x̄̇ is not the rate dx̄/dφ at which the reference
    moves when the phase moves (they differ by up to 0.33 m/s on the demonstrated poses of the
    quick seed 0 and by 3.9 m/s on its extrapolated one), and dx̄/dφ itself swings as GMR's
    mean passes from one component to the next (up to 144° from the object path's direction,
    seed 0, against 26° for the chord over ±0.5 s). A model gives Δ (:meth:`from_model`): twice
    the median temporal standard deviation of its components, the time over which GMR's mean
    crosses one component (0.50 s for the transport experiment's K = 12 models).

    **The sign.** The lift is a hill: the reference rises to an apex and comes down. A partner
    whose end is above the robot's (the unpredicted force pulls the robot up) is on the robot's
    side of the apex — ahead before it, behind past it — and the whole chord reads that right.
    A partner whose end is below may be on either side: before the apex a partner behind and
    one ahead past the apex both pull the level object down, and with the robot's reference
    just before its apex that pull outweighs the rest (measured, seed 3's extrapolated pose at
    pace 0.7: e = (4.5, 9.9, −71.4) N, ĉ = (−0.31, 0.93, 0.22): e·ĉ = −7.8 N read the
    partner, 2 s ahead, as holding back, and the phase stopped for good while the partner
    carried on — the misreading the former law's 30 N guard let go of). For a pull down, the
    horizontal progress along the path, which does not change sign with the lead, gives the
    sign where it is above the dead band, and a vertical part of the other sign is dropped
    (there: +9.2 N, ahead); where the horizontal part is within the dead band (a steep lift or
    retreat) the vertical part decides. The horizontal part alone would not do: in this world a
    partner who moves across the bar's axis turns the bar and pushes the robot little (the
    grasps are points), so through a pause it let the robot overrun a waiting partner (seed 0,
    2500 N/m: 266 N on the partner's hand).

    **The scale.** κ σ(φ) is the part of the push the demonstrations' own force variability
    explains: Σ̂_ff(φ) is GMR's covariance of the force at φ (the reference's), and a push
    within κ = 3 standard deviations of it along ĉ moves nothing. Where the humans' lift or
    release of their share varies between demonstrations (σ up to 2.5 N at the grasp and the
    placement) this keeps the force ramp from reading as a lead or lag; in the carry, where
    the demonstrations agree to the sensor's noise (σ ≈ 0.15 N), nearly the whole push counts.
    F₀ is the push beyond that which stops the phase (forward: doubles its rate).

    **Passivity and bounds.** With u = ρ − 1 and u* = ρ* − 1 the law is the mass–damper
    M u̇ = F₀ u* − F₀ u on the phase port (F₀ u*, u), M = τ_ρ F₀ (Hogan's admittance with the
    clock's rate as its rest): d/dt ½ M u² = F₀ u* u − F₀ u² ≤ F₀ u* u, and u* has the sign
    of p with |u*| ≤ |p|/F₀, so the phase never returns more energy than the push supplied (its
    backward-Euler step keeps the inequality tick by tick: ``tests/test_partner_phase.py``).
    ρ stays in [ρ_min, ρ_max] whatever the force, and a waiting partner's force holds the
    phase (ρ ≤ 0 once it passes F₀ beyond the dead band) whatever its size: no force is
    ignored. (The former law ignored a lagging partner's
    force above 30 N, which let it crush a firm partner: 183 N on the partner's hand at
    1200 N/m through a 2 s pause, seed 0.)

    Why the force and not the HSMM's emission on [x, ẋ, f]: the robot tracks its own
    reference, so its position and velocity confirm whatever phase it believes (the
    TP-HSMM's activation stalls in its first state; see :class:`TransportSkill`). The force
    is what the partner adds and the robot's reference does not explain.

    Parameters
    ----------
    dt : float
        Control tick [s].
    push_scale : float
        F₀ [N]: the push beyond the dead band that stops the phase.
    rate_bounds : (float, float)
        ρ_min < 1 < ρ_max. The defaults, −1 and 3, let the phase follow a partner who backs off
        at the demonstrated speed and catch up with one who carries twice as fast as the
        demonstrations (pace 0.5): measured with ρ_max = 2, seed 0 at pace 0.5, the carry peak
        force was 1.88× its own at the demonstrated pace (2.78× at 2500 N/m); with 3, 1.33×
        (1.65×).
    chord_span : float
        Δ [s]: half the span of the chord that gives the direction.
    min_speed : float
        v_min [m/s]: below this local speed of the reference there is no path to push along.
    contact_force : float
        f_c [N]: below this sensed force the robot holds nothing (10× the force sensor's noise
        of the simulated world).
    deadband_sigmas : float
        κ ≥ 0: the dead band in standard deviations of the demonstrated force along ĉ.
    rate_time_constant : float
        τ_ρ [s] of the admittance (0: ρ = ρ*). A force sensor's noise and steps would
        otherwise step the reference velocity ρ x̄̇, which the damping K^V (≈ 330 1/s) turns
        into force: measured on the LWR4+ (seed 3, the former law), the carry peak force at the
        demonstrated pace was 27.4 N with τ_ρ = 0 and 21.9 N with 0.05 s.

    Attributes
    ----------
    phase, rate : float
        φ [s] and ρ.
    push : float
        p of the last tick [N] (0 where the phase ran free).
    direction, deadband, moving : ndarray
        ĉ (T, 3), κ σ (T,) [N] and the gate (T,) bool on the bound reference's grid.

    References
    ----------
    Rozo, L., Silvério, J., Calinon, S., & Caldwell, D. G. (2016). Learning controllers for
    reactive and proactive behaviors in human–robot collaboration. Frontiers in Robotics and
    AI 3:30 (the phase of a collaborative skill moved by the partner).
    Maeda, G., Ewerton, M., Neumann, G., Lioutikov, R., & Peters, J. (2017). Phase estimation
    for fast action recognition and trajectory generation in human–robot collaboration.
    International Journal of Robotics Research 36(13–14), 1579–1594 (the phase of a
    demonstrated movement estimated from the partner's observed progress).
    Hogan, N. (1985). Impedance control: an approach to manipulation. ASME Journal of Dynamic
    Systems, Measurement, and Control 107(1), 1–24; Colgate, J. E., & Hogan, N. (1988). Robust
    control of dynamically interacting systems. International Journal of Control 48(1), 65–88
    (an element that is passive at its port keeps the coupling with any passive partner
    stable).
    """

    #: Half-width [s] of the difference that gives the reference's local speed (the gate).
    SPEED_SPAN = 0.05

    def __init__(
        self,
        dt: float,
        push_scale: float = 5.0,
        rate_bounds=(-1.0, 3.0),
        chord_span: float = 0.5,
        min_speed: float = 0.02,
        contact_force: float = 2.0,
        deadband_sigmas: float = 3.0,
        rate_time_constant: float = 0.05,
    ):
        self.dt = check_positive("dt", dt)
        self.push_scale = check_positive("push_scale", push_scale)
        lo, hi = (float(v) for v in rate_bounds)
        if not lo < 1.0 < hi:
            raise ValueError(f"rate_bounds: expected ρ_min < 1 < ρ_max, got {rate_bounds!r}")
        self.rate_bounds = (lo, hi)
        self.chord_span = check_positive("chord_span", chord_span)
        self.min_speed = check_positive("min_speed", min_speed)
        self.contact_force = check_positive("contact_force", contact_force)
        self.deadband_sigmas = check_positive("deadband_sigmas", deadband_sigmas, allow_zero=True)
        if not rate_time_constant >= 0:
            raise ValueError(f"rate_time_constant: expected ≥ 0 s, got {rate_time_constant!r}")
        self.rate_time_constant = float(rate_time_constant)
        self._gain = self.dt / (self.rate_time_constant + self.dt)  # backward Euler
        self.reference = None
        self.phase, self.rate, self.push = 0.0, 1.0, 0.0

    @classmethod
    def from_model(cls, model, dt: float, **kwargs) -> PartnerPhase:
        """A phase whose ``chord_span`` is twice the median temporal standard deviation of
        ``model``'s components (a TP-GMM on [t, …]: frames do not transform time)."""
        cov = np.asarray(model.covariances_, dtype=float)
        span = 2.0 * float(np.median(np.sqrt(cov[..., 0, 0])))
        return cls(dt, chord_span=kwargs.pop("chord_span", span), **kwargs)

    def reset(self, reference=None, covariance=None) -> None:
        """Start at φ = 0, ρ = 1 on ``reference`` ζ̄ (T, 9) = [x̄, x̄̇, f̄] on the grid of ``dt``
        (the plan's), with ``covariance`` Σ̂ (T, 9, 9) or its force block (T, 3, 3) [N²] for
        the dead band (none without it). Without ``reference`` the one bound before is kept."""
        self.phase, self.rate, self.push = 0.0, 1.0, 0.0
        if reference is None:
            return
        ref = as_float_array("reference", reference, ndim=2, shape=(None, 9))
        if len(ref) < 2:
            raise ValueError(f"reference: expected at least 2 steps, got {len(ref)}")
        self.reference = ref
        self.direction, self.deadband, self.moving = path_directions(
            ref, self.dt, self.chord_span, self.min_speed, self.SPEED_SPAN
        )
        if covariance is not None:
            cov = np.asarray(covariance, dtype=float)
            if cov.ndim != 3 or cov.shape[0] != len(ref) or cov.shape[1:] not in ((9, 9), (3, 3)):
                raise ValueError(
                    f"covariance: expected shape ({len(ref)}, 9, 9) or ({len(ref)}, 3, 3), "
                    f"got {cov.shape}"
                )
            ff = cov[:, 6:9, 6:9] if cov.shape[1] == 9 else cov
            u = self.direction
            var = np.einsum("ti,tij,tj->t", u, ff, u)
            self.deadband = self.deadband_sigmas * np.sqrt(np.maximum(var, 0.0))
        # GMR's mean starts to leave the object within a chord span of the release.
        release = released_step(ref, self.contact_force)
        self.wait_step = max(release - round(self.chord_span / self.dt), 0)
        self._rows = (self.direction.tolist(), self.deadband.tolist(), self.moving.tolist())

    def advance(self, f: np.ndarray, zeta_bar: np.ndarray | None = None) -> float:
        """Move φ by one tick from the sensed force ``f`` (3,) [N]; ``zeta_bar`` (9,), the
        reference row at the current φ (default the bound reference's; an online reference
        whose frames moved passes its own, whose f̄ is then used). Returns the new φ [s]."""
        if self.reference is None:
            raise ValueError("reference: bind the plan's reference with reset(reference) first")
        direction, deadband, moving = self._rows
        j = min(round(self.phase / self.dt), len(moving) - 1)
        row = self.reference[j] if zeta_bar is None else zeta_bar
        # Python floats: at 1 kHz, NumPy's call overhead on 3-vectors would cost ~10 µs a tick.
        fbx, fby, fbz = row[6:9].tolist()
        fx, fy, fz = f.tolist()
        target, push = 1.0, 0.0
        holding = fx * fx + fy * fy + fz * fz > self.contact_force**2
        if holding and j >= self.wait_step:
            target = 0.0  # near the demonstrations' release: wait for the partner's
        elif holding and moving[j]:
            cx, cy, cz = direction[j]
            # The unpredicted force along the chord. A pull down is ambiguous over the hill of
            # the lift (the partner may be either side of it): there the horizontal part, the
            # carry's progress, gives the sign where it is above the dead band (class notes).
            q = (fx - fbx) * cx + (fy - fby) * cy
            vertical = (fz - fbz) * cz
            band = deadband[j]
            if fz > fbz or q * vertical >= 0.0 or abs(q) <= band:
                q += vertical
            excess = abs(q) - band
            if excess > 0.0:
                push = math.copysign(excess, q)
            target = min(
                max(1.0 + push / self.push_scale, self.rate_bounds[0]), self.rate_bounds[1]
            )
        self.push = push
        self.rate += self._gain * (target - self.rate)
        self.phase = max(self.phase + self.rate * self.dt, 0.0)
        return self.phase


def released_step(reference, contact_force: float) -> int:
    """The first step of ``reference`` ζ̄ (T, 9) after the last one whose expected force
    exceeds ``contact_force`` [N] (the demonstrations' release); T if it never does."""
    held = np.flatnonzero(np.linalg.norm(np.asarray(reference)[:, 6:9], axis=1) > contact_force)
    return int(held[-1]) + 1 if held.size else len(reference)


def path_directions(reference, dt: float, span: float, min_speed: float, speed_span: float):
    """The directions :class:`PartnerPhase` reads the push along, per step of ``reference``.

    Parameters
    ----------
    reference : ndarray, shape (T, 9)
        ζ̄ on a grid of ``dt`` [s].
    span, speed_span : float
        Half-widths [s] of the chord (Δ) and of the local speed's difference.
    min_speed : float
        [m/s].

    Returns
    -------
    direction : ndarray, shape (T, 3)
        ĉ = (x̄(φ+Δ) − x̄(φ−Δ)) / ‖·‖, the ends clipped to the grid (zero where it vanishes).
    deadband : ndarray, shape (T,)
        Zeros (filled from a covariance by :meth:`PartnerPhase.reset`).
    moving : ndarray, shape (T,), bool
        ‖x̄(φ+g) − x̄(φ−g)‖ / (2 g) > ``min_speed``, g = ``speed_span``, and ĉ defined.
    """
    x = np.asarray(reference, dtype=float)[:, :3]
    T = len(x)
    i = np.arange(T)
    k, g = max(1, round(span / dt)), max(1, round(speed_span / dt))
    chord = x[np.minimum(i + k, T - 1)] - x[np.maximum(i - k, 0)]
    length = np.linalg.norm(chord, axis=1)
    defined = length > 0.0
    direction = np.zeros_like(chord)
    direction[defined] = chord[defined] / length[defined, None]
    local = x[np.minimum(i + g, T - 1)] - x[np.maximum(i - g, 0)]
    speed = np.linalg.norm(local, axis=1) / (2 * g * dt)
    return direction, np.zeros(T), (speed > min_speed) & defined


def at_rate(zeta_bar: np.ndarray, u_ff: np.ndarray, rate: float):
    """A reference row [x̄, x̄̇, f̄] (9,) and its feed-forward u_ff (3,) [m/s²] for a phase
    moving at ``rate`` ρ: velocity ρ x̄̇; u_ff = x̄̈ − f̄ (Eq. 9's term for these references,
    see :func:`impedance_controller`) becomes ρ² x̄̈ − f̄, the expected force unchanged."""
    if rate == 1.0:
        return zeta_bar, u_ff
    row = zeta_bar.copy()
    row[3:6] *= rate
    f_bar = zeta_bar[6:9]
    return row, rate * rate * (u_ff + f_bar) - f_bar


def partner_controller(plan: MIPlan, phase: PartnerPhase):
    """Eq. 7 along a time-driven plan indexed by the partner's phase φ instead of the clock.

    The phase is bound to the plan's reference and covariance (``phase.reset(plan.zeta_bar,
    plan.covariance)``). The plan's step at φ (its grid is ``phase.dt``) gives ζ̄, K and
    u_ff: no Riccati solve
    per tick, and the gains are exactly the plan's at that point of the demonstrated timeline
    (the phase changes where along it the robot is, not the covariance that set the gains).
    The reference moves at the phase's rate ρ, so its velocity is ρ x̄̇ and the acceleration in
    the feed-forward ρ² x̄̈ (:func:`at_rate`): a reference that stops while its velocity still
    says 0.2 m/s would have the damping K^V (≈ 330 1/s) push the object on into a partner who
    has stopped. Records φ and ρ at every tick in ``control.phases`` and ``control.rates``
    (lists) for the figures.
    """
    from compliant.policies.transport_kernel import measured, mi_command, plan_arrays

    K, zeta_bar, u_ff = plan_arrays(plan)
    last = len(zeta_bar) - 1
    phase.reset(zeta_bar, plan.covariance)

    def control(i, x, dx, f):
        j = min(round(phase.phase / phase.dt), last)
        u = mi_command(K, zeta_bar, u_ff, j, phase.rate, *measured(x, dx, f))
        phase.advance(f, zeta_bar[j])
        control.phases.append(phase.phase)
        control.rates.append(phase.rate)
        return u

    control.phases, control.rates = [], []
    return control


#: The tank on the MI element (:class:`MIElement`): bounds [J per kg of the unit
#: apparent mass], the defaults of :class:`~compliant.control.energy_tank.EnergyTank`; it
#: starts at the lower bound and fills by the damping K^V's dissipation.
MI_TANK_ENERGY = (0.01, 1.0)
#: The floor is this fraction below the plan's smallest eigenvalue of sym(K^P), so that every
#: sym(K^P) − floor is positive semi-definite despite rounding in the tank's check.
MI_FLOOR_MARGIN = 1e-6


def mi_stiffness_floor(plan: MIPlan) -> tuple[float, int]:
    """The tank's constant stiffness for a plan: ``k_c`` [1/s²] with k_c I ⪯ sym(K^P_t).

    k_c = (1 − :data:`MI_FLOOR_MARGIN`) min_t λ_min(sym K^P_t). If some sym(K^P_t) is not
    positive definite (not seen on the transport's plans: their λ_min is 180–310 1/s²), k_c
    comes from the smallest *positive* λ_min of the plan instead, and the steps below it are
    counted: :class:`MIElement` raises their eigenvalues to k_c (a stiffening the plan
    did not ask for, stated in its docstring) so that the tank's fallback stays below every
    desired stiffness.

    Returns
    -------
    floor : float
        k_c [1/s²] (N/m per kg).
    n_clipped : int
        Steps whose sym(K^P) has an eigenvalue below k_c (0 when all are positive definite).

    Raises
    ------
    ValueError
        ``plan``: no step has a positive definite sym(K^P).
    """
    lam = np.linalg.eigvalsh(_sym(plan.KP))[:, 0]
    positive = lam[lam > 0.0]
    if positive.size == 0:
        raise ValueError(
            "plan: no step's symmetric part of K^P is positive definite (largest λ_min "
            f"{lam.max():.3g} 1/s²); the tank has no stiffness to fall back on"
        )
    floor = (1.0 - MI_FLOOR_MARGIN) * float(positive.min())
    return floor, int(np.count_nonzero(lam < floor))


def mi_tank(plan: MIPlan, dt: float, energy_max: float = MI_TANK_ENERGY[1]):
    """An :class:`~compliant.control.energy_tank.EnergyTank` for the MI element of ``plan``:
    floor :func:`mi_stiffness_floor` times I, bounds :data:`MI_TANK_ENERGY` [J per kg] (or
    the cap ``energy_max``), control period ``dt`` [s].

    The cap decides how much of the damper's dissipation the stiffness can bank and how much
    overflows to pay the drift of the damper's reference (:class:`MIElement`, 4). Measured on
    the LWR4+ (``run_transport(quick=True)``, seed 0, the extrapolated reproduction, whose
    reference x̄ runs up to 3.9 m/s off its velocity x̄̇ around t = 0.6 s): with the 1 J/kg cap
    the tank refuses 528 of 10 001 ticks, applies the drift at an RMS of 32 m/s² (of 74.5
    planned) and the handle is placed 1.8 mm off (RMS tracking 11.9 mm; 27.6 mm without a
    tank); with 10 J/kg the same 528 ticks, the drift at 23 m/s², 1.8 mm, but the torque
    stays saturated for 0.054 s and the run fails; with 100 J/kg the tank never overflows,
    the drift is never applied, and the torque saturates for 0.058 s (the run fails). Before
    the drift was paid (it was applied outside the tank) the 1 J/kg cap refused 2776 ticks and
    placed the handle 41.5 mm off. The default stays the tank's default (1 J, here per kg)
    rather than a value chosen to make a claim hold.
    """
    from compliant.control.energy_tank import EnergyTank

    lo = MI_TANK_ENERGY[0]
    return EnergyTank(mi_stiffness_floor(plan)[0], energy_min=lo, energy_max=energy_max, dt=dt)


def _sym(A: np.ndarray) -> np.ndarray:
    return 0.5 * (A + np.swapaxes(A, -1, -2))


def _clip_below(K: np.ndarray, floor: float) -> np.ndarray:
    """Symmetric matrices (T, 3, 3) with their eigenvalues raised to at least ``floor``."""
    lam, V = np.linalg.eigh(K)
    if lam.min() >= floor:
        return K
    return np.einsum("tij,tj,tkj->tik", V, np.maximum(lam, floor), V)


class MIElement:
    """Eq. 7 one tick at a time, its impedance element recorded and, with a tank, passive.

    The element is the virtual spring-damper per unit mass between the hand and its
    reference: x̃ = x − x̄, ẋ̃ = dx̃/dt = ẋ − dx̄/dt, force ``F = −K^P x̃ − K^V ẋ̃ + r``
    [m/s², = N per kg], storage ``½ x̃ᵀ sym(K^P) x̃`` [J per kg; J for the unit apparent mass
    Eq. 3 renders]. The command is Eq. 7 rewritten,

        u = −K^P x̃ − K^V ẋ̃ + r − K^F (f − f̄) + u_ff,    r = K^V (x̄̇ − dx̄/dt),

    since the plan's velocity reference x̄̇ (GMR's conditional mean of ẋ) is not the rate
    dx̄/dt of its position reference x̄. dx̄/dt is the plan's x̄ differentiated on its grid
    (:func:`numpy.gradient`, second order), times ρ for a phase (:func:`at_rate`), zero past
    the plan's end (x̄ held); r is then K^V (ρ x̄̇ − ρ dx̄/dt). Measured on the transport's
    quick reproductions (seed 0), ‖x̄̇ − dx̄/dt‖ is up to 0.33 m/s (RMS 0.074 m/s) in the
    first and 3.9 m/s (RMS 0.27 m/s) on the extrapolated pose, and ‖r‖ up to 102 m/s² (RMS
    22.7) and 1173 m/s² (RMS 74.5). Only −K^P x̃ − K^V ẋ̃ is a spring and a damper of x̃; r,
    the *drift* of the damper's reference from x̄'s, does work r·ẋ̃ on the element's port
    that nothing stores: it is the element's term, counted in its force (and so in
    :meth:`energy_excess`) with or without a tank. Counted, MI as planned creates 0.24, 0.10
    and 19.6 J/kg over an interval on the LWR4+ (quick, seed 0, reproductions 0, 1 and the
    extrapolated), against 0.076, 0.013 and 12.4 J/kg for its stiffness and damper alone.

    Without a tank (``tank=None``) u is computed exactly as :func:`mi_controller` (or
    :func:`partner_controller` with ``phase``) computes it, bit for bit; the element is only
    recorded. With a tank (:class:`~compliant.control.energy_tank.EnergyTank`, e.g.
    :func:`mi_tank`), every tick:

    1. **Settle the last step.** The skew part and r are paid before the step on an estimate
       (below); now that x̃ has moved, the difference between their exact work over the step,
       ``g·(x̃_k − x̃_{k−1})`` for the force g they applied, and the estimate is paid from the
       tank (a refund when negative). Whatever the tank cannot pay without going below its
       lower bound is carried to the next tick as a debt (:attr:`debt`), and shows as energy
       created in :meth:`energy_excess` until it is paid.
    2. **sym(K^P)** goes through :meth:`EnergyTank.step` (x̃, ẋ̃, sym K^P_t, sym K^V_t): every
       change of it is paid from the tank, and when the tank cannot pay it falls back to the
       floor k_c I (:func:`mi_stiffness_floor`); sym K^V fills the tank by its dissipation.
       What the fill counted beyond the work the held damper force −K^V ẋ̃ actually took over
       the step (it gives energy back where x̃'s displacement disagrees with ẋ̃, e.g. a
       phase's reference stepping on its grid: 0.069 J/kg in ``simulate --tank on``'s
       follower) is charged back as in 1.
    3. **The skew part** W = K^P − sym(K^P) (up to 17 % of ‖K^P‖ on the transport's plans: the
       LQR gain is not symmetric) stores nothing, and its force −W x̃ does work
       ``−x̃ᵀ Wᵀ ẋ̃`` that no potential accounts for. Its work over the coming step,
       estimated ``δt (−W x̃)ᵀ ẋ̃`` with this tick's velocity, is paid by
       :meth:`EnergyTank.pay`; when the tank cannot pay, W is withheld for this tick (the
       applied stiffness is then symmetric).
    4. **The drift r** is paid last, and only from what the tank would discard: r is applied
       only at ticks where :meth:`EnergyTank.step` overflowed the cap; then in full if its
       estimated work ``δt rᵀ ẋ̃`` is negative (it refills the tank), else scaled by the
       share of that work the overflow covers. Its estimate is settled as in 1.

    Why r is brought inside the tank's port rather than left outside or removed. Left outside
    it creates energy the tank's guarantee does not cover (above). Removing its cause (a
    reference whose velocity is dx̄/dt) changes the reference of the report's method, GMR's
    velocity output, in every run, tank or not. Inside the port, only the tank-on runs change.
    Why last, and from the overflow only: r's work is not a cost the task needs but the
    disagreement of two regressions, and it is nearly always positive — a damper that pulls ẋ
    towards x̄̇ makes ẋ̃ ≈ x̄̇ − dx̄/dt, so r·ẋ̃ ≈ K^V ‖ẋ̃‖², the whole dissipation that fills the
    tank. Paid from the tank like the skew part (measured, the LWR4+, quick, seed 0), it took
    everything the damper put in and starved the stiffness: 6538 and 6885 ticks refused in
    reproductions 0 and 1 (placement 5.1 and 9.4 mm), and the extrapolated run failed; paid
    from the tank's content by share, 8755 and 8953 ticks refused and the tank drawn below
    zero by the estimate's error; applied whenever its estimated work is negative, it
    chattered with the sign of ẋ̃ and its settlements drained the tank (3132 and 629 ticks
    refused, placement 8.9 and 9.2 mm). From the overflow, the stiffness has first call on
    everything the damper dissipates, and r costs it nothing the tank could have kept. Where
    the tank is never full (every demonstrated pose measured) the tank-on law's damper acts
    on ẋ̃ = dx̃/dt alone: an element that is a spring and a damper of x̃ and nothing else.
    Measured so (quick, seed 0, reproductions 0, 1, extrapolated): the element creates at
    most 6.6e-7 J/kg with the tank; it refuses 611, 197 and 528 ticks; r is applied at an RMS
    of 0, 0 and 32 m/s² (planned 22.7, 18.2, 74.5); the tracking error's RMS is 6.3, 7.7 and
    11.9 mm (9.7, 8.2, 27.6 without the tank) and the handle is placed 1.0, 6.5 and 1.8 mm
    off (2.3, 4.2, 4.6). What it costs: this law follows GMR's x̄ where MI's damper on x̄̇
    does not, and x̄ moves where the demonstrations did not (mixture components blending):
    on the full run's extrapolated pose through an excursion that takes a joint 4.5° past
    its limit (the run fails; with r never applied, 3.9° and the torque saturated for
    0.097 s), where MI as planned tracks x̄ to 29 mm RMS and completes; and as the object is set
    down, where x̄ moves at 0.14 m/s while x̄̇ says rest, the follower at pace 0.7 on the LWR4+
    (quick, reproduction 0) reaches a carry peak of 27.1 N, against 23.5 N without the tank
    (38.5 N under the former phase law, the one with a 30 N stall guard).

    In the tank's :meth:`~EnergyTank.record` the fields ``coriolis_withheld_ticks`` and
    ``coriolis_energy_J`` would count every :meth:`EnergyTank.pay` call of the element (skew,
    the settlements, r's refunds; there is no Coriolis term in this element):
    :meth:`record` leaves them out and splits what they held.

    A plan whose sym(K^P) is not positive definite somewhere has those steps' eigenvalues
    raised to the floor before the tank sees them (:func:`mi_stiffness_floor`); their count is
    :attr:`n_clipped_steps`.

    What stays outside the tank (:meth:`term_sizes` measures each): the force feedback
    −K^F (f − f̄) and the feed-forward u_ff (sources by design: force tracking, the expected
    force and the reference's acceleration); the moving reference (x̄ moves; the work it does on
    the element, :meth:`reference_work`, is counted in
    :func:`~compliant.gains.passivity.impedance_energy_excess` as the element's input, not as
    energy created); and the arm's own terms (the operational-space law renders u + f, its
    Coriolis compensation is not paid: :mod:`compliant.sim.passivity`).

    Parameters
    ----------
    plan : MIPlan
    dt : float
        Control tick [s], the plan's grid step.
    tank : EnergyTank, optional
        Reset here. Its floor must lie below every sym(K^P) of the plan; its ``dt`` is ``dt``.
    phase : PartnerPhase, optional
        Index the plan by the partner's phase (:func:`partner_controller`) instead of the
        clock; reset here on the plan's reference and covariance; its ``dt`` is ``dt``.

    Attributes
    ----------
    x_err, force, stiffness, tank_energy : list
        Per tick: x̃ (3,) [m], F (3,) [m/s²] (r included, as applied), the K^P applied (3, 3)
        [1/s²] and the tank's storage [J per kg] (nothing without a tank): its energy after
        the tick's payments plus the estimates paid in advance for the coming step (skew and
        r), which are the element's until their work is done.
    drift, drift_planned : list
        Per tick: r as applied and r as planned (3,) [m/s²] (the same without a tank).
    phases, rates : list
        With ``phase``: φ [s] and ρ per tick, as :func:`partner_controller` records them.
    debt : float
        [J per kg] settlement the tank could not pay yet (0 without a tank).
    n_clipped_steps : int
    """

    def __init__(self, plan: MIPlan, dt: float, tank=None, phase: PartnerPhase | None = None):
        self.dt = check_positive("dt", dt)
        for name, part in (("tank", tank), ("phase", phase)):
            if part is not None and not math.isclose(part.dt, self.dt, rel_tol=1e-12):
                raise ValueError(f"{name}: expected its dt = {self.dt:g} s, got {part.dt:g} s")
        self.plan, self.tank, self.phase = plan, tank, phase
        # The rate of the position reference (class docstring): 2nd order, as the baseline's.
        self._xbar_rate = np.gradient(plan.zeta_bar[:, :3], self.dt, axis=0, edge_order=2)
        self._K, self._KP, self._KV, self._KF = plan.K, plan.KP, plan.KV, plan.KF
        from compliant.policies import transport_kernel as kern

        self._command, self._plan_arrays = kern.mi_command, kern.plan_arrays(plan)
        self._measured = kern.measured
        self._last = len(plan.zeta_bar) - 1
        self.n_clipped_steps = 0
        if tank is not None:
            floor, self.n_clipped_steps = mi_stiffness_floor(plan)
            sym = _sym(plan.KP)
            self._sym_KP = _clip_below(sym, floor) if self.n_clipped_steps else sym
            self._skew_KP = plan.KP - sym
            self._sym_KV = _sym(plan.KV)
            lam = np.linalg.eigvalsh(self._sym_KV)[:, 0]
            if lam.min() < -1e-9 * np.abs(self._sym_KV).max():
                k = int(np.argmin(lam))
                raise ValueError(
                    f"plan: the symmetric part of K^V is not positive semi-definite at step "
                    f"{k} (λ_min = {lam[k]:.3g} 1/s); a tank cannot keep negative damping passive"
                )
            tank.reset()
        if phase is not None:
            phase.reset(plan.zeta_bar, plan.covariance)
        self.x_err, self.force, self.stiffness, self.tank_energy = [], [], [], []
        self.drift, self.drift_planned, self.phases, self.rates = [], [], [], []
        self._reference, self._outside = [], []
        self.debt = 0.0
        self._ledger = dict.fromkeys(
            ("skew_J", "drift_J", "drift_overflow_J", "settled_J", "damper_overfill_J"), 0.0
        ) | {"skew_withheld_ticks": 0, "drift_withheld_ticks": 0, "tank_lowest_J": math.inf}
        self._paid_force, self._paid_estimate, self._last_err = np.zeros(3), 0.0, None
        self._step, self._damper_force = None, np.zeros(3)

    def __call__(self, i, x, dx, f):
        phase = self.phase
        if phase is None:
            j = min(i, self._last)
            row, ff = self.plan.zeta_bar[j], self.plan.u_ff[j]
            rate = 1.0 if i <= self._last else 0.0  # x̄ is held past the plan's end
        else:
            j = min(round(phase.phase / phase.dt), self._last)
            row, ff = at_rate(self.plan.zeta_bar[j], self.plan.u_ff[j], phase.rate)
            rate = phase.rate if phase.phase / phase.dt < self._last else 0.0
        e = np.concatenate([x, dx, f]) - row
        x_err = e[:3]
        v_err = dx - rate * self._xbar_rate[j]  # dx̃/dt, not ẋ − x̄̇ (class docstring)
        KV = self._KV[j]
        planned = KV @ (v_err - e[3:6])  # r = K^V (ρ x̄̇ − ρ dx̄/dt)
        feedback = -(self._KF[j] @ e[6:9])
        if self.tank is None:  # mi_controller's and partner_controller's compiled tick
            rho = 1.0 if phase is None else phase.rate
            u = self._command(*self._plan_arrays, j, rho, *self._measured(x, dx, f))
            KP, drift = self._KP[j], planned
        else:
            self._settle(x_err)
            KP, drift = self._tanked_terms(j, x_err, v_err, planned)
            u = -(KP @ x_err) - KV @ v_err + drift + feedback + ff
            self.tank_energy.append(self.tank.energy + self._paid_estimate)
        self.x_err.append(x_err)
        self.force.append(-(KP @ x_err) - KV @ v_err + drift)
        self.stiffness.append(KP)
        self.drift.append(drift)
        self.drift_planned.append(planned)
        self._reference.append(row[:3])
        self._outside.append((feedback, ff))
        if phase is not None:
            phase.advance(f, self.plan.zeta_bar[j])
            self.phases.append(phase.phase)
            self.rates.append(phase.rate)
        return u

    def _settle(self, x_err: np.ndarray) -> None:
        """Pay the exact work of the last step's estimated terms (class docstring, 1)."""
        if self._last_err is not None:
            self._step = x_err - self._last_err
            self._charge(float(self._paid_force @ self._step) - self._paid_estimate)
        self._ledger["tank_lowest_J"] = min(self._ledger["tank_lowest_J"], self.tank.energy)
        self._last_err = x_err.copy()
        self._paid_force, self._paid_estimate = np.zeros(3), 0.0

    def _charge(self, owed: float) -> None:
        """Pay ``owed`` [J per kg] (with the debt) from the tank now: a refund always goes in;
        a charge as far as the tank holds above its lower bound, the rest stays owed."""
        tank = self.tank
        owed += self.debt
        paid = owed if owed <= 0.0 else max(min(owed, tank.energy - tank.energy_min), 0.0)
        if not tank.pay(paid):  # rounding at the lower bound
            paid = 0.0
        self._ledger["settled_J"] += paid
        self.debt = owed - paid

    def _tanked_terms(self, j: int, x_err, v_err, planned) -> tuple[np.ndarray, np.ndarray]:
        """The K^P and r of this tick: sym(K^P) or the floor from the tank, the skew part if
        the tank pays its work over the step, r by the share of its work the tank's overflow
        pays (class docstring, 2–4)."""
        tank, ledger, dt = self.tank, self._ledger, self.tank.dt
        energy, filled, paid = tank.energy, tank.energy_filled, tank.energy_paid
        K, _ = tank.step(x_err, v_err, self._sym_KP[j], self._sym_KV[j])
        # What step discarded at the cap; below rounding of the tank's energy, nothing.
        overflow = energy + (tank.energy_filled - filled) - (tank.energy_paid - paid) - tank.energy
        overflow = overflow if overflow > 1e-12 * tank.energy_max else 0.0
        if self._step is not None:  # the fill beyond what the held damper took (docstring, 2)
            overfilled = tank.energy_filled - filled + float(self._damper_force @ self._step)
            if overfilled > 0.0:
                ledger["damper_overfill_J"] += overfilled
                self._charge(overfilled)
        self._damper_force = -(self._KV[j] @ v_err)
        W = self._skew_KP[j]
        skew = -(W @ x_err)
        estimate = dt * float(skew @ v_err)
        if tank.pay(estimate):
            K = K + W
            ledger["skew_J"] += estimate
            self._paid_force = self._paid_force + skew
            self._paid_estimate += estimate
        else:
            ledger["skew_withheld_ticks"] += 1
        estimate = dt * float(planned @ v_err)
        if overflow == 0.0:  # r is paid from what the tank discards at its cap, and only so
            share = 0.0
        elif estimate <= 0.0:  # r takes energy from x̃: its work goes back to the tank
            share = 1.0
            tank.pay(estimate)
        else:
            share = min(1.0, overflow / estimate)
            ledger["drift_overflow_J"] += share * estimate
        if share < 1.0 and planned.any():
            ledger["drift_withheld_ticks"] += 1
        drift = share * planned
        ledger["drift_J"] += share * estimate
        self._paid_force = self._paid_force + drift
        self._paid_estimate += share * estimate
        return K, drift

    def energy_excess(self) -> np.ndarray:
        """E_k [J per kg] of :func:`~compliant.gains.passivity.impedance_energy_excess` over
        the ticks run, r counted in the element's force (the storage with the tank's, see
        :attr:`tank_energy`, when there is a tank); (n,)."""
        from compliant.gains.passivity import impedance_energy_excess

        if len(self.x_err) < 2:
            return np.zeros(len(self.x_err))
        tank = np.asarray(self.tank_energy) if self.tank is not None else None
        return impedance_energy_excess(
            np.asarray(self.x_err), np.asarray(self.force[:-1]), np.asarray(self.stiffness), tank
        )

    def reference_work(self) -> np.ndarray:
        """W_k = Σ_{i<k} F_iᵀ (x̄_{i+1} − x̄_i) [J per kg], (n,): the work the moving
        reference did on the element up to tick k (its input, outside the tank)."""
        if len(self.x_err) < 2:
            return np.zeros(len(self.x_err))
        steps = np.diff(np.asarray(self._reference), axis=0)
        work = np.einsum("ti,ti->t", np.asarray(self.force[:-1]), steps)
        return np.concatenate([[0.0], np.cumsum(work)])

    def term_sizes(self) -> dict:
        """Max and RMS over the ticks run of the norm [m/s²] of the command's terms that are
        not a spring or a damper of x̃: ``drift`` (r as applied), ``drift_planned`` (r as
        the plan has it), ``force_feedback`` (−K^F (f − f̄)) and ``feedforward`` (u_ff, at
        the phase's rate with a phase), each ``{"max_mps2", "rms_mps2"}``."""
        terms = {
            "drift": self.drift,
            "drift_planned": self.drift_planned,
            "force_feedback": [t[0] for t in self._outside],
            "feedforward": [t[1] for t in self._outside],
        }
        out = {}
        for name, values in terms.items():
            norm = np.linalg.norm(np.asarray(values).reshape(-1, 3), axis=1)
            out[name] = {
                "max_mps2": float(norm.max()) if norm.size else float("nan"),
                "rms_mps2": float(np.sqrt(np.mean(norm**2))) if norm.size else float("nan"),
            }
        return out

    def record(self) -> dict:
        """What the tank did since the element was built, for ``metrics.json``: the tank's
        ``refused_ticks``, ``energy_paid_J``, ``energy_filled_J``, ``energy_final_J``, then
        ``skew_withheld_ticks`` and ``skew_energy_J`` (estimated), ``drift_withheld_ticks``
        (ticks r was scaled down), ``drift_energy_J`` (estimated, net of its refunds),
        ``drift_overflow_J`` (of it, paid from the overflow), ``settled_J`` (the settlements,
        net), ``debt_J`` and ``tank_lowest_J`` [J per kg]. Empty without a tank."""
        if self.tank is None:
            return {}
        tank = {k: v for k, v in self.tank.record().items() if not k.startswith("coriolis")}
        ledger = self._ledger
        return tank | {
            "skew_withheld_ticks": int(ledger["skew_withheld_ticks"]),
            "skew_energy_J": float(ledger["skew_J"]),
            "drift_withheld_ticks": int(ledger["drift_withheld_ticks"]),
            "drift_energy_J": float(ledger["drift_J"]),
            "drift_overflow_J": float(ledger["drift_overflow_J"]),
            "settled_J": float(ledger["settled_J"]),
            "damper_overfill_J": float(ledger["damper_overfill_J"]),
            "debt_J": float(self.debt),
            "tank_lowest_J": float(min(ledger["tank_lowest_J"], self.tank.energy)),
        }

    def tracking_error_rms(self) -> float:
        """RMS over the ticks run of |x − x̄| [m] (x̄ at the tick's step or phase)."""
        if not self.x_err:
            return float("nan")
        return float(np.sqrt(np.mean(np.sum(np.square(self.x_err), axis=1))))


def impedance_controller(stiffness: float, zeta_bar: np.ndarray, dt: float):
    """Constant impedance, critically damped for the unit apparent mass of Eq. 3:
    u = −k e − 2√k ė + x̄̈ − f̄, with the reference's acceleration (x̄̇ differentiated on the
    grid, second order) and the expected force as feed-forward.

    That feed-forward is near MI's Eq. 9 term u_ff, not equal to it. Eq. 9's d_t solves
    ``(S B R⁻¹ Bᵀ − Aᵀ) d = S (ζ̄̇ − A ζ̄)`` with ζ̄̇ − A ζ̄ = B [x̄̈ − f̄, ḟ̄]. For a double
    integrator alone (state [x, ẋ], ζ̄̇ − A ζ̄ = B x̄̈) d = B Rᵘ x̄̈ solves it (Aᵀ d = 0) and
    u_ff = x̄̈ exactly; in Eq. 3 the force state drives the velocity (the f block of A), so
    Aᵀ d has a force row, and u_ff departs from x̄̈ − f̄ through S's coupling of ẋ and f. Measured
    on the transport's quick reproductions (seed 0): ‖u_ff − (x̄̈ − f̄)‖ is up to 0.50, 0.53
    and 0.71 m/s² (the last the extrapolated pose), RMS 0.17–0.19 m/s², 1.1–1.3 % of the
    term's own RMS (15 m/s²), and above 0.05 m/s² on 29–33 % of the ticks
    (``tests/test_experiment_transport.py`` checks: below 1 m/s² and 2 % RMS)."""
    damping = 2.0 * np.sqrt(stiffness)
    acc = np.gradient(zeta_bar[:, 3:6], dt, axis=0, edge_order=2)
    ff = acc - zeta_bar[:, 6:9]
    last = len(zeta_bar) - 1

    def control(i, x, dx, f):
        i = min(i, last)
        return -stiffness * (x - zeta_bar[i, :3]) - damping * (dx - zeta_bar[i, 3:6]) + ff[i]

    return control


class TransportSkill:
    """The collaborative transport one control tick at a time: a learnt model and the
    minimal-intervention gains of Eq. 4–9 → the robot's input u of Eq. 3 [m/s²].

    Two kinds of model:

    - :class:`~compliant.models.TPHSMM` over [x, ẋ, f] (time-free). The phase is the HSMM's
      activation h, moved by the observed ζ = [x, ẋ, f] through the emission likelihood (so
      the partner's progress, felt through the object, moves it), one filter step per model
      ``dt``. Each state k has its MI gains K_k and feed-forward u_ff,k, solved when the frames
      are set (one batched Riccati solve for the K states, Eq. 8–9 with Q = Σ_k⁻¹ and ζ̄̇_k =
      [x̄̇_k, 0, 0]); at every tick ``u = −(Σ h_k K_k)(ζ − Σ h_k μ_k) + Σ h_k u_ff,k``. The
      blend of per-state gains is not the Riccati solution for the blended covariance; it is
      exact at each state and needs no solve per tick. Every K_k stabilises Eq. 3, and the
      blended closed loop is checked Hurwitz over activations sampled on the simplex
      (``tests/test_transport_skill.py``).

      **Does not follow a partner** (measured, issue 12): closing the loop on the robot's
      own ζ does not complete the transport on the task-space world. With the full [x, ẋ, f]
      emission the phase stalls in the first state (the robot tracks that state's mean, so its
      own observation keeps confirming it); with the force alone (``emission_dims=[6, 7, 8]``)
      it skips to the final state (f = 0 fits the reach as well as the retreat); with the
      durations alone (``emission_weight=0``) it is a clock, and the blend of K = 12 state
      means places the handle 46 mm off. The time-free skill that works is the next one.
    - :class:`~compliant.models.TPGMM` over [t, x, ẋ, f] with a :class:`PartnerPhase`
      (time-free: follows the partner). The plan below indexed by the phase the partner's
      force sets instead of by the tick; no Riccati solve per tick with static frames.
    - :class:`~compliant.models.TPGMM` over [t, x, ẋ, f] without one (time-driven, the
      report's method): the plan of :meth:`MinimalIntervention.plan` on the GMR reference for
      the frames of the start, indexed by the tick (its clock), its last step held past its
      end.

    With either TP-GMM skill, frames passed to :meth:`step` are followed online (product of
    Eq. 1, GMR at the tick's time or phase and a warm-started Riccati solve at that tick,
    :class:`~compliant.gains.online.OnlineReference`, equal to
    :func:`~compliant.gains.minimal_intervention.frame_reference` +
    :meth:`MinimalIntervention.command` to rounding).

    Parameters
    ----------
    model : TPHSMM or TPGMM
    mi : MinimalIntervention
        Gain law (dim 3).
    dt : float
        Control tick [s] (1 kHz: 0.001).
    horizon : float
        TP-GMM skills: length of the plan solved at :meth:`reset` [s].
    emission_dims : sequence of int, optional
        TP-HSMM skills: the features of ζ the filter's emission uses (all by default).
    phase : PartnerPhase, optional
        TP-GMM skills: follow the partner with this phase (its ``dt`` must be ``dt``).
    """

    def __init__(
        self,
        model,
        mi,
        dt: float = 0.001,
        horizon: float = 10.0,
        emission_dims=None,
        phase: PartnerPhase | None = None,
    ):
        self.model, self.mi = model, mi
        self.emission_dims = emission_dims
        self.phase = phase
        self.dt = check_positive("dt", dt)
        self.horizon = check_positive("horizon", horizon)
        self.over_hsmm = isinstance(model, TPHSMM)
        if not (self.over_hsmm or isinstance(model, TPGMM)):
            raise TypeError(f"model: expected a fitted TPHSMM or TPGMM, got {type(model).__name__}")
        if phase is not None and (self.over_hsmm or not isinstance(phase, PartnerPhase)):
            raise TypeError("phase: expected a PartnerPhase, for a TPGMM model only")
        if phase is not None and abs(phase.dt - self.dt) > 1e-12:
            raise ValueError(f"phase: its dt {phase.dt} s must be the skill's dt {self.dt} s")
        d = 9 if self.over_hsmm else 10
        if getattr(model, "n_features_in_", d) != d:
            raise ValueError(
                f"model: expected {d} features ({'[x, ẋ, f]' if self.over_hsmm else '[t, x, ẋ, f]'}"
                f" in 3-D), got {model.n_features_in_}"
            )
        if self.over_hsmm:
            ratio = model.dt / self.dt
            self.every = max(1, round(ratio))
            if abs(ratio - self.every) > 1e-6 * ratio:
                raise ValueError(
                    f"dt: the model's step {model.dt} s must be a whole number of ticks of {dt} s"
                )

    # ------------------------------------------------------------------------------ set up
    def reset(self, A, b) -> None:
        """Start a reproduction with the frames of the start: A (P, D, D), b (P, D) in the
        model's layout."""
        self.tick = 0
        self.A, self.b = np.asarray(A, dtype=float), np.asarray(b, dtype=float)
        if self.over_hsmm:
            self.filter = self.model.online(self.A, self.b, dims=self.emission_dims)
            self._state_gains()
            self.h = self.filter.h.copy()
        else:
            times = np.arange(round(self.horizon / self.dt) + 1) * self.dt
            gmr = self.model.product(self.A, self.b).regress([0], list(range(1, 10)))
            zeta_bar, cov = gmr.predict(times[:, None])
            self.plan = self.mi.plan(zeta_bar, cov, self.dt)
            self._K = self.plan.K  # (T, 3, 9), formed once
            self.online = None  # built when the frames first move
            if self.phase is not None:
                self.phase.reset(self.plan.zeta_bar, self.plan.covariance)

    def _state_gains(self) -> None:
        gmm = self.model.product(self.A, self.b)
        mu, cov = gmm.means_, gmm.covariances_
        dmu = np.zeros_like(mu)
        dmu[:, :3] = mu[:, 3:6]  # each state moves at its own mean velocity
        plan = self.mi.plan(mu, cov, self.model.dt, dzeta_bar=dmu)
        self.means, self.gains, self.u_ff = mu, plan.K, plan.u_ff  # (K, 9), (K, 3, 9), (K, 3)

    # ------------------------------------------------------------------------------- tick
    def step(self, zeta, A=None, b=None) -> np.ndarray:
        """One tick: ζ = [x, ẋ, f] (9,) measured now → u (3,) [m/s²]; pass ``A``, ``b`` when
        the frames moved since the last tick."""
        zeta = np.asarray(zeta, dtype=float)
        if zeta.shape != (9,):
            raise ValueError(f"zeta: expected shape (9,) = [x, ẋ, f], got {zeta.shape}")
        moved = A is not None or b is not None
        if moved:
            self.A = self.A if A is None else np.asarray(A, dtype=float)
            self.b = self.b if b is None else np.asarray(b, dtype=float)
        i, self.tick = self.tick, self.tick + 1
        if self.over_hsmm:
            if moved:
                self.filter.update_frames(self.A, self.b)
                self._state_gains()
            if i % self.every == 0:
                self.h = self.filter.step(zeta)
            h = self.h
            K = np.tensordot(h, self.gains, axes=1)
            return -(K @ (zeta - h @ self.means)) + h @ self.u_ff
        last = len(self._K) - 1
        rate = 1.0
        if self.phase is not None:
            i, rate = min(round(self.phase.phase / self.dt), last), self.phase.rate
        if moved or self.online is not None:
            i = min(i, last)
            if self.online is None:  # warm-started from the plan's Riccati solution here
                self.online = OnlineReference(self.model, self.mi)
                self.online.seed(self.plan.S[i])
            u = self.online.command(zeta, self.A, self.b, i * self.dt, rate)
            row = self.online.last_reference
        else:
            i = min(i, last)
            row = self.plan.zeta_bar[i]
            timed, ff = at_rate(row, self.plan.u_ff[i], rate)
            u = -(self._K[i] @ (zeta - timed)) + ff
        if self.phase is not None:
            self.phase.advance(zeta[6:9], row)
        return u
