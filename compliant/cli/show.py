"""``compliant show``: a saved model or demonstration file summarised in a few lines (the
``describe_*`` functions, one per kind of file)."""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING

import numpy as np

from compliant.cli.arguments import loaded
from compliant.data import DemoSet

if TYPE_CHECKING:
    from compliant.models import DMP, GMM, LPVDS, SEDS, TPGMM, TPHSMM, QuaternionDMP


def add_parser(sub) -> None:
    show = sub.add_parser("show", help="summarise a saved model or demonstration file")
    show.add_argument(
        "path", metavar="FILE", help="a .npz written by compliant, or a demonstration .csv"
    )
    show.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from compliant.models import DMP, GMM, LPVDS, SEDS, TPGMM, TPHSMM, QuaternionDMP
    from compliant.skills import load_demos, load_model

    # A CSV is demonstrations (the columns of compliant.data.tables); a .npz says its kind.
    csv = args.path.lower().endswith(".csv")
    model = loaded("FILE", load_demos if csv else load_model, args.path)
    describe = {
        SEDS: describe_seds,
        LPVDS: describe_lpvds,
        DMP: describe_dmp,
        QuaternionDMP: describe_quaternion_dmp,
        TPGMM: describe_tpgmm,
        TPHSMM: describe_tphsmm,
        GMM: describe_gmm,
        DemoSet: describe_demos,
    }
    print(describe[type(model)](model))
    return 0


def _info_lines(model) -> list[str]:
    """Layout and provenance from a model's info (user-controlled JSON: shown as text)."""
    info = getattr(model, "info", None) or {}
    lines = _layout_line(info.get("dims", info.get("fields")))
    if info.get("source"):
        lines.append(
            f"fitted on: {info['source']} ({info.get('n_demos', '?')} demonstrations, "
            f"{info.get('n_samples', '?')} samples)"
        )
    return lines


def _layout_line(layout) -> list[str]:
    """The data layout a file's info records (user-controlled JSON: shown as text), if any."""
    if isinstance(layout, list) and layout:
        return [f"layout: {' '.join(str(v) for v in layout)}"]
    return []


def _header(model, extra: str) -> list[str]:
    lines = [
        f"{type(model).__name__}: K={len(model.priors_)} components, "
        f"D={model.n_features_in_} dimensions{extra}"
    ]
    lines += _manifold_lines(model)
    return lines + _info_lines(model) + _selection_info(getattr(model, "info", None) or {})


def _manifold_lines(model) -> list[str]:
    """The manifold of a mixture fitted on R^d × S³ (none for a Euclidean one)."""
    from compliant.cli import show_orientation

    if not show_orientation.has_orientation(model):
        return []
    return [show_orientation.manifold_line(model)]


def _selection_info(info: dict) -> list[str]:
    """How K was chosen, from a model file's info (user-controlled JSON: checked)."""
    selection = info.get("components_selection")
    if not (isinstance(selection, dict) and isinstance(selection.get("rule"), str)):
        return []
    ks = selection.get("K")
    tried = ""
    if isinstance(ks, list) and ks and all(type(v) is int for v in ks):
        tried = f" over K = {min(ks)}..{max(ks)}"
    return [f"K chosen by: {selection['rule']}{tried}"]


def _array(values, precision: int = 3) -> str:
    return np.array2string(
        np.asarray(values), precision=precision, suppress_small=True, max_line_width=10**6
    )


def describe_seds(ds: SEDS) -> str:
    """Summary of a SEDS model: stability, target, components."""
    d = ds.n_features_in_
    info = getattr(ds, "info", None) or {}
    margin = float(np.linalg.eigvalsh(ds.A_ + np.swapaxes(ds.A_, 1, 2)).max())
    lines = [
        f"SEDS: K={len(ds.priors_)} components, d={d} dimensions, objective {ds.objective}",
        *_info_lines(ds),
    ]
    if info.get("velocities"):
        lines.append(f"velocities: from the {info['velocities']}")
    lines.append(
        f"target x* {_array(ds.target_, 4)}; globally asymptotically stable: "
        f"max eig(A_k + A_kᵀ) = {margin:.3g} 1/s (eps {ds.eps:g}, reg {ds.reg:g})"
    )
    for k in range(len(ds.priors_)):
        sd = np.sqrt(np.linalg.eigvalsh(ds.position_covariances_[k]))
        rates = np.linalg.eigvals(ds.A_[k]).real
        lines.append(
            f"  k={k}  prior {ds.priors_[k]:.3f}  position std [{sd.min():.3g}, {sd.max():.3g}]"
            f"  mean x {_array(ds.means_[k, :d])}  Re eig(A_k) [{rates.min():.3g}, "
            f"{rates.max():.3g}] 1/s"
        )
    return "\n".join(lines)


