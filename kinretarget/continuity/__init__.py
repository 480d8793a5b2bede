"""Continuity: frames that make a motion, planned with lookahead where frame-by-frame selection jumps.

:meth:`kinretarget.poses.PoseSelector.track` picks each frame's pose from the previous one. Every pose is
valid, but near a shoulder singularity, or where the demonstrator's elbow leads the arm into a limit, the
nearest valid pose of the next frame can be far away in joint space: the shoulder flips by 3 rad while the
hand path looks perfect (Unitree G1 waving both hands). Such a step is a **jump**: faster than a joint's
velocity limit at the clip's frame rate, larger than ``min_jump`` and more than ``hand_factor`` times
what the hand's own motion asks of the arm (so that a fast gesture, which only needs slowing, is not one).

:class:`ContinuityPlanner` repairs each jump with lookahead. Over a window of frames around it (``before``
and ``after`` [s]), ``tracks`` candidate poses per frame follow the wanted swivel (the demonstrator's
elbow, else the frame-by-frame one) at fixed offsets evenly around the elbow circle, each track solved
from its own previous pose (so it keeps its IK branch and its joints' turns), plus the frame-by-frame
pose itself. A shortest path over the candidates (dynamic programming, one stage per frame) picks one
pose per frame:

    cost = sum over steps of  mean_j r_j^2 + overspeed_weight * sum_j max(r_j - 1, 0)^2 (+ jump_weight if a jump)
         + sum over frames of deviation_weight * (swivel - wanted swivel)^2  (+ hold_weight if held)

with ``r_j = |dq_j| / (v_j dt)`` a joint's step as a share of its velocity limit ``v_j``; a step that is a
jump by :func:`arm_jumps` costs ``jump_weight`` more, so that a flip is never spread over several steps
that are each too fast. Candidates outside the joint limits or in self-collision (the selector's checker,
against the other arm's pose in that frame) are not nodes: validity is a hard constraint; a candidate
that is the frame-by-frame pose (to 1e-9 rad) is left to that pose's node. The path starts from the pose
before the window. It is first asked to end on the frame-by-frame pose of the window's last frame: where
that leaves no jump, nothing after the window changes. Otherwise it ends free, and frame-by-frame
selection resumes from its last pose until it meets the old trajectory again. The frame-by-frame pose is
a node of every frame, so the plan never costs more than what it replaces.

Planned frames carry :attr:`~kinretarget.status.PoseStatus.PLANNED`. A jump that no valid path avoids
stays, flagged :attr:`~kinretarget.status.PoseStatus.JUMPED` on the frame it enters: never a silent jump.
:func:`kinretarget.bridges.bridge_jumps` then makes each such jump a smooth, collision-free move from rest
to rest, and :func:`kinretarget.off_limits.keep_off_limits` keeps the joints off their position limits.

The parts: :mod:`~kinretarget.continuity.jumps` (what a jump is), :mod:`~kinretarget.continuity.candidates`
(a window's candidate poses), :mod:`~kinretarget.continuity.paths` (the shortest collision-free path over
them), :mod:`~kinretarget.continuity.kernels` (the compiled kernels of both) and
:mod:`~kinretarget.continuity.planner` (the planner, window by window).
"""

from __future__ import annotations

from kinretarget.continuity.jumps import arm_jumps
from kinretarget.continuity.planner import ContinuityPlanner, PlanReport

__all__ = [
    "ContinuityPlanner",
    "PlanReport",
    "arm_jumps",
]
