"""Physical execution of joint trajectories in PyBullet (seed 004 §3.2, §5.4).

Load a robot into its own physics client (:class:`Simulation`, the world; ``sim.body``, the robot in it,
a :class:`RobotBody`; ``sim.state``, its state, a :class:`RobotState`), pick a control mode
(:class:`PositionControl`, or the spring-damper joints of 004 eq. 2.1, :class:`SpringDamperControl`; by
name, :func:`controller_for`), and :func:`execute` a :class:`~kinretarget.trajectory.JointTrajectory`: the
:class:`Execution` report compares the realised motion with the plan (joint and hand errors,
self-collisions, joint-limit violations, falls) and plots them (:func:`plot_execution`)::

    robot = kinretarget.load_robot("hoap")
    with Simulation(robot, base="fixed", self_collision=True) as sim:
        report = execute(sim, trajectory)
    print(report.summary())

A whole-body trajectory (joints and floating base, from
:class:`~kinretarget.body.retarget.WholeBodyRetargeter`) is played by :func:`execute_whole_body` over the
ground at ``z = 0``, its base along the plan or free (:data:`BaseMode`); the :class:`WholeBodyExecution`
reports each foot's penetration and the slip of its stances (:class:`FootReport`, :class:`Stance`), the
joint errors and, for a free base, the fall, judged on :class:`WholeBodyThresholds`::

    report = execute_whole_body(robot, trajectory, base="free")
    print(report.summary())
"""

from kinretarget.sim.body import JointMap, RobotBody
from kinretarget.sim.control import (
    CONTROL_MODES,
    BoundController,
    Controller,
    ControlMode,
    PositionControl,
    SpringDamperControl,
    controller_for,
    stability_index,
)
from kinretarget.sim.events import Culprit, CulpritKind, Phase
from kinretarget.sim.execute import execute
from kinretarget.sim.model import PreparedUrdf, prepare_urdf
from kinretarget.sim.plot import plot_execution
from kinretarget.sim.report import Contact, Execution, Fall, LimitViolation, TrajectoryLike
from kinretarget.sim.state import BaseComPose, JointState, RobotState, SelfContact
from kinretarget.sim.whole_body import (
    BASE_MODES,
    BaseMode,
    FootReport,
    Stance,
    WholeBodyExecution,
    WholeBodyThresholds,
    execute_whole_body,
)
from kinretarget.sim.world import Simulation
from kinretarget.timing import min_jerk

__all__ = [
    "BASE_MODES",
    "CONTROL_MODES",
    "BaseComPose",
    "BaseMode",
    "BoundController",
    "Contact",
    "ControlMode",
    "Controller",
    "Culprit",
    "CulpritKind",
    "Execution",
    "Fall",
    "FootReport",
    "JointMap",
    "JointState",
    "LimitViolation",
    "Phase",
    "PositionControl",
    "PreparedUrdf",
    "RobotBody",
    "RobotState",
    "SelfContact",
    "Simulation",
    "SpringDamperControl",
    "Stance",
    "TrajectoryLike",
    "WholeBodyExecution",
    "WholeBodyThresholds",
    "controller_for",
    "execute",
    "execute_whole_body",
    "min_jerk",
    "plot_execution",
    "prepare_urdf",
    "stability_index",
]