def describe_lpvds(ds: LPVDS) -> str:
    """Summary of an LPV-DS model: its Lyapunov matrix, the stability check, components."""
    d = ds.n_features_in_
    info = getattr(ds, "info", None) or {}
    lines = [f"LPVDS: K={len(ds.priors_)} components, d={d} dimensions", *_info_lines(ds)]
    if info.get("velocities"):
        lines.append(f"velocities: from the {info['velocities']}")
    lines.append(
        f"target x* {_array(ds.target_, 4)}; globally asymptotically stable with respect to "
        f"V = (x − x*)ᵀP(x − x*): max eig(A_kᵀP + P A_k) = "
        f"{ds.lyapunov_eigenvalues_.max():.3g} 1/s, rate {ds.stability_rate_:.3g} 1/s "
        f"(eps {ds.eps:g}, reg {ds.reg:g})"
    )
    lines.append(f"P (trace {d}) eigenvalues {_array(np.linalg.eigvalsh(ds.P_))}")
    for k in range(len(ds.priors_)):
        sd = np.sqrt(np.linalg.eigvalsh(ds.covariances_[k]))
        rates = np.linalg.eigvals(ds.A_[k]).real
        lines.append(
            f"  k={k}  prior {ds.priors_[k]:.3f}  position std [{sd.min():.3g}, {sd.max():.3g}]"
            f"  mean x {_array(ds.means_[k])}  Re eig(A_k) [{rates.min():.3g}, "
            f"{rates.max():.3g}] 1/s"
        )
    return "\n".join(lines)


def describe_quaternion_dmp(dmp: QuaternionDMP) -> str:
    """Summary of an orientation DMP: formulation, size, duration, start, goal, its turn and,
    from ``fit dmp --fields quat``, the demonstration it imitates."""
    turn = float(np.degrees(np.linalg.norm(dmp.e0_)))
    info = getattr(dmp, "info", None) or {}
    lines = [
        f"QuaternionDMP ({dmp.formulation}): {dmp.n_basis} basis functions per axis, "
        f"duration {dmp.duration_:.4g} s (alpha {dmp.alpha_:g}, beta {dmp.beta_:g}, "
        f"scaling {dmp.scaling})",
        f"start q0 {_array(dmp.q0_, 4)}, goal {_array(dmp.goal_, 4)} [w, x, y, z]: "
        f"a turn of {turn:.1f} deg",
        *_layout_line(info.get("dims")),
    ]
    if info.get("source"):
        lines.append(
            f"fitted on: {info['source']} (demonstration {info.get('demo', '?')} of "
            f"{info.get('n_demos', '?')}, {info.get('n_samples', '?')} samples)"
        )
    rmse = info.get("rmse_deg")
    if type(rmse) in (int, float):
        lines.append(f"reproduction RMS angle: {rmse:.3g} deg")
    return "\n".join(lines)


def describe_dmp(dmp: DMP) -> str:
    """Summary of a DMP: size, duration, start and goal, the demonstration it imitates."""
    info = getattr(dmp, "info", None) or {}
    lines = [
        f"DMP: {dmp.n_dims} dimensions, {dmp.n_basis} basis functions, duration "
        f"{dmp.duration_:.4g} s (alpha {dmp.alpha_:g}, beta {dmp.beta_:g}, scaling "
        f"{dmp.scaling})",
        f"start y0 {_array(dmp.y0_, 4)}, goal {_array(dmp.goal_, 4)}",
        *_layout_line(info.get("dims")),
    ]
    if info.get("source"):
        lines.append(
            f"fitted on: {info['source']} (demonstration {info.get('demo', '?')} of "
            f"{info.get('n_demos', '?')}, {info.get('n_samples', '?')} samples)"
        )
    rmse = info.get("rmse_m")
    if isinstance(rmse, list) and all(type(v) in (int, float) for v in rmse):
        lines.append(f"reproduction RMSE per dimension: {_array(rmse, 4)} m")
    w = dmp.weights_
    lines.append(f"weights: ({w.shape[0]}, {w.shape[1]}), range [{w.min():.4g}, {w.max():.4g}]")
    return "\n".join(lines)


def _component_rows(priors, means, covs, model=None, label: str = "prior") -> list[str]:
    from compliant.cli import show_orientation

    if show_orientation.has_orientation(model):
        return show_orientation.component_rows(model, priors, means, covs, label)
    rows = []
    for k, (p, m, c) in enumerate(zip(priors, means, covs, strict=True)):
        sd = np.sqrt(np.linalg.eigvalsh(c))
        mean = np.array2string(m, precision=3, suppress_small=True, max_line_width=10**6)
        rows.append(f"  k={k}  prior {p:.3f}  std [{sd.min():.3g}, {sd.max():.3g}]  mean {mean}")
    return rows


def describe_gmm(gmm: GMM) -> str:
    lines = _header(gmm, "")
    lines += _component_rows(gmm.priors_, gmm.means_, gmm.covariances_, gmm)
    return "\n".join(lines)


def describe_tpgmm(tp: TPGMM) -> str:
    lines = _header(tp, f", P={tp.n_frames_} frames")
    frames = (getattr(tp, "info", None) or {}).get("first_demo_frames")
    if isinstance(frames, list) and frames:
        lines.append(
            f"first demonstration's frames recorded ({len(frames)}): the default object poses "
            "of compliant simulate"
        )
    for j in range(tp.n_frames_):
        lines.append(f"frame {j}:{_local_note(tp)}")
        lines += _component_rows(tp.priors_, tp.means_[j], tp.covariances_[j], tp)
    return "\n".join(lines)


