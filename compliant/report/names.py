"""The names and units a report gives a metric, read from its key (:func:`metric_label`): the
unit suffixes, the keys that need a name of their own, and how the keys' words read."""

from __future__ import annotations

from collections.abc import Sequence

#: Key suffix → unit of a metric (``carry_peak_force_N`` is in N); the longest match wins.
UNIT_SUFFIXES = {
    "_N_per_m": "N/m",
    "_N_s_per_m": "N·s/m",
    "_Nm_per_rad": "N·m/rad",
    "_Nm": "N·m",
    "_Nps": "N/s",
    "_Ns": "N·s",
    "_N": "N",
    "_m_per_s": "m/s",
    "_mm_s": "mm/s",
    "_mps2": "m/s²",
    "_mps": "m/s",
    "_mm": "mm",
    "_m": "m",
    "_us_per_step": "µs per step",
    "_us": "µs",
    "_ms": "ms",
    "_per_s2": "1/s²",
    "_per_s": "1/s",
    "_s": "s",
    "_rad": "rad",
    "_deg": "°",
    "_kg_m2": "kg·m²",
    "_kg": "kg",
    "_Hz": "Hz",
    "_J_per_kg": "J/kg",
    "_J": "J",
    "_W": "W",
}


#: Units the reports show in another: lengths in mm, as the claims give them.
SHOWN_IN = {"m": ("mm", 1e3)}


#: Metrics whose key's words and suffix do not say what they are: key → (name, unit). A unit
#: "1" is a ratio or another dimensionless number, "count" a number of things.
METRIC_NAMES = {
    "us_per_step": ("wall-clock time per control step", "µs"),
    "plan_us_per_step": ("planning time per step", "µs"),
    "control_us_per_step": ("wall-clock time per control step", "µs"),
    "control_us_per_step_mean": ("mean wall-clock time per control step", "µs"),
    "realtime_factor": ("real-time factor (simulated time / wall-clock time)", "1"),
    "care_residual_max": ("largest relative residual of the Riccati equation", "1"),
    "gain_variability_correlation": ("Spearman ρ of σ_x and diag K^P", "1"),
    "kf_max_eigenvalue": ("largest eigenvalue of K^F", "1/kg"),
    "r_u": ("input weight Rᵘ", "s⁴/m²"),
    "r_v": ("input weight Rᵛ", "s²/N²"),
    "em_iterations": ("EM iterations", "count"),
    "n_iter": ("iterations", "count"),
    "extrapolation_index": ("index of the extrapolated reproduction", "index"),
    "failed_reproductions": ("failed reproductions", "indices"),
    "dominated_by": ("sweep points better on both axes", "indices"),
    "distance": ("distance to the sweep's curve (normalised)", "1"),
    "sweep_distances": ("each sweep point's distance (normalised)", "1"),
    "holds": ("holds", "yes/no"),
    "max_eig_sym_A": ("largest eigenvalue of A_k + A_kᵀ", "1/s"),
    "component_sigma_max": ("each component's largest position standard deviation", "m"),
    "covariance_eigenvalues_start": ("position covariance's eigenvalues at the start", "m²"),
    "covariance_eigenvalues_end": ("position covariance's eigenvalues at the end", "m²"),
    "k0": ("slope parameters k0 of Fig. 3", "N/m per unit σ"),
    "stiffness_time_correlation": ("Spearman ρ of time and the smallest stiffness", "1"),
    "stiffness_saturation": ("fraction of the schedule clipped at its bounds", "1"),
    "skew_fraction_max": ("largest skew-symmetric fraction of K^P", "1"),
    "w1": ("reward weight w1 (position terms)", "reward units"),
    "w2": ("reward weight w2 (stiffness penalty)", "reward units per N/m"),
    "floor_per_sample": ("reward floor per sample", "reward units"),
    "return": ("return of Eq. 29", "reward units"),
    "best_return": ("best return of Eq. 29", "reward units"),
    "returns": ("returns of Eq. 29", "reward units"),
    "stiffness_map": ("stiffness map", "text"),
    "n_basis": ("basis functions", "count"),
    "rollouts_diverged": ("rollouts that failed", "count"),
    "tank": ("tank", "yes/no"),
}


#: Sections whose metrics without a unit of their own are in the section's: the transport's
#: ``forces`` are peak magnitudes [N] by body and phase.
SECTION_UNITS = {"forces": ("peak force", "N")}


#: How the tokens of the keys (between underscores) read in a report.
WORDS = {
    "rms": "RMS",
    "mi": "MI",
    "ee": "end-effector",
    "eig": "eigenvalue",
    "sym": "symmetric",
    "sti": "stiffness",
    "ref": "reference",
    "sigma": "σ",
    "kronander": "Kronander–Billard",
    "billard": "",
    "seds": "SEDS",
    "dmp": "DMP",
    "dtwd": "DTW distance",
    "rmse": "RMSE",
    "demos": "demonstrations",
    "timefree": "time-free",
    "n": "number of",
}


