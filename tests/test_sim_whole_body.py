"""Whole-body execution in PyBullet (DIRECT) on the real g1 and hoap: feet on the ground, slip, falls, inputs.

The standing trajectories are built here: the neutral posture with the base at the height where the lowest
point of the feet's collision geometry (Pinocchio's ``collision_model``, placed by
``pin.updateGeometryPlacements``) touches ``z = 0``, held for 1 s at 30 frames per second. Measured on this
machine (kinematic base, position control, friction 0.8):

| trajectory        | g1                                        | hoap                                        |
|-------------------|-------------------------------------------|---------------------------------------------|
| standing          | 0.0 mm, slip 0.1 mm, joints 0.0002 rad    | 0.1 mm, slip 0.3 mm, joints 0.0005 rad      |
| base 5 cm low     | 53 mm at frame 0, 15-25 mm once legs give | 56 mm (its box feet tilt in), 53 mm at last |
| base sliding 20 cm| slip 199 and 202 mm                       | slip 177 and 199 mm (a foot partly sticks)  |

(Slip sums the per-step displacements: a hoap 5 cm in the ground vibrates in place and "slips" 490 mm.)
A free hoap stands for the second (drift 1.0 mm); tilted 0.4 rad forward it falls within 0.13 s. Runs are
reproducible in one simulation: each drops the ground contacts of the one before.

Real motion: frames 0-480 (4 s, 120 fps, walking and turning) of the bundled CMU clip retargeted onto hoap
with ``WholeBodyRetargeter`` (5 s here), kinematic base: the feet go 0.5 mm into the ground (a stance sole is
planned on ``z = 0`` exactly) and follow the planned feet within 0.1-1.6 mm on average. Their slip is the
plan's: the retargeter pins a stance foot's position but turns it about the vertical with the demonstrator's
(103 degrees back and forth, 32 net, in the right foot's 2.2 s stance), and the swing foot grazes the ground
(stances of 0.03-0.12 s outside the demonstrator's, up to 49 mm planned slip). Per stance, slip (planned):
left 19 (15), 66 (59), 48 (25), 22 (16) mm..., right 77 (57), 90 (75) mm...; the simulation adds at most 23 mm
to a stance's planned slip. So the motion is not feasible (slip over 10 mm; also 147 of 480 frames over
hoap's velocity limits, a 0.32 rad knee error, one 0.04 mm forearm/base contact). A free base falls at
2.37 s (tilt 0.5 rad): nothing balances it.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import numpy as np
import pinocchio as pin
import pybullet as pb
import pytest

import kinretarget as kr
import kinretarget.io as io
from kinretarget.body.retarget import WholeBodyRetargeter
from kinretarget.errors import InvalidInputError, RobotSpecError, UnknownNameError
from kinretarget.retarget import Retargeter
from kinretarget.sim import Simulation, WholeBodyExecution, WholeBodyThresholds, execute_whole_body
from kinretarget.trajectory import JointTrajectory

FPS = 30.0


def _lowest_z(geometry: Any, T_world_geom: pin.SE3) -> float:
    """The lowest world height [m] of a coal shape placed at ``T_world_geom``."""
    R, p = T_world_geom.rotation, T_world_geom.translation
    kind = type(geometry).__name__
    if kind == "Sphere":
        return float(p[2] - geometry.radius)
    if kind == "Box":
        corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)])
        return float((corners * geometry.halfSide @ R.T)[:, 2].min() + p[2])
    points = geometry.points() if kind == "Convex" else geometry.vertices()
    return float((np.asarray(points) @ R[2]).min() + p[2])


def sole_height(robot: kr.Robot, q: np.ndarray) -> float:
    """The world height [m] of the lowest point of the feet's collision geometry at configuration ``q``."""
    model, geom_model = robot.model, robot.collision_model
    joints = {model.frames[model.getFrameId(leg.foot_frame)].parentJoint for leg in robot.spec.legs.values()}
    data, geom_data = model.createData(), geom_model.createData()
    pin.forwardKinematics(model, data, q)
    pin.updateGeometryPlacements(model, data, geom_model, geom_data)
    heights = [
        _lowest_z(g.geometry, geom_data.oMg[i])
        for i, g in enumerate(geom_model.geometryObjects)
        if g.parentJoint in joints
    ]
    assert heights, f"{robot.name}: no collision geometry on the feet"
    return min(heights)


