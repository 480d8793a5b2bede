"""A browser viewer of retargeted motion: the demonstrator's skeleton beside the robots (docs/viewer.md).

``view(trajectory_or_demo, robot)`` starts a local web server (viser, the optional ``view`` extra) and
returns a :class:`Viewer` (``.url``, ``.set_frame(k)``, ``.play()``, ``.state()``, ``.close()``). The
scene model (:mod:`kinretarget.viewer.model`) is built without viser, so what a frame shows is tested
without a browser.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from kinretarget.demonstration import Demonstration
from kinretarget.errors import InvalidInputError
from kinretarget.options import BODIES, Body, MappingName, choice
from kinretarget.robots import Robot, load_robot
from kinretarget.trajectory import JointTrajectory
from kinretarget.viewer.backend import ViewerMissingError, require_viser
from kinretarget.viewer.export import export_html
from kinretarget.viewer.model import Badge, SceneModel, Skeleton, Track, badge, build_scene, source_frames
from kinretarget.viewer.pairs import ClosestPairs, PairDistance
from kinretarget.viewer.server import Viewer, ViewerSettings

__all__ = [
    "Badge",
    "ClosestPairs",
    "PairDistance",
    "SceneModel",
    "Skeleton",
    "Track",
    "Viewer",
    "ViewerMissingError",
    "ViewerSettings",
    "badge",
    "build_scene",
    "executed_motion",
    "export_html",
    "require_viser",
    "retarget_for_view",
    "source_frames",
    "view",
]

Trajectories = JointTrajectory | Sequence[JointTrajectory]


def _robots(names: Robot | str | Sequence[Robot | str] | None, count: int) -> list[Robot | None]:
    """The robots asked for, loaded (``None`` where the trajectory's own robot is to be loaded)."""
    if names is None:
        return [None] * count
    items = [names] if isinstance(names, (Robot, str)) else list(names)
    robots: list[Robot | None] = [r if isinstance(r, Robot) else load_robot(r) for r in items]
    if count and len(robots) == 1 and count > 1:
        robots *= count
    return robots


def retarget_for_view(
    demo: Demonstration, robots: Sequence[Robot], mapping: MappingName = "nusm", body: Body = "arms"
) -> list[JointTrajectory]:
    """``demo`` retargeted onto each robot with the normal pipeline.

    Args:
        demo: the demonstration.
        robots: the robots to retarget onto.
        mapping: the arms' grid mapping.
        body: ``"arms"``: ``Retargeter`` then ``make_executable`` (valid per frame and between frames,
            retimed to the joints' limits); ``"whole"``: ``WholeBodyRetargeter`` (legs, floating base,
            torso and arms; what ``kinretarget retarget --body whole`` writes).

    Raises:
        InvalidInputError: ``body="whole"`` for a robot without legs or a clip without leg keypoints.
    """
    from kinretarget.retarget import Retargeter

    body = choice("body", body, BODIES, "give body='arms' or body='whole'")
    out = []
    for robot in robots:
        arms = Retargeter(robot, mapping=mapping)
        if body == "whole":
            from kinretarget.body.retarget import WholeBodyRetargeter

            out.append(WholeBodyRetargeter(arms).retarget(demo)[0])
            continue
        from kinretarget.executable import make_executable

        trajectory, _ = arms.retarget(demo)
        out.append(make_executable(trajectory, robot)[0])
    return out


def executed_motion(trajectory: JointTrajectory, robot: Robot) -> JointTrajectory:
    """What ``robot`` really does with ``trajectory`` in PyBullet (position control, the default world), at
    the trajectory's time stamps: :func:`kinretarget.sim.execute`'s ``realised`` motion, or for a whole-body
    trajectory (with a base) :func:`kinretarget.sim.execute_whole_body`'s with the base driven along the plan
    (``base="kinematic"``: the joints are what PyBullet made of them, the base is the plan's)."""
    if trajectory.base is not None:
        from kinretarget.sim import execute_whole_body

        return execute_whole_body(robot, trajectory, base="kinematic", repair_inertia=True).realised
    from kinretarget.sim import Simulation, execute

    with Simulation(robot) as sim:
        return execute(sim, trajectory).realised


def view(
    source: Demonstration | Trajectories,
    robot: Robot | str | Sequence[Robot | str] | None = None,
    *,
    demo: Demonstration | None = None,
    labels: Sequence[str] | None = None,
    mapping: MappingName = "nusm",
    body: Body = "arms",
    settings: ViewerSettings | None = None,
    spacing: float | None = None,
    export: str | Path | None = None,
    simulate: bool = False,
) -> Viewer:
    """Start a viewer of trajectories (side by side) or of a demonstration retargeted on the fly.

    Args:
        source: a :class:`JointTrajectory`, several, or a :class:`Demonstration` (then retargeted onto
            each of ``robot``).
        robot: the robot(s): for trajectories, one per trajectory (or one for all; default: the robot each
            trajectory names); for a demonstration, the robots to retarget onto (default ``hoap``).
        demo: the demonstration the trajectories came from, shown beside them (a demonstration
            ``source`` is shown anyway).
        labels: a name per trajectory in the viewer.
        mapping: the grid mapping of on-the-fly retargeting.
        body: what on-the-fly retargeting moves: ``"arms"`` or ``"whole"`` (legs and floating base too;
            the robots need legs, the clip leg keypoints). Saved trajectories are shown as they are (a
            whole-body one with its base moving).
        settings: server and playback settings.
        spacing: the lateral distance between bodies [m] (default: from the robots' arm lengths).
        export: also write the scene as a self-contained HTML file there (:func:`export_html`).
        simulate: execute each trajectory in PyBullet and draw what the robot did over the plan.

    Returns:
        The running viewer; :meth:`Viewer.close` stops it.

    Raises:
        ViewerMissingError: viser is not installed.
        InvalidInputError: a trajectory for another robot than the one given, no trajectory, a
            robot count that does not match the trajectories, ``body="whole"`` for a robot without legs.
        UnknownNameError: ``body`` is neither ``"arms"`` nor ``"whole"``.
    """
    require_viser()  # before any retargeting: a missing extra is said at once
    body = choice("body", body, BODIES, "give body='arms' or body='whole'")
    if isinstance(source, Demonstration):
        robots = [r for r in _robots(robot if robot is not None else "hoap", 0) if r is not None]
        trajectories = retarget_for_view(source, robots, mapping, body)
        demo = source
    else:
        trajectories = [source] if isinstance(source, JointTrajectory) else list(source)
        if not trajectories or not all(isinstance(t, JointTrajectory) for t in trajectories):
            raise InvalidInputError("view() takes a Demonstration, a JointTrajectory or a sequence of them")
        given = _robots(robot, len(trajectories))
        if len(given) != len(trajectories):
            raise InvalidInputError(f"{len(given)} robots for {len(trajectories)} trajectories: give one or one each")
        robots = [r if r is not None else load_robot(t.robot) for r, t in zip(given, trajectories, strict=True)]
    executed = [executed_motion(t, r) for t, r in zip(trajectories, robots, strict=True)] if simulate else None
    scene = build_scene(list(zip(trajectories, robots, strict=True)), demo, labels, spacing, executed)
    viewer = Viewer(scene, settings)
    if export is not None:
        try:
            export_html(viewer, export)
        except BaseException:
            viewer.close()
            raise
    return viewer