#: Keys that read otherwise as a whole: the transport's bodies and phases, and the variants.
WHOLE_WORDS = {
    "robot": "robot's hand",
    "partner": "partner's hand",
    "grasp": "grasp phase",
    "carry": "carry phase",
    "place": "place phase",
    "worst": "worst run",
    "with_tank": "with the tank",
    "without_tank": "without the tank",
    "v_max": "energy-transfer speed limit v_max",
    "task_space_placement_error": "task-space placement error",
    "d_s": "safety distance d_s",
    "k_min": "stiffness bound k_min",
    "k_max": "stiffness bound k_max",
    "gamma_sti": "γ of the stiffness schedule",
}


#: Keys counting things (the end of the key).
_COUNT_ENDS = ("_steps", "_ticks", "_commands", "_saturations", "_contacts", "rollouts", "_size")


def split_unit(key: str) -> tuple[str, str]:
    """A metric's key → (name without its unit suffix, unit) by :data:`UNIT_SUFFIXES`.

    ``"carry_peak_force_N"`` → ``("carry_peak_force", "N")``; ``"plan_us_per_step"`` →
    ``("plan_time_per_step", "µs")``; a key without a known suffix, or that is only a
    suffix, is kept whole with no unit (``"n_demos"`` → ``("n_demos", "")``).
    """
    for suffix in sorted(UNIT_SUFFIXES, key=len, reverse=True):
        if key.endswith(suffix) and len(key) > len(suffix):
            name, unit = key[: -len(suffix)], UNIT_SUFFIXES[suffix]
            if unit.endswith(" per step"):  # plan_us_per_step: the plan's time per step
                name, unit = f"{name}_time_per_step", unit[: -len(" per step")]
            return name, unit
    return key, ""


def plain_words(key: str) -> str:
    """A key's words as a report shows them: ``"tracking_rms"`` → ``"tracking RMS"``,
    ``"pace_0.7"`` → ``"pace 0.7"``, ``"robot"`` → ``"robot's hand"`` (:data:`WHOLE_WORDS`,
    :data:`WORDS`)."""
    key = str(key)
    if key in WHOLE_WORDS:
        return WHOLE_WORDS[key]
    tokens = key.split("_")
    words = [WORDS.get(w, w) if len(tokens) > 1 or w != "n" else w for w in tokens]
    return " ".join(w for w in words if w)


def _own_name(key: str) -> tuple[str, str] | None:
    """(name, unit) a key carries by itself (:data:`METRIC_NAMES`, a unit suffix,
    :data:`SECTION_UNITS`), or None."""
    if key in METRIC_NAMES:
        return METRIC_NAMES[key]
    if key in SECTION_UNITS:
        return SECTION_UNITS[key]
    name, unit = split_unit(key)
    return (plain_words(name), unit) if unit else None


def _kind_unit(key: str, values) -> str:
    """The unit of a metric without one of its own, from its key and values: ``yes/no``,
    ``text``, ``count`` or ``1`` (dimensionless)."""
    plain = [v.tolist() if hasattr(v, "tolist") else v for v in values if v is not None]

    def flat(v):
        return [x for item in v for x in flat(item)] if isinstance(v, list | tuple) else [v]

    items = [x for v in plain for x in flat(v)]
    if items and all(isinstance(x, bool) for x in items):
        return "yes/no"
    if plain and all(isinstance(v, list | tuple | str) for v in plain) and not items:
        return "text"  # empty lists of reasons
    if items and any(isinstance(x, str) for x in items):
        return "text"
    if key.startswith("n_") or key.endswith(_COUNT_ENDS):
        return "count"
    return "1"


def metric_label(
    path: Sequence[str], values: Sequence = (), section: Sequence[str] = ()
) -> tuple[str, str, float]:
    """A metric's plain name, unit and the factor its values are shown with.

    ``path`` is its keys below the table's ``section`` (``("worst", "placement_error_m")``).
    The deepest key of ``path``, else of ``section``, that says what the metric is
    (:func:`_own_name`: a known key, a unit suffix, a section of a known unit) gives the name
    and unit; the other keys of ``path`` qualify it in parentheses (``"placement error
    (worst run)"``). A metric with no such key is named by its words and gets a unit from
    its values (:func:`_kind_unit`). Lengths are shown in mm (:data:`SHOWN_IN`).

    Returns
    -------
    name : str
        Words, no key syntax: ``"peak force (robot's hand, grasp phase)"``.
    unit : str
        Never empty.
    scale : float
        Multiply the stored values by it to show them in ``unit``.
    """
    path = [str(p) for p in path]
    found = None
    for i in range(len(path) - 1, -1, -1):
        own = _own_name(path[i])
        if own is not None:
            found = (i, *own)
            break
    for key in reversed([str(k) for k in section] if found is None else []):
        own = _own_name(key)
        if own is not None:  # the section says what its entries are: they qualify it
            found = (-1, *own)
            break
    if found is None:
        i, name, unit = len(path) - 1, plain_words(path[-1]), _kind_unit(path[-1], values)
    else:
        i, name, unit = found
    qualifiers: list[str] = []
    for n, key in enumerate(path):
        if n == i:
            continue
        words = plain_words(key)
        if words and not any(words in q for q in qualifiers) and words not in name:
            qualifiers.append(words)
    if qualifiers:
        name = f"{name} ({', '.join(qualifiers)})"
    unit, scale = SHOWN_IN.get(unit, (unit, 1.0))
    return name, unit, scale
