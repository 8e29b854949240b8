"""Reference evaluator of the skills ``compliant export`` writes (schema ``compliant.skill``,
version 2; ``docs/skill_schema.md``), in plain numpy: it imports numpy and the standard library
only, never compliant, so it shows what a controller on a real robot has to compute, tick by
tick.

    python examples/skill_evaluator.py SKILL.json      # prints a few evaluations
    python examples/skill_evaluator.py --help

It reads versions 1 and 2. Version 1 had no ``stiffness.form``: its SEDS map was Eq. 19 as
printed, so a version-1 ``seds`` document is read as ``form = "report"`` (what it meant); its
``dmp`` and the clock-indexed ``transport`` table read as in version 2, but its partner
follower's phase law is not the one this evaluator runs (``PartnerFollower`` refuses it).

Each class reads one kind of document and evaluates it as compliant does:

* :class:`SedsSkill` — the reference velocity ẋ_d = f(x) of SEDS (Eq. 13–14) and the
  state-dependent stiffness K(x) and damping D(x) (Eq. 16–20, §2.3); with an ``orientation``
  block its learned tool orientation q̄(x), Σ_q(x), K_R(x), D_R(x) (:class:`ManifoldGmr` on x)
  and, along a reference x_d(t), the commanded q_d and ω_d (``orientation_reference``);
* :class:`LpvdsSkill` — the same for an LPV-DS (Figueroa & Billard 2018), with its Lyapunov
  function V(x) = (x − x*)ᵀP(x − x*);
* :class:`EnergyTank` — the tank ``simulate --tank on`` puts in front of that stiffness
  (Ferraguti, Secchi and Fantuzzi 2013): a change it cannot pay is not applied;
* :class:`TransportSkill` — the minimal-intervention gains at a tick and the command
  u = −K^P(x − x̄) − K^V(ẋ − x̄̇) − K^F(f − f̄) + u_ff (Eq. 7), indexed by the clock;
* :class:`PartnerFollower` — the same table indexed by the phase the partner's force moves;
* :class:`DmpSkill` — the DMP rollout (Eq. 26–27) with the exact zero-order-hold step;
* :class:`QuaternionDmpSkill` — an orientation DMP (Ude et al. 2014 or Koutras & Doulgeri
  2019), run tick by tick with goal switches (:class:`QuaternionDmpRunner`).
* :class:`PoseGmmSkill` — a full-pose GMM on time (a TP-GMM's product at given frames too):
  the manifold GMR's x̄(t), q̄(t) and tangent covariance Σ̂(t) (Zeestraten et al. 2017), the
  stiffness K(t), K_R(t) and damping of its two maps, and the commanded ẋ_d, ω_d
  (``reference``).

Formulas from the SAPHARI report "Learning of force patterns and impedance behaviors" (WP5),
Khansari-Zadeh & Billard (2011) for SEDS, Calinon et al. (2014) for minimal intervention and
Ijspeert et al. (2013) for DMPs; the schema is ``docs/skill_schema.md``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys

import numpy as np

SCHEMA = "compliant.skill"
VERSION = 2
#: The versions this reads (module notes).
READS = (1, 2)


def load(path) -> dict:
    """The skill document at ``path``, checked for its schema and version; a version-1
    ``seds`` document gets ``stiffness.form = "report"``, the map it was evaluated with."""
    with open(path, encoding="utf-8") as fh:
        doc = json.load(fh)
    if not isinstance(doc, dict) or doc.get("schema") != SCHEMA:
        raise ValueError(f"{path}: not a {SCHEMA} document")
    version = doc.get("version")
    if isinstance(version, bool) or version not in READS:
        raise ValueError(
            f"{path}: version {version!r}; this reads versions {list(READS)} "
            "(a newer compliant wrote it: use its examples/skill_evaluator.py)"
        )
    if version == 1 and doc.get("kind") == "seds" and isinstance(doc.get("stiffness"), dict):
        doc["stiffness"].setdefault("form", "report")
    return doc


def skill(doc: dict):
    """The evaluator of a document's ``kind``."""
    kinds = {
        "seds": SedsSkill,
        "lpvds": LpvdsSkill,
        "transport": TransportSkill,
        "dmp": DmpSkill,
        "quaternion_dmp": QuaternionDmpSkill,
        "pose_gmm": PoseGmmSkill,
    }
    if doc.get("kind") not in kinds:
        raise ValueError(f"unknown skill kind {doc.get('kind')!r}; expected one of {list(kinds)}")
    return kinds[doc["kind"]](doc)


