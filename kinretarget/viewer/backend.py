"""viser, the viewer's optional web back end, imported only when a viewer starts."""

from __future__ import annotations

import importlib
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING, Any

from kinretarget.errors import KinRetargetError, RobotModelError
from kinretarget.urdf.meshes import resolve_mesh, search_dirs

if TYPE_CHECKING:
    from kinretarget.robots import Robot

__all__ = ["HEADLESS_CHROMIUM_ARGS", "ViewerMissingError", "load_visual_urdf", "require_viser"]

INSTALL_HINT = "pip install 'kinretarget[view]'"
#: Chromium's flags for a headless page of the viewer on a machine without a GPU or an open network (the
#: tests and ``benchmarks/bench_viewer.py`` use them): no background connections (a closed network
#: refuses them), and SwiftShader to render WebGL in software
HEADLESS_CHROMIUM_ARGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--enable-unsafe-swiftshader",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
)


class ViewerMissingError(KinRetargetError, ImportError):
    """viser, the viewer's web back end, is not installed."""


def require_viser() -> ModuleType:
    """The ``viser`` module.

    Raises:
        ViewerMissingError: viser is not installed (the message says how to install it).
    """
    try:
        return importlib.import_module("viser")
    except ImportError as exc:
        raise ViewerMissingError(
            f"the viewer needs viser, which is not installed ({exc}); install the view extra: {INSTALL_HINT}"
        ) from exc


def load_visual_urdf(robot: Robot) -> Any:
    """The robot's URDF as a ``yourdfpy.URDF`` with its visual meshes loaded (``package://`` paths
    resolved the way the simulators resolve them).

    Raises:
        RobotModelError: the URDF or one of its meshes cannot be read.
    """
    import yourdfpy

    urdf_path = Path(robot.urdf_path)
    folders = search_dirs(urdf_path, robot.package_dirs)

    def resolve(fname: str) -> str:
        return str(resolve_mesh(fname, folders, urdf_path))

    try:
        return yourdfpy.URDF.load(str(urdf_path), filename_handler=resolve, load_meshes=True, build_scene_graph=True)
    except (ValueError, OSError, KeyError) as exc:  # yourdfpy's and trimesh's failures on a bad file
        raise RobotModelError(f"the viewer cannot load the meshes of {urdf_path}: {exc}") from exc
