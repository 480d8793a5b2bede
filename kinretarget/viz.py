"""Plots (matplotlib, Agg): the demonstrator's and the robot's hand paths side by side (003 Fig. 7), and a
trajectory's joint angles over time with their position limits, the steps too fast for the robot and the
frames the pose selector flagged (:func:`plot_joints`).

Every writer saves to a temporary file in the target folder and renames it, so a figure on disk is
never half-written.
"""

from __future__ import annotations

import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from kinretarget.atomic import atomic_write
from kinretarget.errors import InvalidInputError, UnknownNameError
from kinretarget.status import PoseStatus

if TYPE_CHECKING:
    from matplotlib.artist import Artist
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from kinretarget.retarget import RetargetReport
    from kinretarget.robots import Robot
    from kinretarget.trajectory import JointTrajectory

__all__ = ["over_limit_steps", "plot_hand_paths", "plot_joints", "save_figure"]

_COLOURS = {"left": "tab:blue", "right": "tab:red"}


def save_figure(fig: Figure, path: str | Path, dpi: int = 110) -> Path:
    """Save ``fig`` as PNG atomically (parent folders made); a figure pyplot manages is closed after.

    kinretarget's own figures are :class:`~matplotlib.figure.Figure` objects on an Agg canvas, outside
    pyplot: drawing them changes no process-wide state (no backend is selected, no figure is registered).
    """
    try:
        return atomic_write(path, lambda f: fig.savefig(f, format="png", dpi=dpi), make_parents=True)
    finally:
        pyplot = sys.modules.get("matplotlib.pyplot")
        if pyplot is not None:
            pyplot.close(fig)


