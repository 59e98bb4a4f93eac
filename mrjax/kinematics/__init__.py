"""mrjax.kinematics — serial arms from MJCF, FK, Jacobians, relative Jacobian, IK (Ch. 7).

Public API::

    arm = load_arm("kuka_lwr4p")                 # also "jaco", "planar3", or an MJCF path
    T = forward_kinematics(arm, q)               # (..., 4, 4) EE in the arm's base frame
    J = geometric_jacobian(arm, q)               # (..., 6, n) rows [linear; angular]
    T, J = fk_and_jacobian(arm, q)               # both in one pass
    Ja = analytic_jacobian(arm, q, rep="rpy")    # minimal orientation ("rpy", "zyz", "rotvec")
"""

from mrjax.kinematics._arm import ARM_NAMES, Arm, arm_from_mjmodel, load_arm, with_base, with_limits
from mrjax.kinematics._fk import (
    analytic_jacobian,
    fk_and_jacobian,
    forward_kinematics,
    geometric_jacobian,
    pose_vector,
)

__all__ = [
    "ARM_NAMES",
    "Arm",
    "analytic_jacobian",
    "arm_from_mjmodel",
    "fk_and_jacobian",
    "forward_kinematics",
    "geometric_jacobian",
    "load_arm",
    "pose_vector",
    "with_base",
    "with_limits",
]
