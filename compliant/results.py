"""What a run reports: its claims (findings that could fail), its checks (properties true by
construction) and its metrics — the containers the experiments fill and the front layer writes.

A utility beside the numerics (any layer may import it), so that the command line, the user's
skills and the report writer need not import the experiments package for them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any


@dataclass(frozen=True)
class Claim:
    """One claim of the report checked by an experiment.

    Attributes
    ----------
    text : str
        The claim, e.g. ``"MI target error ≤ 0.02 m in every reproduction"``.
    measured : str
        The measured value, formatted with its unit.
    holds : bool
        Whether the measurement supports the claim.
    """

    text: str
    measured: str
    holds: bool


@dataclass
class ExperimentResult:
    """What an experiment returns.

    Attributes
    ----------
    name : str
        Folder name under the output directory (``"transport"``, ``"stiffness"``, ...).
    metrics : dict
        Nested, JSON-serialisable; a dotted name such as ``mi.target_error_m`` in the issues is
        the path ``metrics["mi"]["target_error_m"]``.
    claims : list of Claim
        Findings: statements that a wrong controller or model would fail (each has a test
        showing that).
    checks : list of Claim
        Properties that hold by construction when the code is right (a Riccati residual, the
        stability of SEDS): reported apart from the findings and not counted among them, but
        a failed check fails the run like a failed claim.
    data : dict
        Arrays and objects the figures need; not written to ``metrics.json``.
    summary : str
        A few sentences for ``report.md``: what was run and what it shows.
    """

    name: str
    metrics: dict[str, Any]
    claims: list[Claim] = field(default_factory=list)
    checks: list[Claim] = field(default_factory=list)
    data: dict[str, Any] = field(default_factory=dict)
    summary: str = ""

    @property
    def all_claims_hold(self) -> bool:
        """Every claim and every check holds."""
        return all(c.holds for c in self.claims) and all(c.holds for c in self.checks)


def void_claims(claims: list[Claim], reasons: list[str], what: str = "the run") -> list[Claim]:
    """The claims of a failed run: none holds, and each says why (``reasons``, from
    :mod:`compliant.sim.failure`). Unchanged when ``reasons`` is empty.

    A run that blew up, hit its joint limits or saturated its motors measured nothing the
    report claims, whatever its final numbers say (MuJoCo resets an unstable state silently,
    so such a run can end near its goal).
    """
    if not reasons:
        return list(claims)
    why = f" — {what} failed: " + "; ".join(reasons)
    return [Claim(c.text, c.measured + why, False) for c in claims]


def failure_sentence(reasons: list[str]) -> str:
    """A summary's account of a failed run (empty for a run that did not fail)."""
    if not reasons:
        return ""
    why = "; ".join(reasons)
    return f" THE RUN FAILED (diverged: true), and the claims of a failed run do not hold: {why}."
