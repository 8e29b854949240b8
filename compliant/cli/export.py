"""``compliant export``: a fitted skill written as the JSON document a user's own 1 kHz
controller runs (:mod:`compliant.export`, ``docs/skill_schema.md``)."""

from __future__ import annotations

import argparse

from compliant.cli.arguments import (
    add_model_argument,
    add_output_file,
    add_pose_options,
    add_stiffness_option,
    check_output_file,
    check_suffix,
    loaded,
    object_poses,
    renamed,
    stiffness_map,
    vector,
)


def add_parser(sub) -> None:
    exp = sub.add_parser("export", help="write a skill as JSON for your own 1 kHz controller")
    add_model_argument(
        exp,
        "a SEDS, LPVDS, TPGMM (transport or full pose), full-pose GMM, DMP or QuaternionDMP "
        ".npz written by compliant",
    )
    add_output_file(exp, "skill document to write (.json)")
    exp.add_argument(
        "--start",
        help="seds, lpvds: start x,y,z [m] of the reference the σ range is calibrated along "
        "(default: first demonstration's, as simulate)",
    )
    add_stiffness_option(exp)
    exp.add_argument(
        "--orientation",
        help="seds, lpvds: GMM.npz fitted with --fields x,quat (as simulate --orientation): the "
        "document gains an orientation block, the tool's q̄(x), Σ_q(x) and K_R(x) by GMR",
    )
    add_pose_options(exp)
    exp.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Write a model's 1 kHz skill as a ``compliant.skill`` JSON document
    (:mod:`compliant.export`, ``docs/skill_schema.md``)."""
    from compliant.export import export_skill, write_skill
    from compliant.skills import load_model

    check_suffix(args.out, (".json",), "a .json file")
    check_output_file(args.out, {"MODEL": args.path}, args.force)
    model = loaded("MODEL", load_model, args.path)
    _check_kind_options(args, model)
    poses = object_poses(args)
    orientation = None
    if args.orientation is not None:
        orientation = loaded("--orientation", load_model, args.orientation)
    try:
        doc = export_skill(
            model,
            start=vector("--start", args.start, 3),
            smap=stiffness_map(args.stiffness),
            poses=poses,
            orientation=orientation,
        )
    except ValueError as exc:
        raise renamed(exc, {"orientation": "--orientation"}) from exc
    size = write_skill(doc, args.out)
    print("\n".join(_summary(doc, poses)))
    shown = f"{size / 1e6:.2f} MB" if size >= 1e6 else f"{size / 1e3:.1f} kB"
    print(f"wrote {args.out} ({shown})")
    return 0


def _check_kind_options(args: argparse.Namespace, model) -> None:
    """Refuse a SEDS option for another model, a transport option for another model."""
    from compliant.models import STABLE_DS, TPGMM

    for options, kind, model_type in (
        (("start", "stiffness", "orientation"), "SEDS or LPV-DS", STABLE_DS),
        (("start_pose", "goal_pose"), "TP-GMM transport", TPGMM),
    ):
        for option in options:
            if getattr(args, option) is not None and not isinstance(model, model_type):
                raise ValueError(
                    f"--{option.replace('_', '-')}: an option of a {kind} skill; "
                    f"{args.path!r} holds a {type(model).__name__}"
                )


def _summary(doc: dict, poses: list) -> list[str]:
    """What was exported: the kind and schema, and the stiffness map or the gain schedule."""
    lines = [f"exported a {doc['kind']} skill (schema {doc['schema']} v{doc['version']})"]
    if doc["kind"] in ("seds", "lpvds"):
        st = doc["stiffness"]
        (lo, hi), along = st["sigma_range"], st["calibrated_along"]
        lines.append(
            f"stiffness map s ∈ [{st['s_min']:g}, {st['s_max']:g}] N/m; σ range "
            f"[{lo:.4g}, {hi:.4g}] m, calibrated as simulate does along the "
            f"{along['steps'] * along['dt']:.2f} s reference from {along['start_from']}"
        )
        if "orientation" in doc:
            rt = doc["orientation"]["rotational_stiffness"]
            lines.append(
                f"orientation: GMM x → q (K = {len(doc['orientation']['priors'])}), K_R from "
                f"s ∈ [{rt['s_min']:g}, {rt['s_max']:g}] N m/rad"
            )
    elif doc["kind"] == "transport":
        given = [
            f"{role} {'given' if p is not None else 'of the first demonstration'}"
            for role, p in zip(("start", "goal"), poses, strict=True)
        ]
        lines.append(
            f"gain schedule: {doc['steps']} ticks of {doc['dt'] * 1e3:g} ms (reference, K^P, "
            f"K^V, K^F, u_ff) and the follower's phase law; object poses: {', '.join(given)}"
        )
    elif doc["kind"] == "pose_gmm":
        st, rt = doc["stiffness"], doc["rotational_stiffness"]
        t0, t1 = doc["time_span"]
        where = " in the frames given" if "frames" in doc else ""
        lines.append(
            f"full-pose GMM t → [x, q] (K = {len(doc['priors'])}){where}, played over "
            f"[{t0:.3g}, {t1:.3g}] s; K from s ∈ [{st['s_min']:g}, {st['s_max']:g}] N/m (σ range "
            f"[{st['sigma_range'][0]:.4g}, {st['sigma_range'][1]:.4g}] m), K_R from s ∈ "
            f"[{rt['s_min']:g}, {rt['s_max']:g}] N m/rad"
        )
    return lines
