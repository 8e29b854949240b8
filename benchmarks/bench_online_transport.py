"""The online tick of the collaborative transport, timed as a real loop runs it (issue 12 item 4,
issue 20 item 7): median, 90th and 99th percentile, accuracy, and the ratio to the reference.

Measured in one run, on the same demonstrations (6 from the task-space world, TP-GMM K = 12,
the experiment's MI: r = 0.01, Rᵛ by ``force_input_weight``, floors ``MI_FLOORS``,
``couple_force=False``), along the same ticks: the phase runs at 1 kHz from 2.0 s while the goal
slides 5 cm along y and turns by 10°, so that the two object frames move relative to each other.
The loop reads both objects' poses at every tick, with white measurement noise of standard
deviation 0, (1 mm per axis, 0.5° in yaw) and (5 mm, 2°). A whole tick is

    measured poses → frames_for (A, b of the [t, x, ẋ, f] layout) → OnlineReference.command
    (the frames' halves of Eq. 1, the product, GMR at the phase, Q, the warm Riccati solve,
    the law) → u;

the reference tick is the same from the same poses by the slow exact path: ``Pose.frame()
.expand`` (Frame objects), ``frame_reference`` (product and GMR) and
``MinimalIntervention.command`` (a cold ``solve_care`` and the law), on every 7th tick.

Accuracy, on those ticks (the online tick's promise, ``compliant/gains/online.py``):

- S: ‖S − S*‖_F / ‖S*‖_F ≤ rtol (1e-11), S* the Riccati solution of the reference's Q to
  rounding (its ``solve_care`` answer refined by Newton steps, each Lyapunov equation by SciPy's
  Bartels–Stewart solver): the warm iteration's own stopping rule;
- u: |u − u_ref| within the first-order budget s_S (rtol‖S*‖_F + ‖S_ref − S*‖_F) + s_ζ̄‖Δζ̄‖ +
  s_ζ̄̇‖Δζ̄̇‖ (``law_sensitivity``); printed as the largest ratio |Δu| / budget (≤ 1), beside
  |Δu|/|u| and κ rtol = s_S‖S*‖_F rtol/|u|, what the solver's tolerance alone guarantees.

Then: one Riccati solve alone (``solve_care`` cold and the warm solve of a tick, against SciPy's
``solve_continuous_are``), the follower ``TransportSkill(TPGMM, phase=PartnerPhase)`` with the
frames from the same measured poses at every tick (frames_for + ``step``: the phase's update
besides), and ``TransportSkill`` with static frames (the plan indexed) and over a TP-HSMM.

The whole tick runs its 2000 ticks in PASSES = 7 passes, fresh objects each (their commands
equal pass by pass, checked): its medians are over the seven passes' ticks, each pass's median
printed beside them, and the accuracy is the first pass's.

Goal of the issue: ≤ 100 µs median for the whole tick with noisy poses, judged on each noise
level's least disturbed pass (the smallest of its passes' medians), as ``timeit`` takes the best
of its repeats: other jobs only add time, so a tick slower than the goal fails it in every pass.
Wall times on a machine shared with other jobs: the load average is printed at the start and
the end; compare the ratios, measured in the same run.

BLAS runs single-threaded unless the environment says otherwise (9×9 problems gain nothing
from threads, and contention on a busy machine inflates every small call).

    python benchmarks/bench_online_transport.py
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")  # before numpy loads its BLAS

import time  # noqa: E402

import numpy as np  # noqa: E402
import scipy.linalg  # noqa: E402

from compliant.gains import OnlineReference  # noqa: E402
from compliant.gains.minimal_intervention import (  # noqa: E402
    MinimalIntervention,
    force_input_weight,
    frame_reference,
)
from compliant.gains.online import law_sensitivity  # noqa: E402
from compliant.linalg import care_residual, solve_care  # noqa: E402
from compliant.models import TPGMM, TPHSMM  # noqa: E402
from compliant.policies.transport import (  # noqa: E402
    FIELDS,
    MI_FLOORS,
    STATE_FIELDS,
    PartnerPhase,
    TransportSkill,
    frames_for,
)
from compliant.sim.transport import (  # noqa: E402
    GOAL_BOX,
    MAX_YAW,
    START_BOX,
    Pose,
    TransportScene,
    random_pose,
    record_demonstrations,
)

N_TICKS = 2000  # the online tick and the skills
EVERY = 7  # the reference path (1–3 ms a tick) and the accuracy checks on every 7th tick
PASSES = 7  # of the timed online ticks, fresh objects each: a burst of other jobs moves one
#: Measurement noise of the poses: standard deviation per position axis [m] and of yaw [rad].
NOISE = ((0.0, 0.0), (1e-3, np.deg2rad(0.5)), (5e-3, np.deg2rad(2.0)))


def ticks(fn, n: int) -> np.ndarray:
    """Wall time of each of ``n`` calls ``fn(i)`` [s]."""
    out = np.empty(n)
    for i in range(n):
        start = time.perf_counter()
        fn(i)
        out[i] = time.perf_counter() - start
    return out


def measured_poses(start: Pose, goal: Pose, n: int, noise, seed: int = 2):
    """The poses a loop reads at each of ``n`` ticks while the goal slides 5 cm along y and
    turns by 10°, each with white noise (σ_position [m], σ_yaw [rad]) ``noise``."""
    rng = np.random.default_rng(seed)
    sigma_p, sigma_yaw = noise
    out = []
    for i in range(n):
        s = i / n
        goal_now = Pose(goal.position + [0.0, 0.05 * s, 0.0], goal.yaw + np.deg2rad(10.0) * s)
        out.append(
            tuple(
                Pose(
                    pose.position + sigma_p * rng.standard_normal(3),
                    float(pose.yaw + sigma_yaw * rng.standard_normal()),
                )
                for pose in (start, goal_now)
            )
        )
    return out


def slow_frames(start: Pose, goal: Pose, fields=FIELDS):
    """What ``frames_for`` returned before its fast path: the Frame objects expanded."""
    expanded = [start.frame().expand(fields), goal.frame().expand(fields)]
    return np.stack([f.A for f in expanded]), np.stack([f.b for f in expanded])


def setup():
    scene = TransportScene()
    demos, _ = record_demonstrations(scene, 6, random_state=np.random.default_rng(0))
    X, lengths = demos.stack(FIELDS)
    tp = TPGMM(n_components=12, reg=1e-5, random_state=0).fit(
        X, *demos.stack_frames(FIELDS), lengths
    )
    r_v, _ = force_input_weight(
        0.01, [d.t for d in demos], [d.dx for d in demos], [d.f for d in demos]
    )
    mi = MinimalIntervention(dim=3, r=0.01, r_v=r_v, reg=MI_FLOORS, couple_force=False)
    rng = np.random.default_rng(1)
    poses = random_pose(rng, START_BOX, MAX_YAW), random_pose(rng, GOAL_BOX, MAX_YAW)
    zeta = np.concatenate([demos[0].x[100], demos[0].dx[100], demos[0].f[100]])
    return scene, demos, tp, mi, poses, zeta


def line(name: str, t: np.ndarray, reference: np.ndarray | None, extra: str = "") -> None:
    med, p90, p99 = (np.percentile(t, q) * 1e6 for q in (50, 90, 99))
    ratio = "" if reference is None else f"  {np.median(reference) / np.median(t):6.1f}x"
    print(f"{name:58s}: median {med:7.1f} µs, p90 {p90:7.1f}, p99 {p99:7.1f}{ratio}{extra}")


def exact_riccati(mi, Q):
    """S of Eq. 8 to rounding, independently of the online kernels: ``solve_care`` refined by
    Newton steps (Kleinman 1968), each Lyapunov equation by SciPy's Bartels–Stewart solver."""
    S = solve_care(mi.A, mi.B, Q, mi.R)
    G = mi.B @ np.linalg.solve(mi.R, mi.B.T)
    for _ in range(3):
        res = mi.A.T @ S + S @ mi.A - S @ G @ S + Q
        S = S + scipy.linalg.solve_continuous_lyapunov((mi.A - G @ S).T, -res)
        S = 0.5 * (S + S.T)
    return S