def standing(robot: kr.Robot, *, lower: float = 0.0, slide: float = 0.0, seconds: float = 1.0) -> JointTrajectory:
    """The neutral posture, soles on ``z = 0`` (the base ``lower`` [m] lower), the base sliding ``slide`` [m]
    along y over the clip."""
    q = robot.q_neutral.copy()
    q[2] -= sole_height(robot, q) + lower
    T = round(seconds * FPS) + 1
    Q = np.tile(q, (T, 1))
    Q[:, 1] += np.linspace(0.0, slide, T)
    return JointTrajectory.from_configurations(robot, np.arange(T) / FPS, Q, with_base=True)


@pytest.fixture(scope="module")
def sims() -> Iterator[dict[str, Simulation]]:
    """One free-base simulation per robot, with self-collision (every execution puts the robot back)."""
    out = {name: Simulation(kr.load_robot(name), base="free", self_collision=True) for name in ("g1", "hoap")}
    yield out
    for sim in out.values():
        sim.close()


def _check_report(report: WholeBodyExecution, trajectory: JointTrajectory) -> None:
    assert set(report.feet) == {"left", "right"}
    for foot in report.feet.values():
        assert foot.penetration.shape == (trajectory.n_frames,)
        assert foot.max_penetration == pytest.approx(foot.penetration.max())
    assert report.joint_max.shape == (len(trajectory.joint_names),)
    assert report.realised.n_frames == trajectory.n_frames and report.realised.base is not None


# -- the kinematic base --------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["g1", "hoap"])
def test_a_standing_robot_keeps_its_feet_on_the_ground(sims: dict[str, Simulation], name: str) -> None:
    trajectory = standing(sims[name].robot)
    report = execute_whole_body(sims[name], trajectory)
    _check_report(report, trajectory)
    assert report.feasible, report.failures()
    assert report.max_penetration < 0.002  # measured 0.0 (g1) and 0.1 mm (hoap)
    assert report.max_slip < 0.003  # 0.1 and 0.3 mm
    assert report.max_joint_error < 0.01  # 0.0002 and 0.0005 rad
    assert np.sqrt(np.mean(report.joint_rms**2)) < 0.002
    for foot in report.feet.values():  # one stance, the whole clip (the hold counts as frame 0)
        assert len(foot.stances) == 1
        stance = foot.stances[0]
        assert (stance.first_frame, stance.last_frame) == (0, trajectory.n_frames - 1)
        assert stance.start == pytest.approx(-0.25) and stance.duration == pytest.approx(1.25, abs=0.01)
    assert report.realised.base is not None and trajectory.base is not None
    np.testing.assert_allclose(report.realised.base, trajectory.base)  # the base is put on the plan
    assert report.base_drift == 0.0 and report.fall is None and report.ground_links == {}


@pytest.mark.parametrize("name", ["g1", "hoap"])
def test_a_base_5_cm_too_low_shows_5_cm_of_penetration(sims: dict[str, Simulation], name: str) -> None:
    trajectory = standing(sims[name].robot, lower=0.05)
    report = execute_whole_body(sims[name], trajectory)
    _check_report(report, trajectory)
    for foot in report.feet.values():
        assert 0.048 < foot.penetration[0] < 0.06  # the robot starts there: 50 mm, and the feet tilt in
        assert foot.max_penetration < 0.06
    assert not report.feasible
    assert any(line.startswith("foot penetration") for line in report.failures())


def test_a_base_sliding_20_cm_drags_the_feet_200_mm(sims: dict[str, Simulation]) -> None:
    trajectory = standing(sims["g1"].robot, slide=0.2)
    report = execute_whole_body(sims["g1"], trajectory)
    for foot in report.feet.values():
        assert len(foot.stances) == 1
        assert 0.18 < foot.max_slip < 0.22  # 199 and 202 mm
        assert foot.max_penetration < 0.003
    assert any(line.startswith("foot slip") for line in report.failures())
    # with a slip threshold above it, the same slide is feasible
    lenient = WholeBodyThresholds(slip=0.25)
    assert execute_whole_body(sims["g1"], trajectory, thresholds=lenient).feasible


