"""kinretarget: human demonstrations to humanoid-robot motion.

The foundation: robots from Pinocchio models (:func:`load_robot`, :meth:`Robot.from_urdf`), each arm
described once (:class:`Arm`), and the analytic elbow-circle IK of seed 003 (:meth:`Arm.solve`).
"""

from kinretarget.arms import Arm
from kinretarget.errors import KinRetargetError
from kinretarget.ik.solution import ArmSolution, Status
from kinretarget.proposal import ArmProposal, propose_arms
from kinretarget.robots import Robot, list_robots, load_robot
from kinretarget.specs import ArmSpec, RobotSpec

__all__ = [
    "Arm",
    "ArmProposal",
    "ArmSolution",
    "ArmSpec",
    "KinRetargetError",
    "Robot",
    "RobotSpec",
    "Status",
    "list_robots",
    "load_robot",
    "propose_arms",
]
__version__ = "0.1.0"
