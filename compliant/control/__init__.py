"""Control layer: the `RobotModel` protocol and the controllers that talk to it.

Controllers never import a simulator; they take any object implementing
:class:`RobotModel` (the MuJoCo arm of :mod:`compliant.sim`, or a user's real robot).
"""

from compliant.control.cartesian_impedance import CartesianImpedance, CommandGuard
from compliant.control.energy_tank import EnergyTank, TankedImpedance, TankedNullSpace
from compliant.control.nullspace import NullSpaceImpedance
from compliant.control.operational_space import OperationalSpace
from compliant.control.robot import RobotModel, check_robot, orientation_error, rotation_matrix

__all__ = [
    "CartesianImpedance",
    "CommandGuard",
    "EnergyTank",
    "NullSpaceImpedance",
    "OperationalSpace",
    "RobotModel",
    "TankedImpedance",
    "TankedNullSpace",
    "check_robot",
    "orientation_error",
    "rotation_matrix",
]