def whole_ticks(tp, mi, scene, poses, zeta, noise):
    """The whole online tick from measured poses, and the reference path on every EVERY-th."""
    measured = measured_poses(*poses, N_TICKS, noise)
    phase = 2.0 + np.arange(N_TICKS) * scene.dt
    t_tick, t_frames = np.empty((PASSES, N_TICKS)), np.empty((PASSES, N_TICKS))
    for k in range(PASSES):  # fresh objects each pass, the same ticks (module docstring)
        online = OnlineReference(tp, mi)
        u_now = np.empty((N_TICKS, 3))
        kept_now = {}  # what the accuracy checks read, copied outside the timed region
        for i in range(N_TICKS):
            start = time.perf_counter()
            A, b = frames_for(*measured[i])
            middle = time.perf_counter()
            u_now[i] = online.command(zeta, A, b, phase[i])
            t_tick[k, i] = time.perf_counter() - start
            t_frames[k, i] = middle - start
            if i % EVERY == 0:
                kept_now[i] = (online.S, online.last_reference.copy(), online._dzeta.copy())
        if k == 0:
            u_on, kept, first = u_now, kept_now, online
        elif not np.array_equal(u_now, u_on):
            raise AssertionError("a pass of the same ticks gave other commands")
    online = first
    checked = sorted(kept)

    def ref_tick(j):
        i = checked[j]
        A, b = slow_frames(*measured[i])
        mi.command(zeta, *frame_reference(tp, A, b, phase[i]))

    t_ref = ticks(ref_tick, len(checked))
    t_slow = ticks(lambda j: slow_frames(*measured[checked[j]]), len(checked))
    s_err = u_rel = worst = kappa = 0.0
    for i in checked:
        A, b = slow_frames(*measured[i])
        zeta_bar, cov, dzeta_bar = frame_reference(tp, A, b, phase[i])
        u_ref = mi.command(zeta, zeta_bar, cov, dzeta_bar)
        Q, S_ref = mi._solve(cov[None])
        S_star = exact_riccati(mi, Q[0])
        S, own_bar, own_rate = kept[i]
        norm = np.linalg.norm(S_star)
        s_err = max(s_err, np.linalg.norm(S - S_star) / norm)
        s_S, s_ref, s_rate = law_sensitivity(mi, S_star, zeta, zeta_bar, dzeta_bar)
        budget = (
            s_S * (online.rtol * norm + np.linalg.norm(S_ref[0] - S_star))
            + s_ref * np.linalg.norm(own_bar - zeta_bar)
            + s_rate * np.linalg.norm(own_rate - dzeta_bar)
        )
        du = np.linalg.norm(u_on[i] - u_ref)
        u_rel = max(u_rel, du / np.linalg.norm(u_ref))
        worst = max(worst, du / budget)
        kappa = max(kappa, s_S * norm * online.rtol / np.linalg.norm(u_ref))
    st = online.stats
    label = "no noise" if noise[0] == 0 else f"{noise[0] * 1e3:g} mm / {np.rad2deg(noise[1]):g}°"
    print(f"-- measured poses, noise {label}")
    line("reference: Frame.expand + frame_reference + command", t_ref, None)
    line("whole tick: frames_for + OnlineReference.command", t_tick.ravel(), t_ref, spread(t_tick))
    line("  of which frames_for", t_frames.ravel(), t_slow, "  (against Frame.expand)")
    print(
        f"{'':60s}per tick {st['iterations'] / st['ticks']:.2f} iterations, "
        f"{st['refreshes'] / st['ticks']:.3f} LU refactorisations (45×45), {st['solves']} cold"
    )
    print(
        f"{'':60s}‖S − S*‖/‖S*‖ ≤ {s_err:.1e} (rtol {online.rtol:g}); |Δu|/|u| ≤ {u_rel:.1e}; "
        f"|Δu|/budget ≤ {worst:.2g} (κ rtol ≤ {kappa:.1e}); {len(checked)} ticks"
    )
    return measured, t_ref, np.median(t_tick, axis=1).min()