def _local_note(model) -> str:
    """What a frame's means are on a manifold: orientations relative to the frame's."""
    from compliant.cli import show_orientation

    if not show_orientation.has_orientation(model):
        return ""
    return " (means in its coordinates: orientations relative to the frame's rotation)"


def describe_tphsmm(hsmm: TPHSMM) -> str:
    """Summary of a TP-HSMM: sizes, durations, each state's likeliest successor, end
    probabilities."""
    info = getattr(hsmm, "info", None) or {}
    k, dt, d_max = len(hsmm.priors_), hsmm.dt, hsmm.max_duration_
    lines = [
        f"TPHSMM: K={k} states, P={hsmm.n_frames_} frames, D={hsmm.n_features_in_} dimensions, "
        f"dt={dt:.6g} s, D_max={d_max} samples ({d_max * dt:.4g} s), emission weight "
        f"{hsmm.emission_weight:g}",
        *_manifold_lines(hsmm),
        *_info_lines(hsmm),
    ]
    if isinstance(info.get("dt_source"), str):
        lines.append(f"dt from: {info['dt_source']}")
    lines += _selection_info(info)
    frames = info.get("first_demo_frames")
    if isinstance(frames, list) and frames:
        lines.append(f"first demonstration's frames recorded ({len(frames)})")
    lines.append("per state: initial probability, duration mean ± std, likeliest successor, end")
    for s in range(k):
        lines.append(
            f"  k={s}  π {hsmm.priors_[s]:.3f}  duration {hsmm.duration_means_[s]:.3g} ± "
            f"{hsmm.duration_stds_[s]:.3g} s  → {_successor(hsmm.transition_[s], s)}  "
            f"end {hsmm.end_[s]:.3f}"
        )
    if _manifold_lines(hsmm):  # the states' poses: what a Euclidean summary leaves out
        for j in range(hsmm.n_frames_):
            lines.append(f"states in frame {j}:{_local_note(hsmm)}")
            lines += _component_rows(
                hsmm.weights_, hsmm.means_[j], hsmm.covariances_[j], hsmm, "weight"
            )
    return "\n".join(lines)


def _successor(row: np.ndarray, state: int) -> str:
    """The likeliest next state and its probability; a uniform row (no transition out of the
    state was seen, only the prior count) says so instead of naming an arbitrary state."""
    others = np.delete(row, state)
    if others.max() - others.min() <= 1e-9 * max(others.max(), 1e-300):
        return f"any ({others.max():.3f} each: no transition seen)"
    nxt = int(np.argmax(row))
    return f"{nxt} ({row[nxt]:.3f})"


def describe_demos(demos: DemoSet) -> str:
    lengths = demos.lengths
    force = f", force {demos.n_force_dims}-D" if demos.has_force else ", no force"
    torque = ", torque 3-D" if demos.has_torque else ""
    orientation = ", orientation (quat, omega)" if demos.has_quat else ", no orientation"
    lines = [
        f"DemoSet: {len(demos)} demonstrations, {demos.n_samples} samples "
        f"(lengths {lengths.min()}–{lengths.max()}), position {demos.n_dims}-D{force}{torque}"
        f"{orientation}, {demos.n_frames} frames"
    ]
    if demos.has_quat:
        lines += _orientation_lines(demos)
    for name, unit in (("f", "N"), ("torque", "N m")):
        if name in demos.optional_fields:
            values = demos.stack((name,))[0]
            size = np.linalg.norm(values, axis=1)
            lines.append(
                f"  {'force' if name == 'f' else name} [{unit}]: mean {_array(values.mean(0), 4)}"
                f", magnitude {size.min():.4g}–{size.max():.4g}"
            )
    return "\n".join(lines)


def _orientation_lines(demos: DemoSet) -> list[str]:
    """The quaternions' sign repair and how far each demonstration turns."""
    from compliant.manifolds import UnitQuaternion

    flips = [d.quat_sign_flips for d in demos]
    changed = [d.quat_sign_changes for d in demos]
    # The rotation range: the largest angle of any sample from the demonstration's first.
    turns = [
        float(np.degrees(np.linalg.norm(UnitQuaternion().log(d.quat[0], d.quat), axis=1).max()))
        for d in demos
    ]
    omega = np.linalg.norm(demos.stack(("omega",))[0], axis=1)
    return [
        f"  orientation [w, x, y, z]: on input the stream jumped to the other sign {sum(flips)} "
        f"time(s) (per demonstration {_counts(flips)}); {sum(changed)} of {demos.n_samples} "
        "samples' signs changed to keep q_t·q_(t−1) ≥ 0 (q and −q are one rotation: no "
        "rotation changed)",
        f"  rotation range: largest angle from the first sample {max(turns):.1f}° (per "
        f"demonstration {min(turns):.1f}°–{max(turns):.1f}°); angular speed up to "
        f"{omega.max():.3g} rad/s",
    ]


def _counts(values: list[int]) -> str:
    return ", ".join(map(str, values)) if len(values) <= 8 else f"{min(values)}–{max(values)}"