def plot_hand_paths(report: RetargetReport, path: str | Path) -> Path:
    """Demonstrator (scaled to the human model) and robot wrist paths relative to their shoulders.

    Two rows (demonstrator, robot) and two views (frontal y-z, sagittal x-z), both arms, in metres;
    frames where an arm held its pose are marked.

    Returns:
        The PNG written.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(9, 8))
    FigureCanvasAgg(fig)
    axes = fig.subplots(2, 2)
    rows = [(f"demonstrator ({report.demonstrator} model)", report.p_demonstrator), (report.robot, report.p_robot)]
    for r, (title, paths) in enumerate(rows):
        for side in report.arms:
            p = paths[side]
            held = report.status[side] & int(PoseStatus.HELD) != 0
            for c, (i, j, label) in enumerate([(1, 2, "frontal: y left [m]"), (0, 2, "sagittal: x forward [m]")]):
                ax = axes[r, c]
                ax.plot(p[:, i], p[:, j], color=_COLOURS.get(side, "k"), lw=1.0, label=f"{side} wrist")
                if r == 1 and held.any():
                    ax.plot(p[held, i], p[held, j], "x", color="k", ms=3, label=f"{side} held")
                ax.set_xlabel(label)
                ax.set_aspect("equal", adjustable="datalim")
                ax.grid(True, lw=0.3)
        axes[r, 0].set_ylabel(f"{title}\nz up [m]")
    axes[0, 0].legend(loc="best", fontsize=7)
    axes[1, 0].legend(loc="best", fontsize=7)
    inside = report.share("inside")
    fig.suptitle(
        f"{Path(report.source).name} -> {report.robot} ({report.mapping.upper()}): "
        f"{inside:.1%} of frames inside the reachable space, {report.share('held'):.1%} held",
        fontsize=10,
    )
    fig.tight_layout()
    return save_figure(fig, path)


#: A step is too fast when its speed exceeds the limit by more than this fraction (as in
#: :meth:`kinretarget.trajectory.JointSteps.above`), so that a step
#: :meth:`~kinretarget.trajectory.JointTrajectory.retimed_to_limits` slowed to exactly the limit is not
#: flagged for a rounding error.
_SPEED_SLACK = 1e-9
#: Status flags that mark frames in :func:`plot_joints` (the frames whose pose is not the plain IK answer
#: to the frame's target, where a joint may flip): flag name, colour, legend label.
_FLAG_STYLES = (
    ("ALTERNATIVE", "tab:orange", "alternative swivel"),
    ("HELD", "0.45", "held"),
    ("JUMPED", "tab:purple", "jump no plan avoided"),
    ("DETOUR", "tab:green", "detour"),
    ("PLANNED", "tab:cyan", "planned with lookahead"),
)


def _columns(trajectory: JointTrajectory, names: Sequence[str]) -> np.ndarray:
    """Columns of ``names`` in ``trajectory.joint_names`` (repeats dropped), in the order given."""
    cols: list[int] = []
    for name in names:
        if name not in trajectory.joint_names:
            raise UnknownNameError("joint", name, trajectory.joint_names, hint=f"trajectory of {trajectory.robot!r}")
        c = trajectory.joint_names.index(name)
        if c not in cols:
            cols.append(c)
    return np.array(cols, dtype=np.intp)


def over_limit_steps(
    trajectory: JointTrajectory, robot: Robot, joints: Sequence[str] | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """The steps in which a joint moves faster than its velocity limit (the URDF's ``model.velocityLimit``).

    The step that arrives at frame ``f`` goes from frame ``f - 1`` to ``f``; its speed is
    ``|q[f] - q[f - 1]| / (t[f] - t[f - 1])``, against :meth:`kinretarget.robots.Robot.velocity_limits`
    (which stands in for a limit the URDF lacks), as in
    :meth:`~kinretarget.trajectory.JointTrajectory.steps`: the frames returned are the ends of the steps
    whose ratio is above 1 there (positions as stored, so a continuous joint crossing ±π counts as a turn).

    Args:
        trajectory: the joint trajectory.
        robot: the robot it was made for (its limits).
        joints: the joints to check (default: all the trajectory's).

    Returns:
        ``frames (m,)``: the frame each too-fast step arrives at (1 to ``T - 1``), and ``columns (m,)``: the
        joint's column in ``trajectory.joint_names``; one entry per too-fast joint and step, sorted by frame,
        then column. Both empty (``intp``) when every step is within the limits.

    Raises:
        InvalidInputError: the trajectory is for another robot.
        UnknownNameError: ``joints`` names a joint the trajectory does not have, or the trajectory a joint
            the robot does not have.
    """
    trajectory.check_robot(robot)
    cols = np.arange(len(trajectory.joint_names), dtype=np.intp) if joints is None else _columns(trajectory, joints)
    none = np.zeros(0, dtype=np.intp)
    if trajectory.n_frames < 2 or cols.size == 0:
        return none, none.copy()
    limits = robot.velocity_limits([trajectory.joint_names[c] for c in cols])
    ratio = np.abs(np.diff(trajectory.positions[:, cols], axis=0)) / (np.diff(trajectory.time)[:, None] * limits)
    step, k = np.nonzero(ratio > 1.0 + _SPEED_SLACK)
    frames, columns = (step + 1).astype(np.intp), cols[k]
    order = np.lexsort((columns, frames))
    return frames[order], columns[order]


def _joint_groups(
    trajectory: JointTrajectory, robot: Robot, joints: Sequence[str] | Mapping[str, Sequence[str]] | None
) -> list[tuple[str, list[str], list[str]]]:
    """The panels of :func:`plot_joints`: ``(title, joint names, arms whose status shades the panel)``."""

    def shading(names: Sequence[str]) -> list[str]:
        return [
            side
            for side, arm in robot.arms.items()
            if side in trajectory.arms and any(n in arm.joint_names for n in names)
        ]

    groups: list[tuple[str, list[str]]] = []
    if joints is None:
        sides = [s for s in trajectory.arms if s in robot.arms] if trajectory.arms else list(robot.arms)
        for side in sides:
            names = [n for n in robot.arms[side].joint_names if n in trajectory.joint_names]
            if names:
                groups.append((f"{side} arm", names))
        if not groups:
            raise InvalidInputError(
                f"the trajectory of {trajectory.robot!r} has none of the robot's arm joints; pass joints=[...] "
                f"(its joints: {', '.join(trajectory.joint_names[:20])})"
            )
    elif isinstance(joints, Mapping):
        for title, given in joints.items():
            members = [given] if isinstance(given, str) else list(given)
            if not members:
                raise InvalidInputError(f"joint group {title!r} is empty; give it at least one joint name")
            groups.append((str(title), [trajectory.joint_names[c] for c in _columns(trajectory, members)]))
    else:
        chosen = [joints] if isinstance(joints, str) else list(joints)
        if not chosen:
            raise InvalidInputError("joints is empty; give at least one joint name (or None for the arm joints)")
        chosen = [trajectory.joint_names[c] for c in _columns(trajectory, chosen)]
        rest = list(chosen)
        for side, arm in robot.arms.items():
            names = [n for n in chosen if n in arm.joint_names]
            if names:
                groups.append((f"{side} arm", names))
                rest = [n for n in rest if n not in names]
        if rest:
            groups.append(("other joints", rest))
    if not groups:
        raise InvalidInputError("joints has no group; give at least one joint name (or None for the arm joints)")
    return [(title, names, shading(names)) for title, names in groups]


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """``[start, stop)`` index ranges of the runs of True in a 1-D mask."""
    padded = np.concatenate([[False], mask, [False]])
    edges = np.flatnonzero(np.diff(padded.astype(np.int8)))
    return list(zip(edges[0::2].tolist(), edges[1::2].tolist(), strict=True))


def _frame_edges(t: np.ndarray) -> np.ndarray:
    """``(T + 1,)`` boundaries of the frames' time spans: half-way between stamps, half a step out at the ends."""
    if t.size == 1:
        return np.array([t[0] - 0.005, t[0] + 0.005])
    mid = 0.5 * (t[:-1] + t[1:])
    return np.concatenate([[t[0] - (mid[0] - t[0])], mid, [t[-1] + (t[-1] - mid[-1])]])


def plot_joints(
    trajectory: JointTrajectory,
    robot: Robot,
    path: str | Path,
    joints: Sequence[str] | Mapping[str, Sequence[str]] | None = None,
) -> Path:
    """Joint angles over time, with what makes them fail on the robot; a PNG written atomically.

    One panel per arm (or per group of joints): each joint's angle [rad] (m for a prismatic joint) over
    time [s] in its own colour, its position limits as dashed lines in the same colour, and red rings on
    the frames reached faster than the joint's velocity limit (:func:`over_limit_steps`). Frames whose
    arm status (:class:`kinretarget.status.PoseStatus`) says ``ALTERNATIVE``, ``HELD``, ``JUMPED``,
    ``DETOUR`` or ``PLANNED`` are shaded lightly, one colour per flag, in the panels of that arm's joints.

    Args:
        trajectory: the joint trajectory.
        robot: the robot it was made for (limits, arms).
        path: the PNG to write (parent folders are made).
        joints: ``None``: the joints of ``robot.arms[side].joint_names`` for the trajectory's arms (all the
            robot's arms when the trajectory names none), one panel per arm; a list of names: those joints,
            one panel per arm they belong to plus ``"other joints"``; a mapping title -> names: one panel per
            entry.

    Returns:
        The PNG written.

    Raises:
        InvalidInputError: the trajectory is for another robot, or a group is empty.
        UnknownNameError: a joint name the trajectory does not have (the message lists the valid ones).
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    trajectory.check_robot(robot)
    groups = _joint_groups(trajectory, robot, joints)
    plotted = [n for _, names, _ in groups for n in names]
    fast_frames, fast_cols = over_limit_steps(trajectory, robot, plotted)
    t = trajectory.time
    edges = _frame_edges(t)

    fig = Figure(figsize=(11.0, 0.6 + 2.8 * len(groups)), layout="constrained")
    FigureCanvasAgg(fig)
    axes: list[Axes] = []
    for title, names, sides in groups:
        ax = fig.add_subplot(len(groups), 1, len(axes) + 1, sharex=axes[0] if axes else None)
        axes.append(ax)
        handles = _joint_lines(ax, trajectory, robot, names, fast_frames, fast_cols)
        handles += _flag_shading(ax, trajectory, sides, edges)
        ax.set_title(title, fontsize=9, loc="left")
        ax.set_ylabel("angle [rad]", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(True, lw=0.3)
        ax.legend(handles=handles, fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    axes[-1].set_xlabel("time [s]")
    steps = np.unique(fast_frames).size
    fig.suptitle(
        f"{trajectory.robot}: {trajectory.n_frames} frames, {float(t[-1] - t[0]):.2f} s; "
        f"{steps} step{'s' if steps != 1 else ''} faster than a joint's velocity limit",
        fontsize=10,
    )
    return save_figure(fig, path)


def _joint_lines(
    ax: Axes,
    trajectory: JointTrajectory,
    robot: Robot,
    names: Sequence[str],
    fast_frames: np.ndarray,
    fast_cols: np.ndarray,
) -> list[Artist]:
    """Draw the joints ``names`` of one panel: each angle over time in its own colour, its position limits
    dashed, red rings on the frames reached too fast (``fast_frames``, ``fast_cols`` of
    :func:`over_limit_steps`). Returns the legend's handles."""
    from matplotlib.lines import Line2D

    model = robot.model
    t, P = trajectory.time, trajectory.positions
    handles: list[Artist] = []
    for k, name in enumerate(names):
        colour = f"C{k % 10}"
        c = trajectory.joint_names.index(name)
        (line,) = ax.plot(t, P[:, c], color=colour, lw=1.1, label=name)
        handles.append(line)
        jm = model.joints[robot.joint_id(name)]
        if jm.nq == 1:  # a continuous joint (cos, sin) has no position limits
            for limit in (model.lowerPositionLimit[jm.idx_q], model.upperPositionLimit[jm.idx_q]):
                if np.isfinite(limit) and abs(limit) < 1e6:
                    ax.axhline(float(limit), color=colour, ls="--", lw=0.8, alpha=0.8)
        fast = fast_frames[fast_cols == c]
        if fast.size:
            ax.plot(t[fast], P[fast, c], "o", ms=5, mfc="none", mec="red", mew=1.2, zorder=5)
    handles.append(Line2D([], [], color="0.3", ls="--", lw=0.8, label="position limits"))
    n_fast = int(np.isin(fast_cols, [trajectory.joint_names.index(n) for n in names]).sum())
    if n_fast:
        handles.append(
            Line2D([], [], ls="", marker="o", ms=5, mfc="none", mec="red", label=f"over velocity limit ({n_fast})")
        )
    return handles


def _flag_shading(ax: Axes, trajectory: JointTrajectory, sides: Sequence[str], edges: np.ndarray) -> list[Artist]:
    """Shade the frames whose status on the arms ``sides`` carries a flag of ``_FLAG_STYLES``, one colour per
    flag, between the frames' time ``edges`` [s]. Returns the legend's handles (a flag no frame has: none)."""
    from matplotlib.patches import Patch

    handles: list[Artist] = []
    for flag_name, colour, label in _FLAG_STYLES:
        flag = int(PoseStatus[flag_name])
        frames = 0
        for side in sides:
            mask = trajectory.arm_status(side) & flag != 0
            frames += int(mask.sum())
            for start, stop in _runs(mask):
                ax.axvspan(float(edges[start]), float(edges[stop]), color=colour, alpha=0.15, lw=0)
        if frames:
            handles.append(Patch(color=colour, alpha=0.3, label=f"{label} ({frames} frame{'s' if frames > 1 else ''})"))
    return handles


if TYPE_CHECKING:
    from kinretarget.body.balance import Balance


def plot_balance(balance: Balance, path: str | Path, *, time: np.ndarray | None = None, title: str = "") -> Path:
    """Static balance (:func:`kinretarget.body.balance.balance`) over time and on the ground; a PNG written
    atomically.

    Top: the margin [mm] of the CoM's ground projection in the support polygon (> 0 inside) over time, the
    stance phases shaded (left foot, right foot, both, none: a gap in the line). Bottom: the CoM's ground track
    (x, y) [m] and the support polygons of up to six frames spread over the supported ones, the frame of the
    least margin among them, each with its CoM point.

    Args:
        balance: the balance of a motion.
        path: the PNG to write (parent folders are made).
        time: ``(T,)`` the frames' times [s], non-decreasing (default: the frame index).
        title: the figure's title (default: the robot's name and the summary's numbers).

    Returns:
        The PNG written.

    Raises:
        InvalidInputError: ``time`` is not ``(T,)`` finite non-decreasing values.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.patches import Patch
    from matplotlib.patches import Polygon as PolygonPatch

    T = balance.n_frames
    t = np.arange(T, dtype=float) if time is None else np.asarray(time, dtype=float)
    if t.shape != (T,) or not np.isfinite(t).all() or bool((np.diff(t) < 0.0).any()):
        raise InvalidInputError(
            f"time must be ({T},) finite non-decreasing times [s], one per frame of the balance; got shape {t.shape}"
        )
    edges = _frame_edges(t)
    left, right = balance.support_feet[:, 0], balance.support_feet[:, 1]
    phases = [
        (left & right, "tab:purple", "both feet"),
        (left & ~right, _COLOURS["left"], "left foot"),
        (right & ~left, _COLOURS["right"], "right foot"),
        (~balance.supported, "0.6", "no foot"),
    ]
    fig = Figure(figsize=(10.0, 8.5), layout="constrained")
    FigureCanvasAgg(fig)
    ax_m, ax_xy = fig.subplots(2, 1, height_ratios=[1.0, 1.5])
    handles: list[Artist] = []
    for mask, colour, label in phases:
        for start, stop in _runs(mask):
            ax_m.axvspan(float(edges[start]), float(edges[stop]), color=colour, alpha=0.15, lw=0)
        if mask.any():
            handles.append(Patch(color=colour, alpha=0.3, label=f"{label} ({int(mask.sum())} frames)"))
    margin_mm = np.where(balance.supported, balance.margin * 1e3, np.nan)  # a gap where no foot is in stance
    (line,) = ax_m.plot(t, margin_mm, color="k", lw=1.0, label="margin")
    ax_m.axhline(0.0, color="0.3", ls="--", lw=0.8)
    ax_m.set_xlabel("time [s]" if time is not None else "frame")
    ax_m.set_ylabel("CoM margin in the support polygon [mm]", fontsize=8)
    ax_m.legend(handles=[line, *handles], fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    com = balance.p_world_com
    ax_xy.plot(com[:, 0], com[:, 1], color="k", lw=1.0, label="CoM ground track")
    supported = np.flatnonzero(balance.supported)
    picks = np.unique(supported[np.linspace(0, supported.size - 1, min(6, supported.size)).astype(int)])
    if picks.size:
        picks = np.union1d(picks, picks[[int(np.argmin(balance.margin[picks]))]])
    for f in picks.tolist():
        colour, poly = next(c for mask, c, _ in phases if mask[f]), balance.polygon(f)
        tag = "support polygons (time: margin)" if f == picks[0] else None
        ax_xy.add_patch(PolygonPatch(poly, closed=True, fc=colour, ec=colour, alpha=0.25, lw=1.0, label=tag))
        ax_xy.plot(com[f, 0], com[f, 1], "o", ms=4, color=colour)
        label = f"{t[f]:.3g}: {balance.margin[f] * 1e3:.0f} mm"
        ax_xy.annotate(label, com[f, :2], fontsize=6, xytext=(3, 3), textcoords="offset points")
    ax_xy.set(xlabel="x forward [m]", ylabel="y left [m]")
    ax_xy.set_aspect("equal", adjustable="datalim")
    ax_xy.grid(True, lw=0.3)
    ax_xy.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    s = balance.summary()
    fig.suptitle(
        title
        or f"{balance.robot or 'robot'}: {T} frames, {s['supported']:.0%} supported, {s['inside']:.0%} of them with "
        f"the CoM inside; margin min {s['min_margin'] * 1e3:.0f} mm, median {s['median_margin'] * 1e3:.0f} mm",
        fontsize=10,
    )
    return save_figure(fig, path)
