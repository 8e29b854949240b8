"""The full-pose online transport tick (issue 22, §6), timed as a loop runs it, against the
uncompiled path and the position-only tick in the same run, from the same poses.

Measured in one run: 6 full-pose demonstrations of a tray carried level between two objects
whose yaws differ across them (``compliant.data.synthetic.level_tray_transport``: start yaws in
±0.4 rad, goal yaws in [−0.3, 0.5] rad, 250 samples over 2.5 s, seed 0), a TP-GMM on
[t, x, q, ẋ, ω, f, τ] (R¹⁶ × S³, K = 12, P = 2, seed 0), ``PoseMinimalIntervention`` as the
transport uses it (r = 0.01, Rᵘ and Rᵛ by ``pose_input_weights``, floors
``pose_floors(MI_FLOORS)``, ``couple_force=False``, translation and rotation decoupled). The
phase runs at 1 kHz from 0.25 s for 2000 ticks while the goal slides 5 cm along y and turns by
10°; the loop reads both objects' poses (positions and unit quaternions) at every tick with
white noise of 0, (1 mm, 0.5° in yaw) and (5 mm, 2°) — the poses of
``bench_online_transport.measured_poses`` — for a goal yaw inside the demonstrated range
(0.2 rad) and one beyond it (1.3 rad, 0.8 rad past the largest). A whole tick is

    measured positions, quaternions → PoseOnlineReference.command (the frames, Eq. 1 on the
    manifold for every component, GMR at the phase, ζ̄̇, the two warm Riccati solves, the law)
    → u = [linear, angular acceleration];

the reference tick is the same from the same poses by the uncompiled path, on every 7th tick:
``Frame.from_pose(p, R(q)).expand(POSE_FIELDS)``, ``pose_frame_reference`` (TP-GMM's product on
the manifold and its GMR) and ``PoseMinimalIntervention.command`` (cold ``solve_care`` for both
blocks). The position-only tick (``frames_for`` + ``OnlineReference.command``, the transport's
model of ``bench_online_transport``) runs on the same measured poses. Each case runs both
ticks' 2000 ticks in PASSES = 7 passes, fresh objects each (the full-pose commands equal pass
by pass, checked), the two one after the other in each pass: the medians are over the seven
passes' ticks, each pass's median printed beside them, and the ratio to the position-only tick
is the median of the passes' ratios — a burst of other jobs then moves one pass, not the
result.

Accuracy on the checked ticks: ζ̄ against the reference's (relative), and u within the
first-order budget of each block of the law (``pose_law_sensitivity``: s_S (rtol‖S*‖ + the
reference solve's error + how far S* moves with the tick's Σ̂) + s_ζ̄‖δζ̄‖ + s_ζ̄̇‖δζ̄̇‖, S* the
Riccati solution of the reference's Q refined by Newton steps), printed as the largest ratio
|Δu| / budget (≤ 1) beside |Δu|/|u|.

Goal of the issue: ≤ 100 µs median for the whole tick, in each of the six cases. The last line
judges it on each case's least disturbed pass (the smallest of its passes' medians), as
``timeit`` takes the best of its repeats: other jobs only add time, so a tick slower than the
goal fails it in every pass, and a burst that slows most passes does not fail a tick that meets
it. Wall times on a machine shared with other jobs: the
load average is printed at the start and the end; compare the ratios.

    python benchmarks/bench_pose_online.py
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")  # before numpy loads its BLAS

import time  # noqa: E402

import numpy as np  # noqa: E402
from bench_online_transport import (  # noqa: E402
    EVERY,
    N_TICKS,
    NOISE,
    PASSES,
    exact_riccati,
    line,
    load,
    measured_poses,
    spread,
    ticks,
    verdict,
)
from bench_online_transport import setup as position_setup  # noqa: E402

from compliant.data.frame import Frame  # noqa: E402
from compliant.data.synthetic import TRAY_GOAL, TRAY_START, level_tray_transport  # noqa: E402
from compliant.gains import OnlineReference, PoseMinimalIntervention  # noqa: E402
from compliant.gains.pose_intervention import (  # noqa: E402
    pose_error,
    pose_floors,
    pose_input_weights,
)
from compliant.gains.pose_online import (  # noqa: E402
    POSE_FIELDS,
    PoseOnlineReference,
    law_blocks,
    pose_frame_reference,
    pose_law_sensitivity,
)
from compliant.manifolds import Euclidean, Product, UnitQuaternion, quat_to_matrix  # noqa: E402
from compliant.models import TPGMM  # noqa: E402
from compliant.policies.transport import MI_FLOORS, frames_for  # noqa: E402
from compliant.sim.transport import Pose  # noqa: E402

#: The goal object's yaw [rad]: inside the demonstrated goal yaws [−0.3, 0.5] and beyond them.
GOAL_YAWS = {"inside": 0.2, "beyond": 1.3}
START_YAW, PHASE0 = 0.1, 0.25


def setup():
    demos = level_tray_transport(n_steps=250, duration=2.5, random_state=0)
    X, lengths = demos.stack(POSE_FIELDS)
    M = Product(Euclidean(4), UnitQuaternion(), Euclidean(12))
    tp = TPGMM(n_components=12, reg=1e-5, manifold=M, random_state=0).fit(
        X, *demos.stack_frames(POSE_FIELDS), lengths
    )
    r_u, r_v, _ = pose_input_weights(
        0.01,
        [d.t for d in demos],
        [d.dx for d in demos],
        [d.omega for d in demos],
        [d.f for d in demos],
        [d.torque for d in demos],
    )
    mi = PoseMinimalIntervention(
        r=0.01, r_u=r_u, r_v=r_v, reg=pose_floors(MI_FLOORS), couple_force=False
    )
    return tp, mi


def as_arrays(poses):
    """positions (P, 3) and unit quaternions (P, 4) of a tick's Pose objects (yaw about z)."""
    pos = np.stack([p.position for p in poses])
    yaw = np.array([p.yaw for p in poses])
    quats = np.zeros((len(poses), 4))
    quats[:, 0], quats[:, 3] = np.cos(yaw / 2), np.sin(yaw / 2)
    return pos, quats


