"""The legs as limbs of the arms' machinery, and self-collision of the whole body.

The pose selector and the self-collision checker work on a robot's ``arms``; seen through
:meth:`~kinretarget.robots.Robot.with_limbs` they work on the legs (:func:`legs_view`) or on all four
limbs (:func:`whole_body_collision`: leg-leg, leg-arm, leg-torso and arm-torso pairs, one rule and one
checker class for two arms or four limbs).

The legs' chains are measured in a frame turned from the world (:data:`R_CHAIN_WORLD`): the IK's swivel
zero is the direction nearest ``-z`` on the elbow circle, which is undefined for a limb that points
straight down, as a standing leg does; in the turned frame a standing leg points along ``-x`` and
swivel zero is the knee pointing forward. Joint angles do not depend on the frame, so the chains' poses
are checked on the robot's own model.
"""

from __future__ import annotations

import copy

import numpy as np
import pinocchio as pin

from kinretarget.arms import Arm
from kinretarget.collision import SelfCollision
from kinretarget.errors import InvalidInputError
from kinretarget.robots import Robot
from kinretarget.shapes import Shapes

__all__ = ["R_CHAIN_WORLD", "body_limbs", "leg_chains", "legs_view", "whole_body_collision"]

#: The legs' chain frame from the world: +90 deg about y (world forward -> chain -z, down -> chain -x).
R_CHAIN_WORLD = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])


def body_limbs(robot: Robot) -> dict[str, Arm]:
    """The robot's four-joint chains by name: ``left_arm``, ``right_arm``, ``left_leg``, ``right_leg``.

    Raises:
        InvalidInputError: the robot has no legs (its spec names none).
    """
    if not robot.legs:
        raise InvalidInputError(
            f"robot {robot.name!r} has no legs in its spec, so it has no whole body to retarget or check; add "
            "[legs.left] and [legs.right] (joints, ankle_frame, ankle_joints, foot_frame) to its spec, or "
            "retarget its arms only"
        )
    limbs = {f"{side}_arm": arm for side, arm in robot.arms.items()}
    limbs.update({f"{side}_leg": leg for side, leg in robot.legs.items()})
    return limbs


def leg_chains(robot: Robot) -> dict[str, Arm]:
    """The legs measured in the chain frame (:data:`R_CHAIN_WORLD`): targets go in as ``R_CHAIN_WORLD @ p``.

    Raises:
        InvalidInputError: the robot has no legs.
    """
    body_limbs(robot)  # the check and its message
    model = copy.deepcopy(robot.model)
    T = pin.SE3(R_CHAIN_WORLD, np.zeros(3))
    for j in range(1, model.njoints):
        if model.parents[j] == 0:
            model.jointPlacements[j] = T * model.jointPlacements[j]
    return {
        side: Arm.build(model, leg.chain, robot.q_neutral, robot_name=robot.name)
        for side, leg in robot.spec.legs.items()
    }


def _without_arms(robot: Robot) -> pin.GeometryModel:
    """The robot's collision model without the geometry its arms carry."""
    model = robot.model
    moved: set[int] = set()
    for arm in robot.arms.values():
        first = arm.joint_ids[0]
        moved |= {j for j in range(model.njoints) if first in list(model.supports[j])}
    out = pin.GeometryModel()
    for obj in robot.collision_model.geometryObjects:
        if obj.parentJoint not in moved:
            out.addGeometryObject(obj)
    return out


def legs_view(robot: Robot) -> Robot:
    """The robot with its legs (:func:`leg_chains`, chain frame) as the limbs the pose selector solves
    (keys ``left``, ``right``), and without its arms' geometry: the legs are checked against each other
    and the trunk; the arms, retargeted after them, are checked against the legs' final poses (with the
    arms' margin).

    Raises:
        InvalidInputError: the robot has no legs.
    """
    view = robot.with_limbs(leg_chains(robot), "legs")
    view.__dict__["collision_model"] = _without_arms(robot)  # the view's own cached property
    return view


def whole_body_collision(robot: Robot, shapes: Shapes = Shapes.CONVEX, margin: float | None = None) -> SelfCollision:
    """A self-collision checker of every pair a limb moves (all four limbs), e.g. ``Shapes.MESH`` and
    ``margin=0`` for the exact check the guarantees are measured against.

    Raises:
        InvalidInputError: the robot has no legs.
    """
    return SelfCollision.build(robot.with_limbs(body_limbs(robot), "body"), shapes, margin)
