"""The per-clip pipeline of ``kinretarget retarget``, shared by the command and the batch.

One clip: read it (calibration frames dropped, an optional frame range kept), retarget it with a
:class:`~kinretarget.retarget.Retargeter`, make it executable, write its output set (trajectory npz + csv,
report json, hand-path and joint plots) and, optionally, execute it in PyBullet. ``kinretarget retarget``
prints around these calls; the batch runs the same calls on its workers, so a clip gives the same files
either way.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from kinretarget.errors import InvalidInputError
from kinretarget.outputs import OutputSet

if TYPE_CHECKING:
    from kinretarget.demonstration import Demonstration
    from kinretarget.executable import Executable
    from kinretarget.retarget import Retargeter, RetargetReport
    from kinretarget.robots import Robot
    from kinretarget.sim.control import ControlMode
    from kinretarget.sim.report import Execution
    from kinretarget.timing import Retiming
    from kinretarget.trajectory import JointTrajectory

__all__ = ["RETARGET_SUFFIXES", "Retargeted", "execute_trajectory", "read_clip", "retarget_demo", "write_retargeted"]

#: The files of a retargeted clip's output set (after its stem), in the order they are written.
RETARGET_SUFFIXES: tuple[str, ...] = (".npz", ".csv", "_report.json", "_hands.png", "_joints.png")


@dataclass(frozen=True)
class Retargeted:
    """One clip retargeted and made executable."""

    trajectory: JointTrajectory
    """The executable trajectory (retimed unless the time stamps were kept)."""
    report: RetargetReport
    """The retargeting report (of the trajectory before it was made executable)."""
    done: Executable
    """What :func:`~kinretarget.executable.make_executable` did."""


def read_clip(
    source: Path, skeleton: str | None = None, frames: tuple[int, int | None] | None = None
) -> tuple[Demonstration, int]:
    """A clip as ``kinretarget retarget`` reads it: leading calibration frames dropped, then ``frames``.

    Args:
        source: a ``.bvh``, ``.c3d``, ``.npz`` or ``.csv`` file.
        skeleton: the skeleton preset (default: detected from the joint names).
        frames: ``(start, stop)`` of the frames kept after the calibration frames are dropped (``stop``
            ``None``: to the end); default: all.

    Returns:
        The demonstration and how many calibration frames were dropped.

    Raises:
        MotionFileError, InvalidInputError: the file cannot be read, or the range keeps no frame.
    """
    from kinretarget.io import drop_calibration, read_demonstration

    # a leading T-pose is dropped the same way whether the clip is given by name or by path
    demo, dropped = drop_calibration(read_demonstration(source, skeleton, calibration="keep"))
    if frames is not None:
        start, stop = frames
        demo = demo.slice(start, stop)
        if demo.n_frames < 2:
            raise InvalidInputError(
                f"{source}: frames {start}:{stop} keep {demo.n_frames} frame(s) of the clip's motion; give a range "
                "of at least 2 frames (counted after the calibration frames are dropped)"
            )
    return demo, dropped


def retarget_demo(retargeter: Retargeter, demo: Demonstration, *, keep_time: bool = False) -> Retargeted:
    """Retarget ``demo`` and make it executable (:func:`~kinretarget.executable.make_executable`; retimed
    unless ``keep_time``)."""
    from kinretarget.executable import make_executable

    trajectory, report = retargeter.retarget(demo)
    # jumps left bridged, a margin kept from the limits, grazing moves detoured, retimed to the joints' limits
    trajectory, done = make_executable(trajectory, retargeter.imitator, keep_time=keep_time)
    return Retargeted(trajectory, report, done)


def write_retargeted(
    clip: Retargeted,
    robot: Robot,
    out: Path,
    stem: str,
    extra: Callable[[OutputSet], None] | None = None,
    *,
    plots: bool = True,
) -> OutputSet:
    """The five files of a retargeted clip (:data:`RETARGET_SUFFIXES`), written as one set.

    Args:
        clip: the retargeted clip.
        robot: its robot.
        out: the output folder.
        stem: the files' common name start, e.g. ``13_26_hoap``.
        extra: writes more files of the same set (the batch's job record), called after the five.
        plots: draw the two plots (``False``: the set has the npz, csv and report only).

    Returns:
        The set, in place (``files.final(suffix)`` are the paths).
    """
    from kinretarget.viz import plot_hand_paths, plot_joints

    # the files are one set: staged, put in place together, a manifest written last
    with OutputSet(out, stem) as files:
        clip.trajectory.save(files.path(".npz"))
        clip.trajectory.save(files.path(".csv"))
        clip.report.save_json(files.path("_report.json"))
        if plots:
            plot_hand_paths(clip.report, files.path("_hands.png"))
            plot_joints(clip.trajectory, robot, files.path("_joints.png"))
        if extra is not None:
            extra(files)
    return files


def execute_trajectory(
    trajectory: JointTrajectory,
    robot: Robot,
    stem: Path,
    *,
    mode: ControlMode,
    gui: bool = False,
    slow: bool = False,
    repair_inertia: bool = False,
) -> tuple[Execution, Retiming | None, OutputSet]:
    """Execute in PyBullet and write the execution report and plot (``<stem>_execution.json`` / ``.png``).

    Args:
        trajectory: the trajectory to execute.
        robot: its robot.
        stem: the output path without suffix (its folder and file-name start).
        mode: the joint control (``"position"`` or ``"pd"``).
        gui: show PyBullet's window.
        slow: retime the trajectory to the velocity and effort limits first (:func:`kinretarget.timing.retime`).
        repair_inertia: repair the links whose mass properties PyBullet would not simulate faithfully
            (:class:`~kinretarget.sim.Simulation`) instead of refusing the robot.

    Returns:
        The execution, the retiming (``slow`` only) and the output set written.
    """
    from kinretarget.sim import Simulation, controller_for, execute, plot_execution

    timing = None
    if slow:
        from kinretarget.timing import retime

        trajectory, timing = retime(trajectory, robot)
    with Simulation(robot, base="fixed", self_collision=True, gui=gui, repair_inertia=repair_inertia) as sim:
        controller = controller_for(mode, sim)
        execution = execute(sim, trajectory, controller)
    with OutputSet(stem.parent, f"{stem.name}_execution") as files:
        execution.save_json(files.path(".json"))
        plot_execution(execution, files.path(".png"))
    return execution, timing, files
