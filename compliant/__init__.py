"""compliant: learn force patterns and impedance behaviours from human demonstrations.

The names below are the public API; each lives in its layer's package (docs/architecture.md).
They are imported on first use (PEP 562), so that ``import compliant.cli`` — every
``compliant --help`` — does not load SciPy, Numba, MuJoCo or Matplotlib through them.
"""

import importlib

__version__ = "0.1.0"

#: Public name → the package it lives in.
_HOMES = {
    "CartesianImpedance": "compliant.control",
    "NullSpaceImpedance": "compliant.control",
    "Demonstration": "compliant.data",
    "DemoSet": "compliant.data",
    "Frame": "compliant.data",
    "MinimalIntervention": "compliant.gains",
    "PoseMinimalIntervention": "compliant.gains",
    "RotationalStiffnessMap": "compliant.gains",
    "StiffnessMap": "compliant.gains",
    "pose_stiffness": "compliant.gains",
    "PoWER": "compliant.learn",
    "solve_care": "compliant.linalg",
    "DMP": "compliant.models",
    "GMM": "compliant.models",
    "GMR": "compliant.models",
    "LPVDS": "compliant.models",
    "QuaternionDMP": "compliant.models",
    "SEDS": "compliant.models",
    "TPGMM": "compliant.models",
    "TPHSMM": "compliant.models",
}

__all__ = sorted([*_HOMES, "__version__"])


def __getattr__(name: str):
    home = _HOMES.get(name)
    if home is None:
        raise AttributeError(f"module 'compliant' has no attribute {name!r}")
    value = getattr(importlib.import_module(home), name)
    globals()[name] = value  # looked up once
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_HOMES})