class SedsSkill:
    """SEDS + state-dependent stiffness, for points x (N, d) [m]."""

    def __init__(self, doc: dict):
        d = doc["dimension"]
        self.d = d
        self.priors = np.array(doc["priors"])
        self.mu = np.array(doc["means"])[:, :d]  # the gate uses the position marginals
        cov = np.array(doc["covariances"])[:, :d, :d]
        self.L = np.linalg.cholesky(cov)
        self.A = np.array(doc["A"])
        self.target = np.array(doc["target"])
        self.P = np.array(doc["position_covariances"])  # Σ_x^k of Eq. 16
        st = doc["stiffness"]
        self.s_min, self.s_max = st["s_min"], st["s_max"]
        self.sig_lo, self.sig_hi = st["sigma_min"], st["sigma_max"]
        self.gain = 2.0 * st["k0"] / st["s_max"]  # p₂ = gain (σ' − c), Eq. 20
        self.centre = st["sigma_centre"]
        self.form = st["form"]
        if self.form not in ("continuous", "report"):
            raise ValueError(
                f"stiffness.form: expected 'continuous' or 'report', got {self.form!r}"
            )
        # The continuous form's constant log cosh p₂(σ_max) − log sinh(g (σ_max − σ_min)).
        self.offset_w = float(
            _log_cosh(self.gain * (self.sig_hi - self.centre))
            - _log_sinh(self.gain * (self.sig_hi - self.sig_lo))
        )
        lo, hi = st["sigma_range"]  # σ [m] mapped affinely: lo → sigma_min, hi → sigma_max
        self.scale = (self.sig_hi - self.sig_lo) / (hi - lo)
        self.offset = self.sig_lo - lo * self.scale

        block = doc.get("orientation")
        self.tool = None if block is None else _orientation_block(block)

    def orientation(self, X, rotational_factor: float = 1.0, inertia=None):
        """The learned tool orientation at points X (N, 3) [m] (the ``orientation`` block):
        q̄(x) (N, 4) (w ≥ 0; a controller keeps its sign continuous along its path), Σ_q(x)
        (N, 3, 3) [rad²] in the tangent space at q̄, K_R(x) [N·m/rad] (× ``rotational_factor``,
        the arm's wrist factor) and D_R = 2√(K_R I_R) [N·m·s/rad], each (N, 3, 3)."""
        if self.tool is None:
            raise ValueError("orientation: this skill has no orientation block")
        gmr, rotational, doc_inertia = self.tool
        X = np.atleast_2d(np.asarray(X, dtype=float))
        _, q, cov = gmr.predict(X)
        K_R = rotational_factor * rotational(cov)
        inertia = doc_inertia if inertia is None else inertia
        return q, cov, K_R, 2.0 * sqrt_psd(K_R * inertia)

    def orientation_reference(self, X_ref, dt: float):
        """The orientation commands along a reference x_d (N, 3) [m] sampled every ``dt`` [s],
        as ``simulate --orientation`` feeds the impedance each tick: q_d = q̄(x_d) (N, 4) with
        its sign made continuous along the rows (the first row's kept), and ω_d (N, 3)
        [rad/s] in the base frame.

        ω_d is what compliant commands: not the exact derivative of q̄ along ẋ_d but the
        second-order time differences of q̄(x_d(t)) (:func:`angular_velocity`), N ≥ 3. K_R and
        D_R along the same points are :meth:`orientation`'s."""
        X_ref = np.asarray(X_ref, dtype=float)
        if X_ref.ndim != 2 or X_ref.shape[1] != 3 or len(X_ref) < 3:
            raise ValueError(f"X_ref: expected (N ≥ 3, 3) positions [m], got {X_ref.shape}")
        if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0.0):
            raise ValueError(f"dt: expected a time step > 0 [s], got {dt!r}")
        q = continuous_signs(self.orientation(X_ref)[0])
        return q, angular_velocity(dt * np.arange(len(q)), q)

    def responsibilities(self, X) -> np.ndarray:
        """h_k(x) of Eq. 14, (N, K): π_k N(x; μ_k, Σ_k) normalised, in the log domain."""
        X = np.atleast_2d(np.asarray(X, dtype=float))
        logw = np.empty((len(X), len(self.priors)))
        for k, (p, m, L) in enumerate(zip(self.priors, self.mu, self.L, strict=True)):
            z = np.linalg.solve(L, (X - m).T)  # L⁻¹(x − μ), (d, N)
            with np.errstate(divide="ignore"):  # a zero prior: h_k = 0
                logw[:, k] = math.log(p) if p > 0 else -np.inf
            logw[:, k] += -0.5 * np.sum(z * z, axis=0) - np.sum(np.log(np.diag(L)))
        logw -= logw.max(axis=1, keepdims=True)
        w = np.exp(logw)
        return w / w.sum(axis=1, keepdims=True)

    def velocity(self, X) -> np.ndarray:
        """ẋ_d = Σ_k h_k(x) A_k (x − x*) (Eq. 13, b_k = −A_k x*), (N, d) [m/s]."""
        X = np.atleast_2d(np.asarray(X, dtype=float))
        h = self.responsibilities(X)
        U = X - self.target
        return np.einsum("nk,kij,nj->ni", h, self.A, U)

    def covariance(self, X) -> np.ndarray:
        """Σ̂_x = Σ_k h_k² Σ_x^k (Eq. 16), (N, d, d) [m²]."""
        h = self.responsibilities(X)
        return np.einsum("nk,kij->nij", h * h, self.P)

    def eigenvalues(self, sigma) -> np.ndarray:
        """Eq. 19–20 on σ [m], rescaled first: s [N/m], same shape.

        ``form`` "continuous": s = (1 − w) s_max + w s_min, w = (T(σ') − T(σ_min)) /
        (T(σ_max) − T(σ_min)) with T = tanh p₂, clipped to [0, 1], evaluated in the log domain
        as sinh(g (σ' − σ_min)) cosh p₂(σ_max) / (sinh(g (σ_max − σ_min)) cosh p₂(σ')).
        "report": Eq. 19 as printed, p₁ (1 − T(σ')) + s_min between the saturations.
        """
        s_ = self.offset + self.scale * np.asarray(sigma, dtype=float)
        if self.form == "report":
            p1 = 0.5 * (self.s_max - self.s_min)
            s = p1 * (1.0 - np.tanh(self.gain * (s_ - self.centre))) + self.s_min
            s = np.where(s_ > self.sig_hi, self.s_min, s)
            return np.where(s_ < self.sig_lo, self.s_max, s)
        inside = np.clip(s_, self.sig_lo, self.sig_hi)
        log_w = (
            _log_sinh(self.gain * (inside - self.sig_lo))
            - _log_cosh(self.gain * (inside - self.centre))
            + self.offset_w
        )
        w = np.minimum(np.exp(log_w), 1.0)
        w = np.where(s_ >= self.sig_hi, 1.0, np.where(s_ <= self.sig_lo, 0.0, w))
        return (1.0 - w) * self.s_max + w * self.s_min

    def gains(self, X) -> tuple[np.ndarray, np.ndarray]:
        """K = E S Eᵀ (Eq. 17–18) [N/m] and D = E 2√S Eᵀ [N s/m], each (N, d, d)."""
        lam, E = np.linalg.eigh(self.covariance(X))
        s = self.eigenvalues(np.sqrt(np.maximum(lam, 0.0)))
        K = np.einsum("nij,nj,nkj->nik", E, s, E)
        D = np.einsum("nij,nj,nkj->nik", E, 2.0 * np.sqrt(s), E)
        return K, D


def _orientation_block(block: dict):
    """The GMR on x of an ``orientation`` block's [x, q] mixture, its rotational map and I_R."""
    if not isinstance(block, dict):
        raise ValueError("orientation: expected an object")
    gmr = _manifold_gmr(block, ["x_0", "x_1", "x_2", *QUAT], 3)
    inertia = float(block["damping"]["rotational_inertia"])
    if not inertia > 0:
        raise ValueError(f"orientation.damping.rotational_inertia: expected > 0, got {inertia}")
    return gmr, _rotational_map(block["rotational_stiffness"]), inertia


class LpvdsSkill(SedsSkill):
    """LPV-DS + state-dependent stiffness (Figueroa & Billard 2018): the same velocity law
    and map as :class:`SedsSkill` from a GMM over the positions (``means`` (K, d),
    ``covariances`` (K, d, d)), with its Lyapunov matrix ``P``."""

    def __init__(self, doc: dict):
        super().__init__(doc)
        self.lyapunov_matrix = np.array(doc["P"])

    def lyapunov(self, X) -> np.ndarray:
        """V(x) = (x − x*)ᵀ P (x − x*), (N,) [m²]; it decreases along every motion."""
        U = np.atleast_2d(np.asarray(X, dtype=float)) - self.target
        return np.einsum("ni,ij,nj->n", U, self.lyapunov_matrix, U)