def spread(t) -> str:
    """The passes' medians of wall times t (PASSES, n) [s], as printed beside a line."""
    med = np.median(t, axis=1) * 1e6
    return f"  (passes' medians {med.min():.1f}–{med.max():.1f})"


def verdict(worst: float, goal: float = 100e-6) -> str:
    """Whether the largest of the cases' least disturbed medians ``worst`` [s] meets ``goal``."""
    met = "met" if worst <= goal else "NOT met"
    return f"the least disturbed pass's median, at most {worst * 1e6:.1f} µs over the cases — {met}"


def riccati_lines(tp, mi, scene, measured) -> None:
    """One Riccati solve alone, on the Q of the last of 50 ticks with noisy poses, against SciPy."""
    phase = 2.0 + np.arange(len(measured)) * scene.dt
    frames = [frames_for(*p) for p in measured]
    i = len(frames) - 1
    Q, _ = mi._solve(frame_reference(tp, *frames[i], phase[i])[1][None])
    Q = Q[0]
    S_scipy = scipy.linalg.solve_continuous_are(mi.A, mi.B, Q, mi.R)
    S_cold = solve_care(mi.A, mi.B, Q, mi.R)
    # The warm solve of a tick: from the state the 50 ticks before it left.
    warm = OnlineReference(tp, mi)
    for j in range(i - 50, i):
        warm.command(np.zeros(9), *frames[j], phase[j])
    buffers = (warm._hist, warm._state, warm._lu, warm._piv, warm._score)
    saved = [a.copy() for a in buffers]
    q_min = 1.0 / np.trace(np.linalg.inv(Q))

    def warm_solve(_):
        for a, b in zip(buffers, saved, strict=True):
            a[:] = b
        warm._riccati(Q, q_min)

    t_scipy = ticks(lambda _: scipy.linalg.solve_continuous_are(mi.A, mi.B, Q, mi.R), 200)
    t_cold = ticks(lambda _: solve_care(mi.A, mi.B, Q, mi.R), 200)
    t_warm = ticks(warm_solve, 2000)
    S_warm = warm.S

    def acc(S):
        rel = np.linalg.norm(S - S_scipy) / np.linalg.norm(S_scipy)
        return f"  (residual {care_residual(mi.A, mi.B, Q, mi.R, S):.1e}, vs SciPy {rel:.1e})"

    print("-- one Riccati solve (Eq. 8, n = 9), a tick's Q (poses with 1 mm / 0.5° noise)")
    line("scipy solve_continuous_are", t_scipy, None, acc(S_scipy))
    line("solve_care, cold", t_cold, t_scipy, acc(S_cold))
    line("OnlineReference warm solve (after 50 ticks)", t_warm, t_scipy, acc(S_warm))


