"""Build the reachable grids of every bundled robot pair and write them to ``grids/prebuilt``.

Run ``python grids/make_prebuilt.py`` after anything a grid depends on changed (a robot's URDF or spec, a
pair file, the collision checker, the build: ``BUILD_VERSION``): ``tests/test_grids.py`` fails while a
bundled pair's grid is missing from ``prebuilt/``. The keys do not change with the file layout
(``FILE_VERSION``): after a layout change, delete ``prebuilt/*.npz`` and run this again. Grids come from the
user cache when there (a rerun takes seconds) and are written without their witness poses (the cells, 5-10
kB a grid); files of keys no pair uses any more are removed. ``--check`` only lists what is missing or stale
and exits 1 if anything is.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

from kinretarget.grids.cache import _save, grid_key, reach_grid, shipped_path
from kinretarget.grids.spec import GridSpec, bundled_pairs
from kinretarget.robots import load_robot


def wanted() -> dict[Path, tuple[str, str, GridSpec]]:
    """The shipped file of every grid a bundled pair's retargeter loads: path -> (robot, side, spec)."""
    out: dict[Path, tuple[str, str, GridSpec]] = {}
    for pair in bundled_pairs().values():
        demonstrator, imitator = load_robot(pair.demonstrator), load_robot(pair.imitator)
        for side in sorted(set(demonstrator.arms) & set(imitator.arms)):
            for robot, spec in ((demonstrator, pair.demonstrator_grid), (imitator, pair.imitator_grid)):
                path = shipped_path(robot.name, side, grid_key(robot, side, spec))
                if path is None:
                    raise SystemExit("the package ships no grids folder")
                out[path] = (robot.name, side, spec)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="only report missing and stale files")
    args = parser.parse_args(argv)
    files = wanted()
    folder = next(iter(files)).parent
    stale = sorted(p for p in folder.glob("*.npz") if p not in files)
    missing = sorted(p for p in files if not p.is_file())
    if args.check:
        for p in missing:
            print(f"missing {p.name}")
        for p in stale:
            print(f"stale   {p.name}")
        return 1 if missing or stale else 0
    folder.mkdir(exist_ok=True)
    for path in missing:
        name, side, spec = files[path]
        grid = reach_grid(load_robot(name), side, spec, shipped=False)
        _save(replace(grid, witness=None), path)
        print(f"wrote {path.name} ({path.stat().st_size / 1e3:.0f} kB)")
    for p in stale:
        p.unlink()
        print(f"removed {p.name}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