def _log_sinh(a):
    """log sinh a for a ≥ 0 (−inf at 0) without overflow."""
    with np.errstate(divide="ignore"):
        return a + np.log(-np.expm1(-2.0 * a)) - math.log(2.0)


def _log_cosh(p):
    """log cosh p without overflow."""
    q = np.abs(p)
    return q + np.log1p(np.exp(-2.0 * q)) - math.log(2.0)


class EnergyTank:
    """The energy tank of a ``seds`` document's ``energy_tank``, one :meth:`step` a tick.

    Fill by the damping's work over the error's displacement, pay every stiffness change
    ½ x̃ᵀ (K − K_prev) x̃ while the energy stays ≥ ``energy_min``, else fall back to the floor,
    cap at ``energy_max`` (``docs/skill_schema.md``). :meth:`pay` pays a term the controller
    can leave out, e.g. its Coriolis compensation's energy δt q̇ᵀ (n(q, q̇) − g(q)).
    """

    def __init__(self, doc: dict):
        t = doc["energy_tank"]
        self.floor = t["stiffness_floor"] * np.eye(3)
        self.e_min, self.e_max, self.eta = t["energy_min"], t["energy_max"], t["fill_fraction"]
        self.energy = t["energy_initial"]
        self.K = self.floor.copy()
        self.last = None  # (x̃, ẋ̃, D) of the last tick

    def step(self, x_err, v_err, K, D) -> np.ndarray:
        """The stiffness (3, 3) [N/m] to apply this tick, for x̃ [m], ẋ̃ [m/s] and the
        desired K [N/m] and D [N s/m] (D is applied as it is)."""
        x_err, v_err = np.asarray(x_err, dtype=float), np.asarray(v_err, dtype=float)
        energy = self.energy
        if self.last is not None:
            x0, v0, D0 = self.last
            energy += self.eta * max(float((x_err - x0) @ D0 @ v0), 0.0)
        cost = 0.5 * float(x_err @ (K - self.K) @ x_err)
        applied = K
        if energy - cost < self.e_min:
            applied = self.floor
            cost = 0.5 * float(x_err @ (applied - self.K) @ x_err)
        self.energy = min(energy - cost, self.e_max)
        self.K = np.array(applied, dtype=float)
        self.last = (x_err.copy(), v_err.copy(), np.array(D, dtype=float))
        return self.K.copy()

    def pay(self, energy: float) -> bool:
        """Apply a term of this tick's energy e [J] only if this returns True."""
        if self.energy - energy < self.e_min and energy > 0.0:
            return False
        self.energy = min(self.energy - energy, self.e_max)
        return True


class TransportSkill:
    """The minimal-intervention gain schedule: a table indexed by the tick."""

    def __init__(self, doc: dict):
        self.dt = doc["dt"]
        self.reference = np.array(doc["reference"])  # (T, 9): x̄, x̄̇, f̄
        self.K = np.concatenate(
            [np.array(doc["KP"]), np.array(doc["KV"]), np.array(doc["KF"])], axis=2
        )  # (T, 3, 9)
        self.u_ff = np.array(doc["u_ff"])
        self.last = len(self.reference) - 1

    def tick(self, t: float) -> int:
        """The table row of time t [s]: round(t/dt), the last row held past the end."""
        return min(max(round(t / self.dt), 0), self.last)

    def command(self, i: int, x, dx, f) -> np.ndarray:
        """Eq. 7 at tick i: u = −[K^P K^V K^F]_i (ζ − ζ̄_i) + u_ff,i, (3,) [m/s²]."""
        i = min(i, self.last)
        zeta = np.concatenate([x, dx, f])
        return -(self.K[i] @ (zeta - self.reference[i])) + self.u_ff[i]


class PartnerFollower:
    """The transport skill that follows its partner: the same table indexed by a phase φ [s]
    that the force the partner adds along the path moves (compliant's PartnerPhase, a passive
    admittance on the phase's rate). Stateful: call :meth:`command` once per tick, in order."""

    def __init__(self, doc: dict):
        self.table = TransportSkill(doc)
        c = doc["follower"]
        if doc.get("version") == 1 or "chord_span" not in c:
            raise ValueError(
                "follower: this document's phase law (version 1) is not the one this "
                "evaluator runs; export the model again (its clock table reads as it is)"
            )
        self.push_scale, (self.rate_min, self.rate_max) = c["push_scale"], c["rate_bounds"]
        self.contact = c["contact_force"]
        self.gain = self.table.dt / (c["rate_time_constant"] + self.table.dt)
        self.direction, self.moving = self._paths(c)
        u, ff = self.direction, np.array(c["force_covariance"])  # (T, 3), (T, 3, 3) [N²]
        var = np.einsum("ti,tij,tj->t", u, ff, u)
        self.deadband = c["deadband_sigmas"] * np.sqrt(np.maximum(var, 0.0))
        f_bar = np.linalg.norm(self.table.reference[:, 6:9], axis=1)
        held = np.flatnonzero(f_bar > self.contact)  # the demonstrations' release after it
        release = int(held[-1]) + 1 if held.size else len(f_bar)
        self.wait_step = max(release - round(c["chord_span"] / self.table.dt), 0)
        self.reset()

    def _paths(self, c):
        """Per step: the unit chord of x̄ across ±chord_span (zero where it vanishes) and
        whether x̄ moves faster than min_speed there (difference across ±speed_span)."""
        dt, x = self.table.dt, self.table.reference[:, :3]
        n, i = len(x), np.arange(len(x))
        k, g = max(1, round(c["chord_span"] / dt)), max(1, round(c["speed_span"] / dt))
        chord = x[np.minimum(i + k, n - 1)] - x[np.maximum(i - k, 0)]
        length = np.linalg.norm(chord, axis=1)
        direction = np.zeros_like(chord)
        direction[length > 0] = chord[length > 0] / length[length > 0, None]
        local = x[np.minimum(i + g, n - 1)] - x[np.maximum(i - g, 0)]
        speed = np.linalg.norm(local, axis=1) / (2 * g * dt)
        return direction, (speed > c["min_speed"]) & (length > 0)

    def reset(self) -> None:
        self.phase, self.rate = 0.0, 1.0

    def command(self, x, dx, f) -> np.ndarray:
        """u (3,) [m/s²] at the current phase, then the phase advanced by one tick."""
        tb = self.table
        j = min(round(self.phase / tb.dt), tb.last)
        row, ff = tb.reference[j], tb.u_ff[j]
        if self.rate != 1.0:  # the reference moves at the phase's rate ρ
            f_bar = row[6:9]
            row = row.copy()
            row[3:6] *= self.rate
            ff = self.rate * self.rate * (ff + f_bar) - f_bar
        f = np.asarray(f, dtype=float)
        u = -(tb.K[j] @ (np.concatenate([x, dx, f]) - row)) + ff
        self._advance(f, j)
        return u

    def _advance(self, f, j) -> None:
        """With e = f − f̄ and c the unit chord: q = e_h·c_h + e_z c_z, or e_h·c_h alone when e
        pulls down (e_z ≤ 0), |e_h·c_h| exceeds the dead band and e_z c_z has the other sign;
        p = q shrunk by the dead band; ρ* = clip(1 + p/push_scale, rate_bounds) while the
        path moves and the robot holds something, 0 while it holds something within
        chord_span of the reference's release, else 1; ρ follows ρ* through a first-order
        filter; φ += ρ dt (never below 0)."""
        f_bar = self.table.reference[j, 6:9]
        e = f - f_bar
        target = 1.0
        holding = float(f @ f) > self.contact**2
        if holding and j >= self.wait_step:
            target = 0.0
        elif holding and self.moving[j]:
            c, band = self.direction[j], self.deadband[j]
            q = float(e[0] * c[0] + e[1] * c[1])
            vertical = float(e[2] * c[2])
            if e[2] > 0.0 or q * vertical >= 0.0 or abs(q) <= band:
                q += vertical
            excess = abs(q) - band
            push = math.copysign(excess, q) if excess > 0.0 else 0.0
            target = min(max(1.0 + push / self.push_scale, self.rate_min), self.rate_max)
        self.rate += self.gain * (target - self.rate)
        self.phase = max(self.phase + self.rate * self.table.dt, 0.0)