# -- the free base -------------------------------------------------------------------------------------------
def test_a_free_hoap_stands_for_a_second(sims: dict[str, Simulation]) -> None:
    trajectory = standing(sims["hoap"].robot)
    report = execute_whole_body(sims["hoap"], trajectory, base="free")
    _check_report(report, trajectory)
    assert report.fall is None
    assert report.base_drift < 0.005  # measured 1.0 mm
    assert report.max_penetration < 0.002 and report.max_slip < 0.003
    assert report.feasible, report.failures()
    assert report.settings["base"] == "free" and report.settings["control"]["mode"] == "position"
    # what ran before in the simulation does not change the result (its old ground contacts are dropped)
    execute_whole_body(sims["hoap"], standing(sims["hoap"].robot, lower=0.02, slide=0.1))
    again = execute_whole_body(sims["hoap"], trajectory, base="free")
    assert again.base_drift == report.base_drift and again.max_slip == report.max_slip
    np.testing.assert_array_equal(again.joint_max, report.joint_max)


def test_a_free_hoap_tilted_forward_falls(sims: dict[str, Simulation]) -> None:
    robot = sims["hoap"].robot
    trajectory = standing(robot)
    Q = trajectory.configurations(robot)
    Q[:, 3:7] = pin.Quaternion(pin.utils.rpyToMatrix(0.0, 0.4, 0.0)).coeffs()  # on its toes, leaning forward
    tilted = JointTrajectory.from_configurations(robot, trajectory.time, Q, with_base=True)
    report = execute_whole_body(sims["hoap"], tilted, base="free")
    assert report.fall is not None
    assert report.fall.tilt > 0.5 and 0.0 < report.fall.time < 1.0 and report.fall.phase == "trajectory"
    assert not report.feasible and report.base_drift > 0.1
    assert "head" in report.ground_links  # it lies on the ground


def test_a_robot_is_simulated_and_released(sims: dict[str, Simulation]) -> None:
    robot = sims["hoap"].robot
    report = execute_whole_body(robot, standing(robot, seconds=0.2), feet={"left": "left_foot"}, hold=0.0)
    assert list(report.feet) == ["left"] and report.feet["left"].link == "left_foot"
    assert report.settings["self_collision"] and report.real_time_factor > 0.0
    assert report.feet["left"].max_penetration < 0.002


def test_the_summary_prints_the_feet_in_mm(sims: dict[str, Simulation]) -> None:
    report = execute_whole_body(sims["g1"], standing(sims["g1"].robot, lower=0.05))
    text = report.summary()
    lines = text.splitlines()
    assert lines[0].startswith("whole-body execution on 'g1', kinematic base: NOT feasible (31 frames")
    left = next(line for line in lines if line.startswith("  left foot (left_ankle_roll_link): deepest penetration"))
    assert f"{1000 * report.feet['left'].max_penetration:.1f} mm" in left and "largest slip" in left
    assert "planned" in left  # what the plan itself slides there
    assert any(line.startswith("  joints: RMS error median") for line in lines)
    assert lines[-1].startswith("  not feasible: foot penetration")
    free = execute_whole_body(sims["hoap"], standing(sims["hoap"].robot), base="free").summary()
    assert "feasible (31 frames" in free and "did not fall" in free and "base drift from the plan" in free


def test_the_feet_get_the_friction_and_the_ground_is_put_at_zero() -> None:
    robot = kr.load_robot("hoap")
    with Simulation(robot, base="free") as sim:  # its ground under the neutral posture's lowest shape
        assert sim.ground_height is not None and sim.ground_height < 0.0 and sim.ground_friction == 0.5
        execute_whole_body(sim, standing(robot, seconds=0.1), friction=0.6)
        assert sim.ground_height == 0.0 and sim.ground_friction == 1.0
        foot = sim.body.link_index("left_foot")
        welded = [j for j, top in sim.body.welded_below([foot]).items() if top == foot]
        for link in welded:
            assert pb.getDynamicsInfo(sim.body.id, link, physicsClientId=sim.client)[1] == pytest.approx(0.6)