def expanded(pos, quats):
    fr = [
        Frame.from_pose(p, quat_to_matrix(q)).expand(POSE_FIELDS)
        for p, q in zip(pos, quats, strict=True)
    ]
    return np.stack([f.A for f in fr]), np.stack([f.b for f in fr])


def state(tp, pos, quats):
    """A measured state off the reference at the first tick: 1 cm, 0.1 rad, velocities and
    wrenches off."""
    zeta = pose_frame_reference(tp, *expanded(pos, quats), PHASE0)[0].copy()
    zeta[:3] += [0.01, -0.005, 0.008]
    half = 0.05  # 0.1 rad about x, composed on the left
    q = zeta[3:7]
    zeta[3:7] = [
        np.cos(half) * q[0] - np.sin(half) * q[1],
        np.cos(half) * q[1] + np.sin(half) * q[0],
        np.cos(half) * q[2] - np.sin(half) * q[3],
        np.cos(half) * q[3] + np.sin(half) * q[2],
    ]
    zeta[7:] += np.repeat([0.05, 0.1, 1.0, 0.1], 3)
    return zeta


def accuracy(mi, rtol, zeta, u, own, ref):
    """(largest |Δu_b|/budget_b, |Δu|/|u|) of a tick against the reference path."""
    laws, idx, part = law_blocks(mi)
    stars, extra = [], []
    for law_b, i in zip(laws, idx, strict=True):
        Q_ref, S_ref = law_b._solve(ref[1][np.ix_(i, i)][None])
        Q_own, _ = law_b._solve(own[1][np.ix_(i, i)][None])
        star = exact_riccati(law_b, Q_ref[0])
        stars.append(star)
        extra.append(
            np.linalg.norm(S_ref[0] - star) + np.linalg.norm(exact_riccati(law_b, Q_own[0]) - star)
        )
    sens = pose_law_sensitivity(mi, zeta, ref[0], ref[2], np.stack(stars))
    dref, drate = pose_error(own[0], ref[0]), own[2] - ref[2]
    u_ref = mi.command(zeta, *ref)
    worst = 0.0
    for b, (i, p) in enumerate(zip(idx, part, strict=True)):
        s_S, s_ref, s_rate = sens[b]
        budget = (
            s_S * (rtol * np.linalg.norm(stars[b]) + extra[b])
            + s_ref * np.linalg.norm(dref[i])
            + s_rate * np.linalg.norm(drate[i])
        )
        worst = max(worst, np.linalg.norm(u[p] - u_ref[p]) / budget)
    return worst, np.linalg.norm(u - u_ref) / np.linalg.norm(u_ref)


def passes(tp, mi, position, arrays, measured, phase, zeta):
    """PASSES passes of the N_TICKS ticks of the full-pose tick and of the position-only tick
    on the same measured poses, each pass with fresh objects and each tick as a loop runs it
    (one after the other, which of the two goes first alternating from pass to pass), so that
    a burst of other jobs moves one pass. Returns the first pass's online object, its commands
    and the ticks kept for the accuracy checks, and the wall times (PASSES, N_TICKS) of both
    ticks [s]."""
    p_tp, p_mi, p_zeta = position
    t_pose, t_pos = np.empty((PASSES, N_TICKS)), np.empty((PASSES, N_TICKS))
    first = None
    for k in range(PASSES):
        online, p_online = PoseOnlineReference(tp, mi), OnlineReference(p_tp, p_mi)
        u_on = np.empty((N_TICKS, 6))
        kept = {}

        def position_tick(i, p_online=p_online):
            p_online.command(p_zeta, *frames_for(*measured[i]), phase[i])

        for which in (0, 1) if k % 2 == 0 else (1, 0):
            if which == 1:
                t_pos[k] = ticks(position_tick, N_TICKS)
                continue
            for i in range(N_TICKS):
                pos, quats = arrays[i]
                begin = time.perf_counter()
                u_on[i] = online.command(zeta, pos, quats, phase[i])
                t_pose[k, i] = time.perf_counter() - begin
                if i % EVERY == 0:
                    kept[i] = (online.last_reference, online._cov.copy(), online._dzeta.copy())
        if first is None:
            first = (online, u_on, kept)
        elif not np.array_equal(u_on, first[1]):
            raise AssertionError("a pass of the same ticks gave other commands")
    return (*first, t_pose, t_pos)


