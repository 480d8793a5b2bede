"""The start time of ``kinretarget view TRAJECTORY.npz --no-block`` as a new process (issue 20: 3 s or less).

Each variant runs ``--runs`` times, the variants interleaved (round robin) so that the machine's load
falls on all of them alike; per variant the quietest run and the median, with the load average of the
runs, of two times: until the command prints the viewer's address (the server is up: what a user waits
for) and until the process has exited (``--no-block`` closes the viewer, then Python tears down numba,
Pinocchio and viser: 0.3-0.7 s more). The variants:

- ``view``: the command as shipped (``python -m kinretarget.cli view TRAJ --port 0 --no-block``);
- ``view, lazy CLI``: the same command with only the ``view`` command's module imported (what a lazy
  ``kinretarget.cli`` would give: it imports every command's module, and with them numba, today);
- ``view, empty mesh cache``: the first start for a robot (``$KINRETARGET_CACHE`` a new folder: the
  meshes are read with yourdfpy and trimesh, then cached);
- ``import kinretarget.cli`` and ``python -c pass``: the floors;
- ``--tree DIR``: the command run from another source tree (e.g. an older checkout), for a before/after;
- in this process, ``view(trajectory)`` started and closed ``--runs`` times (the first one imports viser).

``--bytecode`` keeps compiled bytecode in a private folder (``PYTHONPYCACHEPREFIX``; the first run of each
variant is not counted), as an installed package has it; without it, the environment's own setting holds
(``PYTHONDONTWRITEBYTECODE=1`` compiles every kinretarget module on every start).

Run: ``python benchmarks/bench_viewer_start.py [--runs 7] [--bytecode] [--tree DIR]``.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LAZY_CLI = """
import argparse, pathlib, sys, types
import kinretarget
cli = types.ModuleType("kinretarget.cli")  # the package without its __init__: no other command imported
cli.__path__ = [str(pathlib.Path(kinretarget.__file__).parent / "cli")]
sys.modules["kinretarget.cli"] = cli
from kinretarget.cli import view
parser = argparse.ArgumentParser(prog="kinretarget")
view.add_commands(parser.add_subparsers(dest="command", required=True))
args = parser.parse_args(sys.argv[1:])
sys.exit(args.func(args))
"""


def trajectory(folder: Path) -> Path:
    """The whole bundled clip (3,028 frames) retargeted onto hoap, saved (the benchmark of docs/viewer.md)."""
    import kinretarget as kr
    from kinretarget.io import bundled_clip, read_demonstration
    from kinretarget.retarget import Retargeter

    planned, _ = Retargeter(kr.load_robot("hoap")).retarget(read_demonstration(bundled_clip()))
    return planned.save(folder / "clip_hoap.npz")


def variants(path: Path, trees: list[Path]) -> dict[str, tuple[list[str], Path, dict[str, str]]]:
    """Per variant: the command, its working folder, the environment changes."""
    view = ["view", str(path), "--port", "0", "--no-block"]
    out = {
        "view": ([sys.executable, "-m", "kinretarget.cli", *view], ROOT, {}),
        "view, lazy CLI": ([sys.executable, "-c", LAZY_CLI, *view], ROOT, {}),
        "view, empty mesh cache": ([sys.executable, "-m", "kinretarget.cli", *view], ROOT, {"fresh_cache": "1"}),
        "import kinretarget.cli": ([sys.executable, "-c", "import kinretarget.cli"], ROOT, {}),
        "python -c pass": ([sys.executable, "-c", "pass"], ROOT, {}),
    }
    for tree in trees:
        out[f"view from {tree}"] = ([sys.executable, "-m", "kinretarget.cli", *view], tree, {})
    return out


def run(command: list[str], cwd: Path, env: dict[str, str], scratch: Path) -> tuple[float, float]:
    """One run: the wall time [s] from the process's start to the address printed (the server is up, what
    a user waits for; the exit time for a command that prints none), and to its exit (after the viewer is
    closed and the interpreter has torn down its modules)."""
    environ = dict(os.environ, PYTHONUNBUFFERED="1")  # each line as it is printed
    if env.get("fresh_cache"):  # no cached meshes; the compiled kernels stay where they are
        from kinretarget.jit import kernel_cache_dir

        environ.setdefault("NUMBA_CACHE_DIR", str(kernel_cache_dir()))
        environ["KINRETARGET_CACHE"] = tempfile.mkdtemp(dir=scratch)
    if env.get("bytecode"):
        environ.pop("PYTHONDONTWRITEBYTECODE", None)
        environ["PYTHONPYCACHEPREFIX"] = str(scratch / "pycache")
    t0 = time.perf_counter()
    ready = None
    with subprocess.Popen(command, cwd=cwd, env=environ, stdout=subprocess.PIPE, text=True) as child:
        assert child.stdout is not None
        for line in child.stdout:
            if ready is None and line.startswith("open http"):
                ready = time.perf_counter() - t0
    total = time.perf_counter() - t0
    if child.returncode != 0:
        raise RuntimeError(f"{' '.join(command[:4])} ... failed with code {child.returncode}")
    return (total if ready is None else ready), total


def in_process(path: Path, runs: int) -> list[float]:
    """The start times [s] of ``view(trajectory)`` in this process (robot, meshes, server), closed each time."""
    from kinretarget.trajectory import JointTrajectory
    from kinretarget.viewer import ViewerSettings, view

    out = []
    for _ in range(runs):
        t0 = time.perf_counter()
        view(JointTrajectory.load(path), settings=ViewerSettings(port=0)).close()
        out.append(time.perf_counter() - t0)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runs", type=int, default=7, help="runs per variant")
    parser.add_argument("--bytecode", action="store_true", help="keep compiled bytecode (as an installed package)")
    parser.add_argument("--tree", action="append", type=Path, default=[], help="another source tree to compare")
    parser.add_argument("--trajectory", type=Path, default=None, help="the trajectory (default: made here)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as folder:
        scratch = Path(folder)
        path = args.trajectory or trajectory(scratch)
        table = variants(path, args.tree)
        extra = {"bytecode": "1"} if args.bytecode else {}
        times: dict[str, list[tuple[float, float]]] = {name: [] for name in table}
        loads: list[float] = []
        if args.bytecode:  # compile once per tree, not counted
            for command, cwd, env in table.values():
                run(command, cwd, {**env, **extra}, scratch)
        for _ in range(args.runs):
            for name, (command, cwd, env) in table.items():
                loads.append(os.getloadavg()[0])
                times[name].append(run(command, cwd, {**env, **extra}, scratch))
        starts = in_process(path, max(args.runs, 2))
        start_load = os.getloadavg()[0]
    setting = os.environ.get("PYTHONDONTWRITEBYTECODE", "")
    mode = "bytecode kept" if args.bytecode else f"PYTHONDONTWRITEBYTECODE={setting!r}"
    print(f"{args.runs} runs each, {mode}; load average {min(loads):.1f}-{max(loads):.1f} during the runs")
    print("| variant | address printed: quietest, median [s] | exit: quietest, median [s] |\n|---|---|---|")
    for name, values in times.items():
        ready, total = [v[0] for v in values], [v[1] for v in values]
        print(
            f"| {name} | {min(ready):.2f}, {statistics.median(ready):.2f} | "
            f"{min(total):.2f}, {statistics.median(total):.2f} |"
        )
    print(
        f"in-process view(trajectory): first {starts[0]:.2f} s (viser imported), then quietest "
        f"{min(starts[1:]):.2f} s, median {statistics.median(starts[1:]):.2f} s; load average {start_load:.1f}"
    )


if __name__ == "__main__":
    main()