# -- the simulation's ground -----------------------------------------------------------------------------------
def test_the_ground_is_put_at_a_height_with_a_friction() -> None:
    hoap = kr.load_robot("hoap")
    with Simulation(hoap, base="fixed", ground_height=0.0, ground_friction=0.9) as sim:
        assert sim.ground is not None and sim.ground_height == 0.0 and sim.ground_friction == pytest.approx(0.9)
        sim.set_ground(-0.2, friction=0.3)
        assert sim.ground_height == -0.2 and sim.ground_friction == pytest.approx(0.3)
        position, _ = pb.getBasePositionAndOrientation(sim.ground, physicsClientId=sim.client)
        assert position == pytest.approx((0.0, 0.0, -0.2))
    with Simulation(hoap, base="fixed") as sim:  # no ground: set_ground makes one
        assert sim.ground is None and sim.ground_height is None and sim.ground_friction is None
        with pytest.raises(InvalidInputError, match="no ground"):
            sim.set_ground(friction=0.5)
        sim.set_ground(0.0)
        assert sim.ground is not None and sim.ground_height == 0.0 and sim.ground_friction == 0.5
        for bad in ({"height": float("nan")}, {"friction": -0.1}):
            with pytest.raises(InvalidInputError, match="ground_"):
                sim.set_ground(**bad)
    for bad_options in ({"ground": False, "ground_height": 0.0}, {"ground_friction": float("inf")}):
        with pytest.raises(InvalidInputError, match="ground"):
            Simulation(hoap, base="fixed", **bad_options)


def test_clear_contacts_drops_the_ground_contacts_and_leaves_the_robot(sims: dict[str, Simulation]) -> None:
    sim = sims["hoap"]
    execute_whole_body(sim, standing(sim.robot, lower=0.01, seconds=0.1))  # it ends standing in the ground
    c, body = sim.client, sim.body.id
    assert pb.getContactPoints(bodyA=body, bodyB=sim.ground, physicsClientId=c)
    pose, velocity = (
        pb.getBasePositionAndOrientation(body, physicsClientId=c),
        pb.getBaseVelocity(body, physicsClientId=c),
    )
    q = sim.state.joint_state().positions
    sim.clear_contacts()
    assert pb.getContactPoints(bodyA=body, bodyB=sim.ground, physicsClientId=c) == ()
    assert pb.getBasePositionAndOrientation(body, physicsClientId=c) == pose
    assert pb.getBaseVelocity(body, physicsClientId=c) == velocity
    np.testing.assert_array_equal(sim.state.joint_state().positions, q)


def test_romeo_is_simulated_with_repaired_inertia() -> None:
    romeo = kr.load_robot("romeo")
    trajectory = standing(romeo, seconds=0.1)
    report = execute_whole_body(romeo, trajectory, hold=0.0, repair_inertia=True)
    assert any("repair_inertia=True" in note for note in report.settings["notes"])
    assert report.max_penetration < 0.002


# -- real motion -------------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def walk(sims: dict[str, Simulation]) -> tuple[JointTrajectory, dict[str, np.ndarray]]:
    """Frames 0-480 of the bundled clip (4 s at 120 fps) retargeted onto hoap, and the demonstrator's stances."""
    demo = io.read_demonstration(io.bundled_clip()).slice(0, 480)
    trajectory, report = WholeBodyRetargeter(Retargeter(sims["hoap"].robot, progress=False)).retarget(demo)
    return trajectory, {side: np.asarray(mask, dtype=bool) for side, mask in report.targets.stance.items()}