def run(tp, mi, position, which, noise):
    """One case: the timed passes, the reference path on every EVERY-th tick, the accuracy
    of those ticks; prints them and returns the full-pose tick's median [s]."""
    start = Pose(TRAY_START.copy(), START_YAW)
    goal = Pose(TRAY_GOAL.copy(), GOAL_YAWS[which])
    measured = measured_poses(start, goal, N_TICKS, noise)
    arrays = [as_arrays(p) for p in measured]
    phase = PHASE0 + np.arange(N_TICKS) * 1e-3
    zeta = state(tp, *arrays[0])
    online, u_on, kept, t_pose, t_pos = passes(tp, mi, position, arrays, measured, phase, zeta)
    checked = sorted(kept)

    def ref_tick(j):
        i = checked[j]
        mi.command(zeta, *pose_frame_reference(tp, *expanded(*arrays[i]), phase[i]))

    t_ref = ticks(ref_tick, len(checked))
    worst = u_rel = z_rel = 0.0
    for i in checked:
        ref = pose_frame_reference(tp, *expanded(*arrays[i]), phase[i])
        z_rel = max(z_rel, np.linalg.norm(kept[i][0] - ref[0]) / np.linalg.norm(ref[0]))
        w, r = accuracy(mi, online.rtol, zeta, u_on[i], kept[i], ref)
        worst, u_rel = max(worst, w), max(u_rel, r)
    st = online.stats
    label = "no noise" if noise[0] == 0 else f"{noise[0] * 1e3:g} mm / {np.rad2deg(noise[1]):g}°"
    print(f"-- goal yaw {GOAL_YAWS[which]:g} rad ({which} the demonstrated range), noise {label}")
    line("reference: Frame.expand + pose_frame_reference + command", t_ref, None)
    line("whole pose tick: PoseOnlineReference.command", t_pose.ravel(), t_ref, spread(t_pose))
    line("position-only tick: frames_for + OnlineReference.command", t_pos.ravel(), t_ref)
    ratios = np.median(t_pose, axis=1) / np.median(t_pos, axis=1)
    print(
        f"{'':60s}pose tick / position-only tick: {np.median(ratios):.2f} (passes "
        f"{ratios.min():.2f}–{ratios.max():.2f})"
    )
    n = st["ticks"]
    print(
        f"{'':60s}per tick {st['product_iterations'] / n:.1f} product iterations (K = "
        f"{tp.n_components}), {st['full_passes']} full passes, "
        f"{st['newton_estimates']} Newton gain estimates, "
        f"{st['product_unconverged']} ticks unconverged; "
        f"{st['iterations'] / n:.2f} Riccati iterations and {st['refreshes'] / n:.3f} LU "
        f"refactorisations (two 9-state blocks), {st['solves']} cold"
    )
    print(
        f"{'':60s}|Δζ̄|/|ζ̄| ≤ {z_rel:.1e}; |Δu|/|u| ≤ {u_rel:.1e}; |Δu|/budget ≤ {worst:.2g}; "
        f"{len(checked)} ticks"
    )
    return np.median(t_pose, axis=1).min()


def main() -> None:
    tp, mi = setup()
    _, _, p_tp, p_mi, poses, p_zeta = position_setup()
    pos, quats = as_arrays((Pose(TRAY_START, START_YAW), Pose(TRAY_GOAL, 0.2)))
    PoseOnlineReference(tp, mi).command(state(tp, pos, quats), pos, quats, PHASE0)  # compile
    OnlineReference(p_tp, p_mi).command(p_zeta, *frames_for(*poses), 2.0)
    print(
        f"full-pose TP-GMM K = {tp.n_components}, P = {tp.n_frames_}, D = {tp.n_features_in_} "
        f"(tangent 19); {N_TICKS} ticks at 1 kHz (reference: every {EVERY}th); {load()}"
    )
    worst = max(
        run(tp, mi, (p_tp, p_mi, p_zeta), which, noise) for which in GOAL_YAWS for noise in NOISE
    )
    print(f"at the end: {load()}")
    print(f"goal: ≤ 100 µs median for the whole full-pose tick (poses in, u out): {verdict(worst)}")


if __name__ == "__main__":
    main()
