"""The PyBullet plant of MPMA: the reduced body (only the plant's joints movable) against Pinocchio and against
the full simulation, and the plant's servo tracking (real PyBullet, DIRECT)."""

from __future__ import annotations

from typing import cast

import numpy as np
import pinocchio as pin
import pybullet as pb
import pytest

import kinretarget as kr
from kinretarget.errors import InvalidInputError, UnknownNameError
from kinretarget.mpma import BulletPlant, arm_joints, ymca
from kinretarget.mpma.bullet_body import ReducedSimulation, reduced_urdf
from kinretarget.sim.control import SpringDamperControl
from kinretarget.sim.world import Simulation

CASES = [("hoap", "four"), ("hoap", "full"), ("talos", "four"), ("talos", "full")]


def _configuration(robot: kr.Robot, sim: ReducedSimulation, values: np.ndarray) -> np.ndarray:
    """The full robot's configuration: neutral, the reduced body's joints at ``values``."""
    q = robot.q_neutral.copy()
    q[sim.body.joints.q_index] = values
    return q


@pytest.mark.parametrize("body", ["reduced", "full"])
def test_the_pybullet_plant_moves_the_named_joints_at_the_commanded_velocity(
    robots: dict[str, kr.Robot], body: str
) -> None:
    hoap = robots["hoap"]
    names = ymca(hoap).scale.names
    u = np.array([0.4, -0.3, -0.4, 0.3])  # [scaled units/s]
    for gravity in (True, False):
        plant = BulletPlant(hoap, names, 0.1, gravity=gravity, body=body)  # type: ignore[arg-type]
        try:
            x0 = plant.reset(np.array([0.5, 0.5, 0.5, 0.5]))
            for _ in range(4):
                x = plant.step(u)
            assert np.allclose(x - x0, 4 * 0.1 * u, rtol=0.1, atol=0.005), x - x0
            if body == "full" and not gravity:  # the joints not named are held (under gravity hoap's sag a little)
                sim = cast("Simulation", plant.sim)
                joints = sim.body.joints
                others = [k for k, n in enumerate(joints.names) if n not in names]
                held = sim.state.joint_state().positions[others]
                assert np.abs(held - joints.q_neutral[others]).max() < 0.01
        finally:
            plant.close()


@pytest.mark.parametrize(("name", "joints"), CASES)
def test_the_reduced_body_has_the_robots_mass_matrix_and_gravity_torques(
    robots: dict[str, kr.Robot], name: str, joints: str
) -> None:
    """The welded links merged into their carriers keep every inertia: PyBullet's joint-space mass matrix and
    gravity torques of the reduced body are Pinocchio's of the full robot with the other joints at neutral."""
    robot = robots[name]
    with ReducedSimulation(robot, arm_joints(robot, joints)) as sim:
        j = sim.body.joints
        values = np.random.default_rng(7).uniform(j.lower, j.upper)
        q = _configuration(robot, sim, values)
        model, data = robot.model, robot.model.createData()
        M = pin.crba(model, data, q)
        M = (np.triu(M) + np.triu(M, 1).T)[np.ix_(j.v_index, j.v_index)]
        g = pin.computeGeneralizedGravity(model, data, q)[j.v_index]
        c = sim.client
        M_bullet = np.array(pb.calculateMassMatrix(sim.body.id, values.tolist(), physicsClientId=c))
        zero = [0.0] * len(values)
        g_bullet = np.array(pb.calculateInverseDynamics(sim.body.id, values.tolist(), zero, zero, physicsClientId=c))
    assert np.allclose(M_bullet, M, rtol=1e-6, atol=1e-9 * np.abs(M).max())
    assert np.allclose(g_bullet, g, rtol=1e-6, atol=1e-9 * np.abs(g).max())


