"""What every command shares: a robot named on the command line, the arm table."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from kinretarget.errors import InvalidInputError
from kinretarget.robots import Robot, load_robot

__all__ = ["arm_table", "robot_from_arg"]


def robot_from_arg(name_or_spec: str) -> Robot:
    """A bundled robot by name, or a robot of the user's from its spec file (``.toml``, like ``robots/hoap.toml``:
    the URDF and which joints are the arms).

    Raises:
        UnknownNameError: no bundled robot has that name (the message lists them).
        InvalidInputError: a URDF without a spec (it does not say which joints are the arms).
        RobotSpecError, RobotModelError: the spec file or its URDF is wrong.
    """
    path = Path(name_or_spec)
    if path.suffix.lower() == ".toml":
        from kinretarget.specs import load_spec_file

        return Robot.from_spec(load_spec_file(path))
    if path.suffix.lower() == ".urdf":
        raise InvalidInputError(
            f"--robot {path}: a URDF alone does not say which joints are the arms; write a spec file beside it "
            "(see robots/hoap.toml: urdf, base, [arms.left] joints and wrist_frame, ...) and pass that, or "
            "build it in Python with kr.propose_arms and Robot.from_urdf"
        )
    return load_robot(name_or_spec)


def arm_table(robots: Sequence[Robot]) -> str:
    """One line per arm: joints, wrist frame, lengths [m], offsets, reach [m]."""
    header = (
        "robot",
        "arm",
        "joints (3 shoulder + elbow)",
        "wrist frame",
        "upper",
        "fore",
        "elbow off",
        "shoulder",
        "reach",
    )
    rows = []
    for robot in robots:
        for side, arm in robot.arms.items():
            rows.append(
                (
                    robot.name,
                    side,
                    ", ".join(arm.joint_names),
                    arm.wrist_frame,
                    f"{arm.upper_arm_length:.3f}",
                    f"{arm.forearm_length:.3f}",
                    f"{arm.elbow_offset * 1000:.1f} mm",
                    "spherical" if arm.spherical else f"{arm.shoulder_offset * 1000:.1f} mm",
                    f"{arm.reach[1]:.3f}",
                )
            )
    widths = [max(len(r[i]) for r in [header, *rows]) for i in range(len(header))]
    right = {4, 5, 6, 7, 8}

    def line(cells: Sequence[str]) -> str:
        return "  ".join(
            c.rjust(w) if i in right else c.ljust(w) for i, (c, w) in enumerate(zip(cells, widths, strict=True))
        )

    return "\n".join([line(header), "-" * (sum(widths) + 2 * (len(widths) - 1)), *(line(r) for r in rows)])