def follower_lines(tp, mi, scene, poses, zeta, t_ref) -> None:
    """The skill that follows its partner, the frames from measured poses at every tick: the
    frames, the product for the frames of now, GMR at the phase, the warm Riccati solve, the
    law and the phase's update."""
    zeta_f = zeta + np.r_[np.zeros(6), -3.0, 0.0, 0.0]  # a partner holding back: ρ ≠ 1
    print("-- TransportSkill(TPGMM, PartnerPhase), frames from measured poses every tick")
    for noise in NOISE:
        measured = measured_poses(*poses, N_TICKS, noise)
        follow = TransportSkill(
            tp, mi, dt=scene.dt, horizon=scene.duration, phase=PartnerPhase(scene.dt)
        )
        follow.reset(*frames_for(*measured[0]))

        def tick(i, follow=follow, measured=measured):
            follow.step(zeta_f, *frames_for(*measured[i]))

        label = (
            "no noise" if noise[0] == 0 else f"{noise[0] * 1e3:g} mm / {np.rad2deg(noise[1]):g}°"
        )
        line(f"  frames_for + step, {label}", ticks(tick, N_TICKS), t_ref)


def skill_lines(scene, demos, tp, mi, poses, zeta, t_ref) -> None:
    lengths = demos.stack(FIELDS)[1]
    hsmm = TPHSMM(n_components=12, dt=0.02, random_state=0).fit(
        demos.stack(STATE_FIELDS)[0], *demos.stack_frames(STATE_FIELDS), lengths
    )
    A10, b10 = frames_for(*poses, FIELDS)
    A9, b9 = frames_for(*poses, STATE_FIELDS)
    driven = TransportSkill(tp, mi, dt=scene.dt, horizon=scene.duration)
    driven.reset(A10, b10)
    t_driven = ticks(lambda i: driven.step(zeta), N_TICKS)
    free = TransportSkill(hsmm, mi, dt=scene.dt)
    free.reset(A9, b9)
    t_free = ticks(lambda i: free.step(zeta), N_TICKS)
    moving = TransportSkill(hsmm, mi, dt=scene.dt)
    moving.reset(A9, b9)
    t_moving = ticks(lambda i: moving.step(zeta, A9, b9 + 1e-6 * (i % 7)), 300)
    print("-- TransportSkill, other kinds (ratios against the reference path, 1 mm / 0.5°)")
    line("TransportSkill(TPGMM), static frames (plan indexed)", t_driven, t_ref)
    line("TransportSkill(TPHSMM), static frames", t_free, t_ref)
    line("TransportSkill(TPHSMM), frames passed every tick", t_moving, t_ref)


def load() -> str:
    one, five, fifteen = os.getloadavg()
    return f"load average {one:.2f}, {five:.2f}, {fifteen:.2f} on {os.cpu_count()} cores"


def main() -> None:
    scene, demos, tp, mi, poses, zeta = setup()
    OnlineReference(tp, mi).command(zeta, *frames_for(*poses), 2.0)  # load the kernels
    print(
        f"TP-GMM K = {tp.n_components}, P = {tp.n_frames_}, D = {tp.n_features_in_}; "
        f"{N_TICKS} ticks at 1 kHz (reference: every {EVERY}th); {load()}"
    )
    refs = {}
    for noise in NOISE:
        refs[noise] = whole_ticks(tp, mi, scene, poses, zeta, noise)
    measured, t_ref, _ = refs[NOISE[1]]
    worst = max(refs[noise][2] for noise in NOISE[1:])
    riccati_lines(tp, mi, scene, measured[:200])
    follower_lines(tp, mi, scene, poses, zeta, t_ref)
    skill_lines(scene, demos, tp, mi, poses, zeta, t_ref)
    print(f"at the end: {load()}")
    print(
        "goal: ≤ 100 µs median for the whole tick (poses in, u out) with noisy poses: "
        + verdict(worst)
    )


if __name__ == "__main__":
    main()
