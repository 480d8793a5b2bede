"""The viser scene nodes of a :class:`~kinretarget.viewer.model.SceneModel`: created once, updated per frame.

Nothing here decides what a frame shows (the scene model does); these classes only put it on viser
handles: the robots' URDF meshes (the cached scene of :mod:`kinretarget.viewer.meshes`, in the node tree
``viser.extras.ViserUrdf`` makes, under a root frame at the robot's base) with their arms drawn over them in
the colour of their status badge, the skeleton as points and bones, the hand paths, the ground.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pinocchio as pin

from kinretarget.viewer.backend import load_visual_urdf
from kinretarget.viewer.meshes import VisualMesh, visual_scene
from kinretarget.viewer.model import SceneModel, Skeleton, Track, TrackFrame

__all__ = [
    "RobotNodes",
    "SkeletonNodes",
    "add_ground",
    "add_paths",
    "arm_segments",
    "configuration_table",
    "joint_frame_poses",
    "urdf_link_pairs",
]

_ROBOT_PATH_COLOURS = {"left": (30, 110, 230), "right": (0, 180, 200)}
_DEMO_PATH_COLOURS = {"left": (200, 80, 160), "right": (240, 130, 90)}
_SKELETON_COLOUR = (70, 70, 70)
_GHOST_COLOUR = (0.9, 0.25, 0.2, 0.45)  # RGBA 0-1: the executed robot, over the planned one
_MAX_PATH_SEGMENTS = 1500  # a longer path is drawn every few frames: the shape stays, the message is small


def configuration_table(track: Track, joint_names: list[str]) -> np.ndarray:
    """The URDF configuration of every frame ``(T, len(joint_names))`` [rad], in viser's joint order.

    A URDF joint the trajectory does not move takes the robot's neutral value (0 if Pinocchio does not
    model it as a 1-dof joint).
    """
    traj, model = track.trajectory, track.robot.model
    out = np.zeros((traj.n_frames, len(joint_names)))
    for c, name in enumerate(joint_names):
        if name in traj.joint_names:
            out[:, c] = traj.positions[:, traj.joint_names.index(name)]
        elif model.existJointName(name) and model.joints[model.getJointId(name)].nq == 1:
            out[:, c] = track.robot.q_neutral[model.joints[model.getJointId(name)].idx_q]
    return out


def _wxyz(T: pin.SE3) -> np.ndarray:
    """The rotation of ``T`` as a quaternion, w first (viser's order)."""
    out: np.ndarray = pin.Quaternion(T.rotation).coeffs()[[3, 0, 1, 2]]
    return out


def urdf_link_pairs(model: pin.Model, urdf: Any) -> list[tuple[int, int]]:
    """Per URDF joint (yourdfpy's ``joint_map`` order, viser's), the Pinocchio frames of its parent and
    child links."""
    return [(model.getFrameId(j.parent), model.getFrameId(j.child)) for j in urdf.joint_map.values()]


def joint_frame_poses(model: pin.Model, data: pin.Data, links: list[tuple[int, int]], q: np.ndarray) -> np.ndarray:
    """Per ``(parent, child)`` link pair, the child's pose in its parent at ``q``: ``(J, 7)``, a quaternion
    (w first) then a translation [m]."""
    pin.framesForwardKinematics(model, data, q)
    poses = np.empty((len(links), 7))
    for row, (parent, child) in enumerate(links):
        T = data.oMf[parent].actInv(data.oMf[child])
        poses[row, :4], poses[row, 4:] = _wxyz(T), T.translation
    return poses


def arm_segments(frame: TrackFrame) -> tuple[np.ndarray, np.ndarray]:
    """The arms of one track frame as line segments ``(2 per arm, 2, 3)`` [m] and their RGB colours."""
    points, colours = [], []
    for side, p in frame.arm_points.items():
        points += [(p[0], p[1]), (p[1], p[2])]
        colours += [(frame.badges[side].colour,) * 2] * 2
    return np.array(points, dtype=np.float32), np.array(colours, dtype=np.uint8)


def _badge_text(frame: TrackFrame) -> str:
    return f"{frame.label}: " + " | ".join(f"{side} {b.text}" for side, b in frame.badges.items())


class RobotNodes:
    """One track's robot: its URDF meshes under a root frame placed at the robot's base (at the track's
    offset), its arms and its badge.

    Attributes:
        track: the track shown.
        visual: the robot's meshes and link tree (:func:`~kinretarget.viewer.meshes.visual_scene`).
        root: the root frame's handle: the URDF's root link in the scene, moved with a floating base.
        frames: per URDF joint (``visual``'s order), the handle of its child link's frame, posed in its
            parent link's frame.
        shown: the URDF configuration last pushed [rad] (the server-side state the tests read).
    """

    def __init__(self, server: Any, track: Track, index: int, *, ghost: bool = False) -> None:
        name = f"/{'executed' if ghost else 'robot'}_{index}"
        self.track = track
        self.visual = visual_scene(track.robot)
        model = track.robot.model
        self._data = model.createData()
        root_link = self.visual.root_link
        self._root_id = model.getFrameId(root_link) if model.existFrame(root_link) else None
        self._root_last: np.ndarray | None = None
        wxyz, position = self._root_pose(track.Q[0])
        self.root = server.scene.add_frame(name, show_axes=False, position=position, wxyz=wxyz)
        server.scene.add_frame(f"{name}/visual", show_axes=False)
        self.frames = [server.scene.add_frame(f"{name}/visual/{node}", show_axes=False) for node in self.visual.nodes]
        for mesh in self.visual.meshes:
            _add_mesh(server, f"{name}/visual/{mesh.node}", mesh, _GHOST_COLOUR if ghost else None)
        self.table = configuration_table(track, list(self.visual.actuated))
        # each joint frame is a URDF child link relative to its parent link: Pinocchio has both links as
        # frames, and its forward kinematics is ~100 x faster than yourdfpy's plus viser's setters
        links = list(zip(self.visual.parents, self.visual.children, strict=True))
        fast = all(model.existFrame(p) and model.existFrame(c) for p, c in links)
        self._links = [(model.getFrameId(p), model.getFrameId(c)) for p, c in links] if fast else None
        self._urdf: Any = None  # yourdfpy's model, loaded only where Pinocchio lacks a link (never, for a URDF)
        self._last: np.ndarray | None = None
        self.shown: np.ndarray | None = None
        self.badge: Any = None
        self.arms: Any = None
        if ghost:  # the plan's badge and arm colours say it all
            return
        self._arm = max(a.upper_arm_length + a.forearm_length for a in track.robot.arms.values())
        self.badge = server.scene.add_label(f"/badge_{index}", "", position=self._badge_at(0), anchor="bottom-center")
        points, colours = np.zeros((4, 2, 3), np.float32), np.zeros((4, 2, 3), np.uint8)
        self.arms = server.scene.add_line_segments(f"/arms_{index}", points, colours, thickness=0.22 * self._arm)

    def _root_pose(self, q: np.ndarray, *, placed: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """The root link's pose in the scene at ``q``: a quaternion (w first) and a position [m] (the
        floating base's pose, or the robot's mounting for a fixed base, moved by the track's offset);
        ``placed``: the frames of ``self._data`` are already at ``q``."""
        if self._root_id is None:
            return _wxyz(self.track.robot.T_world_model), self.track.offset
        if not placed:
            pin.framesForwardKinematics(self.track.robot.model, self._data, q)
        T = self._data.oMf[self._root_id]
        return _wxyz(T), T.translation + self.track.offset

    def _badge_at(self, frame: int) -> tuple[float, float, float]:
        """Where the badge stands in ``frame`` [m]: above the robot's base, 0.8 arm lengths above a shoulder."""
        shoulder_z = float(self.track.arm_points[next(iter(self.track.arm_points))][frame, 0, 2])
        x, y = (self.track.offset if self.track.trajectory.base is None else self.root.position)[:2]
        return (float(x), float(y), shoulder_z + 0.8 * self._arm)

    def _set_poses(self, q: np.ndarray, cfg: np.ndarray) -> None:
        """Set the root and the joint frames whose pose changed since the last frame (the legs of a
        trajectory that moves the arms stay as they are)."""
        if self._links is not None:
            poses = joint_frame_poses(self.track.robot.model, self._data, self._links, q)
        else:
            poses = self._urdf_poses(cfg)
        wxyz, position = self._root_pose(q, placed=self._links is not None)
        root = np.r_[wxyz, position]
        if self._root_last is None or np.abs(root - self._root_last).max() > 1e-12:
            self.root.wxyz, self.root.position = wxyz, position
            self._root_last = root
        last = self._last
        changed = np.arange(len(poses)) if last is None else np.flatnonzero(np.abs(poses - last).max(axis=1) > 1e-9)
        for k in changed.tolist():
            handle = self.frames[k]
            handle.wxyz, handle.position = poses[k, :4], poses[k, 4:]
        self._last = poses

    def _urdf_poses(self, cfg: np.ndarray) -> np.ndarray:
        """The joint frames' poses ``(J, 7)`` by yourdfpy (a link Pinocchio does not have as a frame)."""
        if self._urdf is None:
            self._urdf = load_visual_urdf(self.track.robot)
        self._urdf.update_cfg(cfg)
        poses = np.empty((len(self.frames), 7))
        for row, (parent, child) in enumerate(zip(self.visual.parents, self.visual.children, strict=True)):
            T = self._urdf.get_transform(child, parent)
            poses[row, :4], poses[row, 4:] = pin.Quaternion(T[:3, :3]).coeffs()[[3, 0, 1, 2]], T[:3, 3]
        return poses

    def pose(self, frame: int) -> None:
        """Move the meshes to the track's ``frame``."""
        self.shown = self.table[frame]
        self._set_poses(self.track.Q[frame], self.shown)

    def show(self, frame: TrackFrame) -> None:
        """Put the track's ``frame`` on the nodes: the meshes, the arms in their badge colours, the badge."""
        self.pose(frame.frame)
        if self.arms is None:
            return
        points, colours = arm_segments(frame)
        self.arms.points, self.arms.colors = points, colours
        self.badge.text = _badge_text(frame)
        if self.track.trajectory.base is not None:  # the badge walks with the robot
            self.badge.position = self._badge_at(frame.frame)


def _add_mesh(server: Any, name: str, mesh: VisualMesh, colour: tuple[float, float, float, float] | None) -> Any:
    """One visual mesh: its GLB (its own colours), or one see-through colour (RGBA 0-1) over it."""
    if colour is None:
        return server.scene.add_glb(name, mesh.glb)
    return server.scene.add_mesh_simple(name, mesh.vertices, mesh.faces, color=colour[:3], opacity=colour[3])


class SkeletonNodes:
    """The demonstrator: keypoints as points, bones as line segments."""

    def __init__(self, server: Any, skeleton: Skeleton) -> None:
        self.skeleton = skeleton
        size = 0.08 * _arm_scale(skeleton)
        self.points = server.scene.add_point_cloud(
            "/skeleton/keypoints",
            skeleton.points[0].astype(np.float32),
            _SKELETON_COLOUR,
            point_size=size,
            point_shape="circle",
        )
        self.bones = server.scene.add_line_segments(
            "/skeleton/bones", skeleton.segments(0).astype(np.float32), _SKELETON_COLOUR, thickness=0.3 * size
        )

    def show(self, frame: int) -> None:
        """Put demonstration frame ``frame`` on the nodes."""
        self.points.points = self.skeleton.points[frame].astype(np.float32)
        self.bones.points = self.skeleton.segments(frame).astype(np.float32)


def _arm_scale(skeleton: Skeleton) -> float:
    """The skeleton's scaled arm length [m] (shoulder to wrist, median), to size its points."""
    names = skeleton.names
    p = skeleton.points
    shoulder, wrist = p[:, names.index("left_shoulder")], p[:, names.index("left_wrist")]
    return float(np.median(np.linalg.norm(wrist - shoulder, axis=1)))


def _polyline(path: np.ndarray) -> np.ndarray:
    """A path ``(T, 3)`` as line segments ``(N, 2, 3)``, every few frames for a long path."""
    step = max(1, int(np.ceil((path.shape[0] - 1) / _MAX_PATH_SEGMENTS)))
    p = path[::step]
    return np.stack([p[:-1], p[1:]], axis=1).astype(np.float32)


def add_paths(server: Any, scene: SceneModel) -> None:
    """The robots' and the demonstrator's wrist paths as thin lines."""
    for i, track in enumerate(scene.tracks):
        for side, path in track.wrist_paths().items():
            colour = _ROBOT_PATH_COLOURS.get(side, (120, 120, 120))
            server.scene.add_line_segments(f"/paths/robot_{i}_{side}", _polyline(path), colour, thickness=0.004)
    if scene.skeleton is not None:
        for side, path in scene.skeleton.wrist_paths().items():
            server.scene.add_line_segments(
                f"/paths/demonstrator_{side}", _polyline(path), _DEMO_PATH_COLOURS[side], thickness=0.004
            )


def scene_extent(scene: SceneModel) -> tuple[np.ndarray, float]:
    """The centre of the scene's bodies ``(3,)`` [m] and its half width [m], for the ground and camera: every
    robot's base over the whole clip (a floating base walks) and the skeleton's first keypoint in frame 0."""
    xy = [t.offset[None, :2] for t in scene.tracks]
    xy += [t.offset[None, :2] + t.trajectory.base[:, :2] for t in scene.tracks if t.trajectory.base is not None]
    if scene.skeleton is not None:
        xy.append(scene.skeleton.points[:1, 0, :2])
    points = np.concatenate(xy)
    low, high = points.min(axis=0), points.max(axis=0)
    arm = max(a.upper_arm_length + a.forearm_length for t in scene.tracks for a in t.robot.arms.values())
    return np.array([0.5 * (low[0] + high[0]), 0.5 * (low[1] + high[1]), 0.0]), 0.5 * float(
        (high - low).max()
    ) + 2.0 * arm


def add_ground(server: Any, scene: SceneModel) -> None:
    """The ground grid under the bodies, and the initial camera: in front, a little above, all in view."""
    centre, half = scene_extent(scene)
    size = 2.0 * half
    position = (float(centre[0]), float(centre[1]), scene.ground_z)
    server.scene.add_grid(
        "/ground", width=size, height=size, plane="xy", position=position, cell_size=size / 20.0, section_size=size / 4
    )
    # the control panel covers the right of the page: the bodies are framed left of the middle (+y is right)
    look_at = centre + np.array([0.0, 0.3 * half, 0.5 * scene.ground_z])
    server.initial_camera.look_at = tuple(look_at)
    server.initial_camera.position = tuple(look_at + np.array([2.0 * half, 0.3 * half, 0.7 * half]))