class DmpSkill:
    """A DMP integrated with the exact zero-order hold of its spring-damper part."""

    def __init__(self, doc: dict):
        for key in ("alpha", "beta", "gamma", "duration", "amplitude_tol", "scaling"):
            setattr(self, key, doc[key])
        self.centres, self.widths = np.array(doc["centres"]), np.array(doc["widths"])
        self.weights = np.array(doc["weights"])  # (n_dims, n_basis)
        self.y0, self.goal = np.array(doc["y0"]), np.array(doc["goal"])
        self.demo_range = np.array(doc["demo_range"])

    def scale(self, y0, goal) -> np.ndarray:
        """a_d = (goal − y0)/(G − Y0) per dimension; 1 where the demonstration came back
        (nearly) to its start, and for scaling "none"."""
        if self.scaling == "none":
            return np.ones(len(self.y0))
        amp = self.goal - self.y0
        scalable = (np.abs(amp) > self.amplitude_tol * self.demo_range) & (amp != 0)
        return np.where(scalable, (goal - y0) / np.where(scalable, amp, 1.0), 1.0)

    def forcing(self, t, tau, a) -> np.ndarray:
        """f(s(t)) = a ⊙ (s ψ(s)/Σψ(s)) θ, (T, n_dims), s = exp(−γ t/τ)."""
        s = np.exp(-self.gamma * np.asarray(t) / tau)
        expo = -self.widths * (s[:, None] - self.centres) ** 2
        expo -= expo.max(axis=1, keepdims=True)
        psi = np.exp(expo)
        g = s[:, None] * (psi / psi.sum(axis=1, keepdims=True))
        return g @ (self.weights * a[:, None]).T

    def zoh(self, tau: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """The exact hold of this DMP's spring-damper (:func:`zoh`)."""
        return zoh(self.alpha, self.beta, tau, dt)

    def rollout(self, y0=None, goal=None, dt=0.001, duration=None, horizon=None, dy0=None):
        """t (T,), y, ẏ, ÿ (T, n_dims) from y0 to goal, step by step."""
        y0 = self.y0 if y0 is None else np.asarray(y0, dtype=float)
        goal = self.goal if goal is None else np.asarray(goal, dtype=float)
        tau = self.duration if duration is None else float(duration)
        horizon = tau if horizon is None else float(horizon)
        t = np.arange(round(horizon / dt) + 1) * dt
        u = self.alpha * self.beta * goal + self.forcing(t, tau, self.scale(y0, goal))
        A, B = self.zoh(tau, dt)
        Y, V = np.empty_like(u), np.empty_like(u)
        y, v = y0.copy(), np.zeros_like(y0) if dy0 is None else np.asarray(dy0, dtype=float)
        for i in range(len(t)):
            Y[i], V[i] = y, v
            y, v = A[0, 0] * y + A[0, 1] * v + B[0] * u[i], A[1, 0] * y + A[1, 1] * v + B[1] * u[i]
        ddY = (u - self.alpha * self.beta * Y - self.alpha * tau * V) / tau**2
        return t, Y, V, ddY


def zoh(alpha, beta, tau: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """[y, v]_{k+1} = A_d [y, v]_k + B_d u_k for τ² v̇ = u − αβ y − ατ v, exactly:
    A_d = expm(M dt) in closed form, B_d = (I − A_d) e₁/(αβ)."""
    k = alpha * beta / tau**2
    damp = alpha / tau
    m = -0.5 * damp * dt
    disc = m * m - k * dt * dt
    if disc > 0:
        q = math.sqrt(disc)
        c, s = math.cosh(q), math.sinh(q) / q
    elif disc < 0:
        w = math.sqrt(-disc)
        c, s = math.cos(w), math.sin(w) / w
    else:
        c = s = 1.0
    e = math.exp(m)
    A = e * np.array([[c - m * s, s * dt], [-k * dt * s, c + (-damp * dt - m) * s]])
    B = np.array([1.0 - A[0, 0], -A[1, 0]]) / (alpha * beta)
    return A, B


# ------------------------------------------------------ quaternions, orientation DMPs
def qmul(p, q) -> np.ndarray:
    """Hamilton product p ⊗ q of quaternions (4,), w first."""
    pw, px, py, pz = p
    qw, qx, qy, qz = q
    return np.array(
        [
            pw * qw - px * qx - py * qy - pz * qz,
            pw * qx + px * qw + py * qz - pz * qy,
            pw * qy - px * qz + py * qw + pz * qx,
            pw * qz + px * qy - py * qx + pz * qw,
        ]
    )


def qconj(q) -> np.ndarray:
    return np.array([q[0], -q[1], -q[2], -q[3]])


def qexp(v) -> np.ndarray:
    """Unit quaternion of a rotation vector v (3,) [rad]."""
    half = 0.5 * math.sqrt(float(v @ v))
    sc = 1.0 - half * half / 6.0 if half < 1e-8 else math.sin(half) / half
    return np.concatenate([[math.cos(half)], 0.5 * sc * np.asarray(v, dtype=float)])


def qlog(q) -> np.ndarray:
    """Rotation vector (3,) [rad] of q, the shorter way (angle ≤ π)."""
    q = -q if q[0] < 0 else q
    s = math.sqrt(float(q[1:] @ q[1:]))
    w = q[0]
    k = 2.0 / w * (1.0 + s * s / (3.0 * w * w)) if s < 1e-8 else 2.0 * math.atan2(s, w) / s
    return k * q[1:]


def continuous_signs(Q) -> np.ndarray:
    """Quaternions (N, 4) each negated where needed so that q_t · q_{t−1} ≥ 0 (the first kept)."""
    Q = np.array(Q, dtype=float)
    flips = np.concatenate([[0], np.cumsum(np.sum(Q[1:] * Q[:-1], axis=1) < 0.0)])
    return Q * np.where(flips % 2 == 1, -1.0, 1.0)[:, None]


def angular_velocity(t, Q) -> np.ndarray:
    """ω (N, 3) [rad/s] of quaternions Q (N, 4) at times t (N ≥ 3) [s]: at each sample the
    neighbours read as r = log(q_j ⊗ q_i*) (the chart at q_i, where dr/dt = ω) and
    differentiated by the three-point formulas for non-uniform steps, one-sided at the ends."""
    n = len(Q)

    def r(i, j):
        return qlog(qmul(Q[j], qconj(Q[i])))

    h = np.diff(np.asarray(t, dtype=float))
    out = np.empty((n, 3))
    for i in range(1, n - 1):
        a, b = h[i - 1], h[i]
        out[i] = -b / (a * (a + b)) * r(i, i - 1) + a / (b * (a + b)) * r(i, i + 1)
    a, b = h[0], h[1]
    out[0] = (a + b) / (a * b) * r(0, 1) - a / (b * (a + b)) * r(0, 2)
    a, b = h[-2], h[-1]
    out[-1] = b / (a * (a + b)) * r(n - 1, n - 3) - (a + b) / (a * b) * r(n - 1, n - 2)
    return out


def jacobian_terms(e, v, acc):
    """ω = −J_r(e) v and ω̇ = −J_r(e) acc − (d/dt J_r) v for the error e, its rate v and
    second derivative acc (schema: J_r(e) = I − a [e]× + b [e]×²)."""
    th2 = float(e @ e)
    if math.sqrt(th2) < 0.05:
        q2 = th2 * th2
        a, b = 0.5 - th2 / 24.0 + q2 / 720.0, 1 / 6 - th2 / 120.0 + q2 / 5040.0
        da, db = -1 / 12 + th2 / 180.0 - q2 / 6720.0, -1 / 60 + th2 / 1260.0 - q2 / 60480.0
    else:
        t = math.sqrt(th2)
        sn, cs, half = math.sin(t), math.cos(t), math.sin(0.5 * t) / t
        a, b = 2.0 * half * half, (t - sn) / t**3
        da = (t * sn - 2.0 * (1.0 - cs)) / t**4
        db = (t * (1.0 - cs) - 3.0 * (t - sn)) / t**5
    c = np.cross(e, v)
    omega = -(v - a * c + b * np.cross(e, c))
    m = np.cross(e, acc)
    ev = float(e @ v)
    rate = -da * ev * c + db * ev * np.cross(e, c) + b * np.cross(v, c)
    return omega, -(acc - a * m + b * np.cross(e, m) + rate)


def jacobian_inverse_times(e, w) -> np.ndarray:
    """J_r(e)⁻¹ w = w + ½ e × w + c e × (e × w), c = 1/θ² − (1 + cos θ)/(2θ sin θ)."""
    th2 = float(e @ e)
    t = math.sqrt(th2)
    if t < 0.05:
        c = 1 / 12 + th2 / 720.0 + th2 * th2 / 30240.0
    else:
        c = 1.0 / th2 - (1.0 + math.cos(t)) / (2.0 * t * math.sin(t))
    x = np.cross(e, w)
    return w + 0.5 * x + c * np.cross(e, x)


class QuaternionDmpSkill:
    """An orientation DMP; :meth:`start` begins a run that a loop advances tick by tick."""

    def __init__(self, doc: dict):
        for key in ("formulation", "alpha", "beta", "gamma", "duration", "amplitude_tol"):
            setattr(self, key, doc[key])
        if self.formulation not in ("koutras", "ude"):
            raise ValueError(f"formulation: expected 'koutras' or 'ude', got {self.formulation!r}")
        self.scaling = doc["scaling"]
        self.centres, self.widths = np.array(doc["centres"]), np.array(doc["widths"])
        self.weights = np.array(doc["weights"])  # (3, n_basis) [rad]
        self.q0, self.goal = np.array(doc["q0"]), np.array(doc["goal"])
        self.e0, self.demo_range = np.array(doc["e0"]), np.array(doc["demo_range"])

    def branch_near(self, e, ref) -> np.ndarray:
        """Of θ n and (θ − 2π) n (one rotation), the rotation vector nearest ref."""
        theta = math.sqrt(float(e @ e))
        if theta == 0.0:
            return e
        other = e * (1.0 - 2.0 * math.pi / theta)
        return other if np.sum((other - ref) ** 2) < np.sum((e - ref) ** 2) else e

    def initial_error(self, q0, goal) -> np.ndarray:
        e = qlog(qmul(goal, qconj(q0)))
        return self.branch_near(e, self.e0) if self.formulation == "koutras" else e

    def scale(self, e0) -> np.ndarray:
        """a = e0/E0 per axis; 1 where the demonstration's error axis stayed (nearly) put,
        and for scaling "none"."""
        if self.scaling == "none":
            return np.ones(3)
        amp = self.e0
        ok = (np.abs(amp) > self.amplitude_tol * self.demo_range) & (amp != 0)
        return np.where(ok, e0 / np.where(ok, amp, 1.0), 1.0)

    def forcing(self, s, W) -> np.ndarray:
        """s Σ W ψ(s)/Σ ψ(s), (3,), the exponent shifted by its maximum."""
        x = -self.widths * (s - self.centres) ** 2
        psi = np.exp(x - x.max())
        return W @ psi * (s / psi.sum())

    def start(self, q0=None, goal=None, duration=None, omega0=None):
        q0 = self.q0 if q0 is None else np.asarray(q0, dtype=float)
        goal = self.goal if goal is None else np.asarray(goal, dtype=float)
        tau = self.duration if duration is None else float(duration)
        omega0 = np.zeros(3) if omega0 is None else np.asarray(omega0, dtype=float)
        return QuaternionDmpRunner(
            self, q0 / np.linalg.norm(q0), goal / np.linalg.norm(goal), tau, omega0
        )


class QuaternionDmpRunner:
    """One run: :meth:`step` returns q, ω [rad/s], ω̇ [rad/s²] (base frame) at t + dt;
    :meth:`set_goal` moves the goal (``docs/skill_schema.md``)."""

    def __init__(self, skill: QuaternionDmpSkill, q0, goal, tau, omega0):
        self.k, self.tau, self.q_start = skill, tau, q0
        self.kd = skill.formulation == "koutras"
        self.s, self.t = 1.0, 0.0
        self.dt = None
        if self.kd:
            self.e0 = skill.initial_error(q0, goal)
            self.goal = self._signed(goal, q0, self.e0)
            self.e = self.e0.copy()
            self.v = -jacobian_inverse_times(self.e0, omega0)
        else:
            self.e0 = qlog(qmul(goal, qconj(q0)))
            self.goal, self.q, self.omega = goal, q0.copy(), omega0.copy()
        self.W = skill.weights * skill.scale(self.e0)[:, None]
        self._outputs()

    @staticmethod
    def _signed(goal, q, e):
        return goal if float(qmul(goal, qconj(q)) @ qexp(e)) >= 0.0 else -goal

    def _outputs(self):
        k, tau = self.k, self.tau
        self.u = k.forcing(self.s, self.W)
        ab = k.alpha * k.beta
        if self.kd:
            acc = (self.u - ab * self.e - k.alpha * tau * self.v) / tau**2
            self.q = qmul(qexp(-self.e), self.goal)
            self.omega, self.domega = jacobian_terms(self.e, self.v, acc)
        else:
            err = qlog(qmul(self.goal, qconj(self.q)))
            self.domega = (ab * err - k.alpha * tau * self.omega + self.u) / tau**2

    def set_goal(self, goal) -> None:
        goal = np.asarray(goal, dtype=float)
        goal = goal / np.linalg.norm(goal)
        if self.kd:
            e = self.k.branch_near(qlog(qmul(goal, qconj(self.q))), self.e)
            self.goal = self._signed(goal, self.q, e)
            self.v = -jacobian_inverse_times(e, self.omega)
            self.e = e
            self.e0 = self.k.branch_near(qlog(qmul(goal, qconj(self.q_start))), self.e0)
        else:
            self.goal = goal
            self.e0 = qlog(qmul(goal, qconj(self.q_start)))
        self.W = self.k.weights * self.k.scale(self.e0)[:, None]
        self._outputs()

    def step(self, dt: float):
        k = self.k
        if dt != self.dt:
            self.A, self.B = zoh(k.alpha, k.beta, self.tau, dt)
            self.rho = math.exp(-k.gamma * dt / self.tau)
            self.dt = dt
        if self.kd:
            A, B = self.A, self.B
            self.e, self.v = (
                A[0, 0] * self.e + A[0, 1] * self.v + B[0] * self.u,
                A[1, 0] * self.e + A[1, 1] * self.v + B[1] * self.u,
            )
        else:  # semi-implicit Euler on S³
            self.omega = self.omega + dt * self.domega
            q = qmul(qexp(dt * self.omega), self.q)
            self.q = q / math.sqrt(float(q @ q))
        self.s *= self.rho
        self.t += dt
        self._outputs()
        return self.q.copy(), self.omega.copy(), self.domega.copy()


# ------------------------------------------------------------------ full-pose GMM
def transport_matrix(g, h) -> np.ndarray:
    """(3, 3): parallel transport from the tangent space at g to that at h (rotation-vector
    coordinates): w I + [v]× + v vᵀ / (1 + w) for r = [w, v] = h ⊗ g*, w ≥ 0."""
    r = qmul(h, qconj(g))
    r = -r if r[0] < 0 else r
    w, v = r[0], r[1:]
    cross = np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
    return w * np.eye(3) + cross + np.outer(v, v) / (1.0 + w)


class StiffnessMap:
    """Eq. 17–20 of a ``pose_gmm`` document's ``stiffness`` or ``rotational_stiffness``: K = E S
    Eᵀ with S = s(σ') (the continuous or the printed form, as :meth:`SedsSkill.eigenvalues`),
    σ' the σ rescaled by ``sigma_range`` when the map has one, else σ itself."""

    def __init__(self, st: dict):
        self.s_min, self.s_max = st["s_min"], st["s_max"]
        self.sig_lo, self.sig_hi = st["sigma_min"], st["sigma_max"]
        self.gain = 2.0 * st["k0"] / st["s_max"]
        self.centre = st["sigma_centre"]
        self.form = st["form"]
        if self.form not in ("continuous", "report"):
            raise ValueError(f"form: expected 'continuous' or 'report', got {self.form!r}")
        self.offset_w = float(
            _log_cosh(self.gain * (self.sig_hi - self.centre))
            - _log_sinh(self.gain * (self.sig_hi - self.sig_lo))
        )
        self.range = st.get("sigma_range")

    def rescaled(self, sigma) -> np.ndarray:
        if self.range is None:
            return sigma
        lo, hi = self.range
        if hi <= lo:
            return np.full_like(sigma, self.sig_lo)
        s_ = self.sig_lo + (sigma - lo) * ((self.sig_hi - self.sig_lo) / (hi - lo))
        return np.maximum(s_, 0.0)

    def eigenvalues(self, sigma) -> np.ndarray:
        s_ = self.rescaled(np.asarray(sigma, dtype=float))
        if self.form == "report":
            p1 = 0.5 * (self.s_max - self.s_min)
            s = p1 * (1.0 - np.tanh(self.gain * (s_ - self.centre))) + self.s_min
            s = np.where(s_ > self.sig_hi, self.s_min, s)
            return np.where(s_ < self.sig_lo, self.s_max, s)
        inside = np.clip(s_, self.sig_lo, self.sig_hi)
        log_w = (
            _log_sinh(self.gain * (inside - self.sig_lo))
            - _log_cosh(self.gain * (inside - self.centre))
            + self.offset_w
        )
        w = np.minimum(np.exp(log_w), 1.0)
        w = np.where(s_ >= self.sig_hi, 1.0, np.where(s_ <= self.sig_lo, 0.0, w))
        return (1.0 - w) * self.s_max + w * self.s_min

    def __call__(self, cov) -> np.ndarray:
        """K (N, 3, 3) of covariances (N, 3, 3)."""
        lam, E = np.linalg.eigh(0.5 * (cov + np.swapaxes(cov, 1, 2)))
        s = self.eigenvalues(np.sqrt(np.maximum(lam, 0.0)))
        K = np.einsum("nij,nj,nkj->nik", E, s, E)
        return 0.5 * (K + np.swapaxes(K, 1, 2))


def sqrt_psd(A) -> np.ndarray:
    """The symmetric square root of PSD matrices (N, 3, 3)."""
    lam, E = np.linalg.eigh(0.5 * (A + np.swapaxes(A, 1, 2)))
    return np.einsum("nij,nj,nkj->nik", E, np.sqrt(np.maximum(lam, 0.0)), E)


class ManifoldGmr:
    """GMR of a mixture on R^i × R^e × S³ on its Euclidean input (the first i columns):
    the output's mean [x̄, q̄] on R^e × S³ and its covariance in the tangent space there
    (Zeestraten et al., RA-L 2017). Shared by :class:`PoseGmmSkill` (i = 1: time, e = 3) and
    :meth:`SedsSkill.orientation` (i = 3: position, e = 0).

    Parameters
    ----------
    priors : (K,); means : (K, i + e + 4), the quaternion [w, x, y, z] last;
    covariances : (K, i + e + 3, i + e + 3) in the tangent space at each mean;
    n_in : i; max_iter, tol : the Fréchet mean's iteration; weighted : the covariance rule.
    """

    def __init__(self, priors, means, covariances, n_in, max_iter, tol, weighted):
        self.priors, self.means, self.n_in = priors, means, int(n_in)
        self.n_e = means.shape[1] - self.n_in - 4
        k, i = len(priors), self.n_in
        t = i + self.n_e + 3
        if means.shape != (k, t + 1) or covariances.shape != (k, t, t) or self.n_e < 0:
            raise ValueError(f"means, covariances: expected ({k}, {t + 1}) and ({k}, {t}, {t})")
        if np.any(np.abs(np.linalg.norm(means[:, -4:], axis=1) - 1.0) > 1e-9):
            raise ValueError("means: the quaternion columns are not unit")
        S = covariances
        S_ii = S[:, :i, :i]
        if np.any(np.linalg.eigvalsh(0.5 * (S_ii + np.swapaxes(S_ii, 1, 2))) <= 0):
            raise ValueError("covariances: a component's input covariance is not positive")
        self.var_in = S_ii
        self.L = np.linalg.cholesky(S_ii)
        # W = Σ_oi Σ_ii⁻¹ = (Σ_oi L⁻ᵀ) L⁻¹: far from the data W x is large, and this
        # order of rounding is the library's (compliant.gaussian.condition).
        L_inv = np.tril(np.linalg.inv(self.L))
        self.W = (S[:, i:, :i] @ np.swapaxes(L_inv, 1, 2)) @ L_inv
        C = S[:, i:, i:] - self.W @ S[:, :i, i:]
        self.C = 0.5 * (C + np.swapaxes(C, 1, 2))  # conditional covariances in T_μk
        # v_k = W_k x + b_k with b_k = −W_k μ_k,in: far from the data |v| is large and this
        # order of rounding is the library's (one form of the same affine map).
        self.b = -np.einsum("koi,ki->ko", self.W, means[:, :i])
        self.max_iter, self.tol, self.weighted = int(max_iter), float(tol), bool(weighted)

    def responsibilities(self, X) -> np.ndarray:
        """h_k(x), (N, K): π_k N(x | μ_k,in, Σ_k,in) normalised in the log domain."""
        X = np.asarray(X, dtype=float).reshape(-1, self.n_in)
        with np.errstate(divide="ignore"):
            log_w = np.log(self.priors) - np.log(np.diagonal(self.L, axis1=1, axis2=2)).sum(1)
        if self.n_in == 1:  # the time input: no solve
            log_w = log_w - 0.5 * (X - self.means[:, 0]) ** 2 / self.var_in[:, 0, 0]
        else:
            log_w = np.repeat(log_w[None, :], len(X), axis=0)
            for c in range(len(self.priors)):
                z = np.linalg.solve(self.L[c], (X - self.means[c, : self.n_in]).T)
                log_w[:, c] -= 0.5 * np.sum(z * z, axis=0)
        log_w -= log_w.max(axis=1, keepdims=True)
        h = np.exp(log_w)
        return h / h.sum(axis=1, keepdims=True)

    def _one(self, h, x):
        """x̄ (e), q̄ (4) and Σ̂ (e + 3, e + 3) at one input x (i,), weights h (K,)."""
        k, i, e = len(h), self.n_in, self.n_e
        V = self.b.copy()  # tangent conditional means (K, e + 3)
        for j in range(i):
            V += x[j] * self.W[:, :, j]
        xk = self.means[:, i : i + e] + V[:, :e]
        qm = self.means[:, i + e :]
        qk = np.array([qmul(qexp(V[c, e:]), qm[c]) for c in range(k)])
        qk /= np.linalg.norm(qk, axis=1, keepdims=True)
        xbar = h @ xk
        best = int(np.argmax(h))
        signs = np.where(qk @ qk[best] < 0.0, -1.0, 1.0)
        mu = (h * signs) @ qk
        mu /= np.linalg.norm(mu)
        for _ in range(self.max_iter):  # Gauss–Newton for the weighted Fréchet mean
            step = h @ np.array([qlog(qmul(qk[c], qconj(mu))) for c in range(k)])
            mu = qmul(qexp(step), mu)
            mu /= np.linalg.norm(mu)
            if math.sqrt(float(step @ step)) <= self.tol:
                break
        q = -mu if mu[0] < 0.0 else mu
        cov = np.zeros((e + 3, e + 3))
        for c in range(k):
            T = np.eye(e + 3)
            T[e:, e:] = transport_matrix(qk[c], q) @ transport_matrix(qm[c], qk[c])
            w = h[c] * h[c] if self.weighted else h[c]
            cov += w * (T @ self.C[c] @ T.T)
            if not self.weighted:
                d = np.concatenate([xk[c] - xbar, qlog(qmul(qk[c], qconj(q)))])
                cov += h[c] * np.outer(d, d)
        return xbar, q, 0.5 * (cov + cov.T)

    def predict(self, X):
        """x̄ (N, e), q̄ (N, 4) (w ≥ 0) and Σ̂ (N, e + 3, e + 3) for inputs X (N, i)."""
        X = np.asarray(X, dtype=float).reshape(-1, self.n_in)
        h = self.responsibilities(X)
        out = [self._one(h[n], X[n]) for n in range(len(X))]
        return tuple(np.array([o[j] for o in out]) for j in range(3))


def _manifold_gmr(doc: dict, layout: list, n_in: int) -> ManifoldGmr:
    """The :class:`ManifoldGmr` of a document's (or block's) mixture, its layout checked."""
    if doc.get("layout") != layout:
        raise ValueError(f"layout: expected {layout}, got {doc.get('layout')!r}")
    if doc.get("covariance_rule") not in ("total", "weighted"):
        raise ValueError(f"covariance_rule: got {doc.get('covariance_rule')!r}")
    fm = doc["frechet_mean"]
    return ManifoldGmr(
        np.array(doc["priors"], dtype=float),
        np.array(doc["means"], dtype=float),
        np.array(doc["covariances"], dtype=float),
        n_in,
        fm["max_iter"],
        fm["tol"],
        doc["covariance_rule"] == "weighted",
    )


QUAT = ["quat_w", "quat_x", "quat_y", "quat_z"]


def _rotational_map(st: dict) -> StiffnessMap:
    rotational = StiffnessMap(st)
    if rotational.range is not None:
        raise ValueError("rotational_stiffness: its σ is not rescaled (no sigma_range)")
    return rotational


class PoseGmmSkill:
    """A full-pose GMM on time, t → [x, q] (schema ``pose_gmm``), for times t (N,) [s]."""

    def __init__(self, doc: dict):
        self.gmr = _manifold_gmr(doc, ["t", "x_0", "x_1", "x_2", *QUAT], 1)
        self.priors, self.means = self.gmr.priors, self.gmr.means
        self.translational = StiffnessMap(doc["stiffness"])
        self.rotational = _rotational_map(doc["rotational_stiffness"])
        self.inertia = float(doc["damping"]["rotational_inertia"])
        self.time_span = tuple(doc["time_span"])
        self.dt, self.steps = float(doc["dt"]), int(doc["steps"])

    def responsibilities(self, t) -> np.ndarray:
        """h_k(t), (N, K): π_k N(t | μ_k,t, σ²_k,t) normalised in the log domain."""
        return self.gmr.responsibilities(np.atleast_1d(np.asarray(t, dtype=float)))

    def predict(self, t):
        """x̄ (N, 3) [m], q̄ (N, 4) (w ≥ 0) and Σ̂ (N, 6, 6) in the tangent space at [x̄, q̄]."""
        return self.gmr.predict(np.atleast_1d(np.asarray(t, dtype=float)))

    def grid(self) -> np.ndarray:
        """The model times simulate plays, t0 + dt · i, i = 0 … steps (``dt``, ``steps``)."""
        return self.time_span[0] + self.dt * np.arange(self.steps + 1)

    def reference(self, t=None):
        """The commands along times t (N ≥ 3,) [s], strictly increasing (default
        :meth:`grid`), as simulate feeds the impedance each tick: x_d = x̄(t) (N, 3) [m], ẋ_d
        (N, 3) [m/s], q_d = q̄(t) (N, 4) with its sign made continuous along the rows (the
        first kept) and ω_d (N, 3) [rad/s] in the base frame.

        Like compliant, ẋ_d and ω_d are not the exact rates of x̄ and q̄ but second-order
        differences along t: ``np.gradient(x̄, t − t0, edge_order=2)`` and
        :func:`angular_velocity`; on a window of the grid they match simulate's at the
        window's interior rows (its two end rows are one-sided)."""
        t = self.grid() if t is None else np.asarray(t, dtype=float)
        if t.ndim != 1 or t.size < 3 or not np.all(np.diff(t) > 0.0):
            raise ValueError("t: expected at least 3 strictly increasing times [s]")
        x, q, _ = self.predict(t)
        tau = t - self.time_span[0]  # the arm's clock, 0 at t0 (the rounding simulate has)
        q = continuous_signs(q)
        return x, np.gradient(x, tau, axis=0, edge_order=2), q, angular_velocity(tau, q)

    def gains(self, cov, rotational_factor: float = 1.0, inertia=None):
        """K [N/m], K_R [N·m/rad] and the damping D = 2√K, D_R = 2√(K_R I_R), each (N, 3, 3),
        of covariances (N, 6, 6); ``rotational_factor`` scales K_R (a light wrist)."""
        K = self.translational(cov[:, :3, :3])
        K_R = rotational_factor * self.rotational(cov[:, 3:, 3:])
        inertia = self.inertia if inertia is None else inertia
        return K, K_R, 2.0 * sqrt_psd(K), 2.0 * sqrt_psd(K_R * inertia)


def main(argv=None) -> int:
    """``python examples/skill_evaluator.py SKILL.json``: a few evaluations of the skill;
    exit status 2 with one line for a file that cannot be read as a skill."""
    parser = argparse.ArgumentParser(
        prog="skill_evaluator.py",
        description="Evaluate a skill written by `compliant export` (schema "
        f"{SCHEMA}, version {VERSION}) in plain numpy and print a few evaluations.",
    )
    parser.add_argument("skill", metavar="SKILL.json", help="the exported skill document")
    args = parser.parse_args(argv)
    try:
        doc = load(args.skill)
        sk = skill(doc)
    except (OSError, ValueError, KeyError, TypeError) as exc:
        parser.error(f"SKILL.json: {exc}")
    print(f"{doc['kind']} skill, exported by {doc.get('exported_by')}")
    if isinstance(sk, SedsSkill):
        x = np.array(doc["stiffness"]["calibrated_along"]["start"])
        K, _ = sk.gains(x)
        print(f"at {x.tolist()} m: velocity {sk.velocity(x)[0].tolist()} m/s")
        print(f"stiffness eigenvalues {np.linalg.eigvalsh(K[0]).tolist()} N/m")
        if sk.tool is not None:
            q, _, K_R, _ = sk.orientation(x)
            print(f"orientation {q[0].tolist()}, K_R eigenvalues ", end="")
            print(f"{np.linalg.eigvalsh(K_R[0]).tolist()} N m/rad")
    elif isinstance(sk, TransportSkill):
        ref = sk.reference[0]
        print(f"{sk.last + 1} ticks of {sk.dt} s; u at tick 0 on the reference:")
        print(sk.command(0, ref[:3], ref[3:6], ref[6:9]).tolist())
    elif isinstance(sk, PoseGmmSkill):
        t = np.linspace(*sk.time_span, 3)
        x, q, cov = sk.predict(t)
        K, K_R, _, _ = sk.gains(cov)
        for n in range(len(t)):
            print(f"t = {t[n]:.3g} s: x {x[n].tolist()} m, q {q[n].tolist()}")
            print(
                f"  K eigenvalues {np.linalg.eigvalsh(K[n]).tolist()} N/m, K_R eigenvalues "
                f"{np.linalg.eigvalsh(K_R[n]).tolist()} N m/rad"
            )
    elif isinstance(sk, QuaternionDmpSkill):
        run = sk.start()
        for _ in range(round(sk.duration / 0.001)):
            q, _, _ = run.step(0.001)
        print(f"{sk.formulation} run {run.t:.3g} s from {sk.q0.tolist()} to {q.tolist()}")
    else:
        t, Y, _, _ = sk.rollout()
        print(f"rollout {t[-1]:.3g} s from {Y[0].tolist()} to {Y[-1].tolist()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
