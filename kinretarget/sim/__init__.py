"""Physical execution of joint trajectories in PyBullet (seed 004 §3.2, §5.4).

Load a robot into its own physics client (:class:`Simulation`), pick a control mode
(:class:`PositionControl`, or the spring-damper joints of 004 eq. 2.1, :class:`SpringDamperControl`),
and :func:`execute` a :class:`~kinretarget.trajectory.JointTrajectory`: the :class:`Execution` report
compares the realised motion with the plan (joint and hand errors, self-collisions, joint-limit
violations, falls) and plots them (:func:`plot_execution`)::

    robot = kinretarget.load_robot("hoap")
    with Simulation(robot, base="fixed", self_collision=True) as sim:
        report = execute(sim, trajectory)
    print(report.summary())
"""

from kinretarget.sim.body import JointMap, RobotBody
from kinretarget.sim.control import BoundController, Controller, PositionControl, SpringDamperControl, stability_index
from kinretarget.sim.execute import execute, min_jerk
from kinretarget.sim.model import PreparedUrdf, prepare_urdf
from kinretarget.sim.plot import plot_execution
from kinretarget.sim.report import Contact, Execution, Fall, LimitViolation, TrajectoryLike
from kinretarget.sim.world import Simulation

__all__ = [
    "BoundController",
    "Contact",
    "Controller",
    "Execution",
    "Fall",
    "JointMap",
    "LimitViolation",
    "PositionControl",
    "PreparedUrdf",
    "RobotBody",
    "Simulation",
    "SpringDamperControl",
    "TrajectoryLike",
    "execute",
    "min_jerk",
    "plot_execution",
    "prepare_urdf",
    "stability_index",
]