def test_a_retargeted_walk_keeps_the_feet_on_the_plan(
    sims: dict[str, Simulation], walk: tuple[JointTrajectory, dict[str, np.ndarray]]
) -> None:
    trajectory, demo_stance = walk
    report = execute_whole_body(sims["hoap"], trajectory)
    _check_report(report, trajectory)
    # a stance sole is planned on z = 0: PyBullet's contacts hold the feet within a millimetre of it (0.5 mm)
    assert report.max_penetration < 0.002
    for side, foot in report.feet.items():
        long = [s for s in foot.stances if s.duration > 0.25]
        assert len(long) >= 2  # left 4, right 2 of the demonstrator's 5 and 3
        # where the demonstrator stands, the simulated foot is on the floor (a sole that eases onto its lock
        # touches down a little before the demonstrator's stance begins, and a low swing grazes the floor: the
        # simulated stances are longer, not fewer)
        on_floor = np.zeros(demo_stance[side].size, dtype=bool)
        for stance in foot.stances:
            on_floor[stance.first_frame : stance.last_frame + 1] = True
        assert on_floor[demo_stance[side]].mean() > 0.9, on_floor[demo_stance[side]].mean()
        for stance in foot.stances:
            # the simulation adds at most 37 mm per stance to what the plan itself slides (the retargeter turns
            # a stance foot about the vertical; a sole set down from its swing clearance slides on landing)
            assert stance.slip < stance.planned_slip + 0.045
        slip, planned = sum(s.slip for s in foot.stances), sum(s.planned_slip for s in foot.stances)
        # left 120 mm (planned 81), right 158 (92); before the swing clearance 233 (216) and 224 (192)
        assert planned < slip < planned + 0.08
    assert max(s.planned_slip for foot in report.feet.values() for s in foot.stances) > 0.025  # 33 mm
    assert not report.feasible and report.failures()[0].startswith("foot slip")
    assert np.median(report.joint_rms) < 0.03  # 0.013 rad; 147 frames are beyond hoap's velocity limits


def test_a_free_hoap_in_the_retargeted_walk_is_not_feasible(
    sims: dict[str, Simulation], walk: tuple[JointTrajectory, dict[str, np.ndarray]]
) -> None:
    report = execute_whole_body(sims["hoap"], walk[0], base="free")
    # nothing balances it: it fell at 2.37 s while its stance soles dipped 2 mm under the floor; with them
    # on it, it stays up for the walk's 4 s (3 cm of drift), its feet slipping off the plan
    assert report.fall is None or report.fall.time > 1.0
    assert not report.feasible and any(f.startswith("foot slip") for f in report.failures())


# -- bad inputs ------------------------------------------------------------------------------------------------
def test_bad_inputs_are_refused(sims: dict[str, Simulation]) -> None:
    hoap, g1 = sims["hoap"].robot, sims["g1"].robot
    trajectory = standing(hoap, seconds=0.1)
    no_base = JointTrajectory.from_configurations(hoap, trajectory.time, trajectory.configurations(hoap))
    with pytest.raises(InvalidInputError, match="has no base"):
        execute_whole_body(sims["hoap"], no_base)
    with pytest.raises(InvalidInputError, match="for robot 'hoap'"):
        execute_whole_body(sims["g1"], trajectory)
    with pytest.raises(InvalidInputError, match="for robot 'hoap'"):
        execute_whole_body(g1, trajectory)
    cog = kr.load_robot("cog")
    with pytest.raises(InvalidInputError, match="free base"):
        execute_whole_body(cog, trajectory)
    with Simulation(hoap, base="fixed") as fixed, pytest.raises(InvalidInputError, match="free base"):
        execute_whole_body(fixed, trajectory)
    legless = kr.load_robot("simple_humanoid")
    q = legless.q_neutral[None, :].repeat(2, axis=0)
    with pytest.raises(RobotSpecError, match="no legs"):
        execute_whole_body(legless, JointTrajectory.from_configurations(legless, [0.0, 0.1], q, with_base=True))
    with pytest.raises(UnknownNameError, match="base mode"):
        execute_whole_body(sims["hoap"], trajectory, base="floating")  # type: ignore[arg-type]
    with pytest.raises(UnknownNameError, match="link"):
        execute_whole_body(sims["hoap"], trajectory, feet={"left": "left_sole"})
    for bad in ({"hold": -1.0}, {"friction": float("nan")}):
        with pytest.raises(InvalidInputError, match="finite number"):
            execute_whole_body(sims["hoap"], trajectory, **bad)  # type: ignore[arg-type]
    with pytest.raises(InvalidInputError, match="threshold slip"):
        WholeBodyThresholds(slip=-0.01)
    closed = Simulation(hoap)
    closed.close()
    with pytest.raises(InvalidInputError, match="closed"):
        execute_whole_body(closed, trajectory)