@pytest.mark.parametrize(("name", "side"), [("hoap", "left"), ("talos", "right")])
def test_every_link_of_the_reduced_body_is_where_pinocchio_puts_it(
    robots: dict[str, kr.Robot], name: str, side: str
) -> None:
    """One arm's chain movable: the other arm's joints (their neutral values are not zero) and the rest welded.
    After the plant moved the arm, every link, merged or not, is at Pinocchio's pose for the joint values
    read back with every other joint exactly at neutral."""
    robot = robots[name]
    names = robot.arms[side].joint_names
    plant = BulletPlant(robot, names, 0.1, gravity=True)
    try:
        sim = cast("ReducedSimulation", plant.sim)
        assert set(sim.body.urdf.fixed) >= set(robot.arms["right" if side == "left" else "left"].joint_names)
        assert any(v != 0.0 for v in sim.body.urdf.fixed.values())
        plant.reset(np.random.default_rng(3).uniform(0.2, 0.8, len(names)))
        for _ in range(3):
            plant.step(np.random.default_rng(4).uniform(-0.5, 0.5, len(names)))
        q = _configuration(robot, sim, sim.body.joint_state().positions)
        model, data = robot.model, robot.model.createData()
        pin.framesForwardKinematics(model, data, q)
        checked = 0
        for link in sim.body.urdf.carriers:
            if not model.existFrame(link):
                continue
            T, P = sim.body.link_pose(link), data.oMf[model.getFrameId(link)]
            assert np.abs(T.translation - P.translation).max() < 1e-6, link
            assert np.abs(T.rotation - P.rotation).max() < 1e-6, link
            checked += 1
        assert checked == len(sim.body.urdf.carriers) > 20
    finally:
        plant.close()


def test_the_reduced_body_follows_the_full_simulation(robots: dict[str, kr.Robot]) -> None:
    """Without gravity (the full body's holds sag under it), the same commands move hoap's four joints the
    same way in both bodies."""
    hoap = robots["hoap"]
    names = ymca(hoap).scale.names
    commands = np.random.default_rng(1).uniform(-0.5, 0.5, (30, 4))
    paths = []
    for body in ("reduced", "full"):
        plant = BulletPlant(hoap, names, 0.1, gravity=False, body=body)  # type: ignore[arg-type]
        try:
            paths.append([plant.reset(np.full(4, 0.5))] + [plant.step(u).copy() for u in commands])
        finally:
            plant.close()
    reduced, full = np.array(paths[0]), np.array(paths[1])
    kinematic = np.clip(0.5 + np.cumsum(0.1 * commands, axis=0), 0.0, 1.0)
    assert np.abs(reduced - full).max() < 0.01
    assert np.abs(reduced[1:] - kinematic).max() < 0.02  # the servo tracks the velocities inside the limits


def test_the_full_arm_tracks_with_the_default_exact_solver(robots: dict[str, kr.Robot]) -> None:
    """hoap's eight arm joints (light links): the exact solver tracks the commanded velocities, 50 iterations
    of PyBullet's sequential-impulse solver do not converge."""
    hoap = robots["hoap"]
    names = arm_joints(hoap, "full")
    commands = np.random.default_rng(1).uniform(-0.5, 0.5, (40, 8))
    kinematic = np.clip(0.5 + np.cumsum(0.1 * commands, axis=0), 0.0, 1.0)
    errors = {}
    for solver in ("dantzig", "si"):
        plant = BulletPlant(hoap, names, 0.1, solver=solver)  # type: ignore[arg-type]
        try:
            plant.reset(np.full(8, 0.5))
            errors[solver] = max(
                float(np.abs(plant.step(u) - x).max()) for u, x in zip(commands, kinematic, strict=True)
            )
        finally:
            plant.close()
    assert errors["dantzig"] < 0.02 < errors["si"], errors


def test_the_projects_spring_damper_controller_drives_the_reduced_body(robots: dict[str, kr.Robot]) -> None:
    talos = robots["talos"]
    names = ymca(talos).scale.names
    plant = BulletPlant(talos, names, 0.1, gravity=False, controller=SpringDamperControl(200.0, 20.0))
    try:
        x0 = plant.reset(np.full(4, 0.5))
        u = np.array([0.3, -0.3, -0.3, 0.3])
        for _ in range(5):
            x = plant.step(u)
        moved = x - x0
        assert np.all(np.sign(moved) == np.sign(u)) and np.allclose(moved, 0.5 * u, rtol=0.3), moved
    finally:
        plant.close()


def test_bad_plant_options_are_refused(robots: dict[str, kr.Robot]) -> None:
    hoap = robots["hoap"]
    names = ymca(hoap).scale.names
    with pytest.raises(UnknownNameError, match="'full', 'reduced'"):
        BulletPlant(hoap, names, 0.1, body="half")  # type: ignore[arg-type]
    with pytest.raises(UnknownNameError, match="'dantzig', 'si'"):
        BulletPlant(hoap, names, 0.1, solver="pgs")  # type: ignore[arg-type]
    with pytest.raises(InvalidInputError, match="solver_iterations"):
        BulletPlant(hoap, names, 0.1, solver_iterations=0)
    with pytest.raises(InvalidInputError, match="time_step"):
        BulletPlant(hoap, names, 0.1, time_step=0.1)
    with pytest.raises(InvalidInputError, match="no movable URDF joint"):
        reduced_urdf(hoap, ["left_shoulder_roll", "no_such_joint"])
