"""Gain synthesis (docs/architecture.md, gains layer): stiffness, damping and feedback gains
from the variability the models learned."""

from compliant.gains.minimal_intervention import MinimalIntervention
from compliant.gains.online import OnlineReference
from compliant.gains.pose_intervention import PoseMinimalIntervention
from compliant.gains.pose_online import PoseOnlineReference
from compliant.gains.stiffness import RotationalStiffnessMap, StiffnessMap, pose_stiffness

__all__ = [
    "MinimalIntervention",
    "OnlineReference",
    "PoseMinimalIntervention",
    "PoseOnlineReference",
    "RotationalStiffnessMap",
    "StiffnessMap",
    "pose_stiffness",
]
