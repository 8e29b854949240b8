"""A model file's ``info``: the checked reads of its entries.

The info a model file carries is user-controlled JSON (written by ``compliant fit``, see
:func:`compliant.skills.demo_info`): every entry read here is checked, and a present but
malformed one raises a ``ValueError`` naming the entry rather than failing later.
"""

from __future__ import annotations

import numpy as np

from compliant.checks import as_float_array

#: Demonstration paths kept in a model file's info for figures: at most this many
#: demonstrations, each resampled to at most this many points (JSON stays a few tens of kB).
INFO_MAX_DEMOS = 20
INFO_MAX_POINTS = 50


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
