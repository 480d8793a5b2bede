"""The package's layering, read from its import graph (docs/architecture.md, "Layers").

Every ``import`` of a kinretarget module counts: at module level, inside a function, and under
``TYPE_CHECKING`` (an annotation is a dependency too). Importing ``kinretarget.a.b`` also runs
``kinretarget/a/__init__.py``, so that edge is counted as well (unless the importer is inside ``a``).
The root package is a lazy facade (it imports nothing of the package when loaded) and is left out.
"""

from __future__ import annotations

import ast
import os
import subprocess
import sys
from functools import cache
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "kinretarget"

#: Bottom to top. A module may import modules of its own layer or of a lower one, never of a higher one;
#: inside a layer the imports must not form a circle. A module's layer is the first match of its name
#: below ``kinretarget.`` (a package name covers its submodules).
LAYERS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("foundation", ("errors", "options", "atomic", "caches", "outputs", "jit", "status", "checks", "files", "formats")),
    ("robot description", ("specs", "urdf", "mujoco_model")),
    ("ik", ("ik",)),
    ("robot and arms", ("arms", "y_up", "model_checks", "robots", "proposal", "leg_proposal")),
    ("motion data", ("timeseries", "interpolation", "demonstration", "joint_steps", "trajectory", "io")),
    ("self-collision", ("pair_policy", "clearance", "shapes", "pair_checker", "collision")),
    ("valid poses", ("poses",)),
    ("reachable grids", ("grids",)),
    (
        "motion assembly",
        (
            "transitions",
            "played_moves",
            "timing",
            "holding",
            "continuity",
            "bridges",
            "off_limits",
            "executable",
            "retarget_report",
            "retarget",
        ),
    ),
    ("whole body", ("body",)),
    ("execution and plots", ("viz", "sim", "viewer")),
    ("learning", ("learner", "recognition", "spaces", "sequences", "actions", "mpma")),
    ("corpus", ("batch",)),
    ("entry points", ("cli",)),
)


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


@cache
def _modules() -> dict[str, Path]:
    return {_module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def _imported(module: str, path: Path) -> set[str]:
    """Every kinretarget module ``module`` imports, with the packages whose ``__init__`` that runs."""
    modules = _modules()
    is_package = path.name == "__init__.py"
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = module.split(".") if is_package else module.split(".")[:-1]
                base = base[: len(base) - (node.level - 1)]
                target = ".".join([*base, node.module] if node.module else base)
            else:
                target = node.module or ""
            names.add(target)
            names.update(f"{target}.{a.name}" for a in node.names)  # from a package import a submodule
    out: set[str] = set()
    for name in names:
        if not name.startswith("kinretarget."):
            continue
        while name not in modules and "." in name:  # an imported name, not a module: its module
            name = name.rsplit(".", 1)[0]
        parts = name.split(".")
        # the module, and every package above it whose __init__ runs first (not the root facade, nor a
        # package the importer is inside: its __init__ is already running)
        out.update(p for k in range(2, len(parts) + 1) if not module.startswith(f"{(p := '.'.join(parts[:k]))}."))
    out.discard(module)
    return out


@cache
def _graph() -> dict[str, frozenset[str]]:
    return {m: frozenset(_imported(m, p)) for m, p in _modules().items() if m != "kinretarget"}


def _layer(module: str) -> int:
    head = module.split(".")[1]
    for rank, (_, heads) in enumerate(LAYERS):
        if head in heads:
            return rank
    raise LookupError(module)


def _cycles(graph: dict[str, frozenset[str]]) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def test_the_graph_is_read() -> None:
    graph = _graph()
    # known edges of each kind: module level, deferred (in a function), TYPE_CHECKING, a package's __init__
    assert "kinretarget.ik.geometry" in graph["kinretarget.arms"]
    assert "kinretarget.collision" in graph["kinretarget.poses"]  # PoseSelector's default checker, deferred
    assert "kinretarget.robots" in graph["kinretarget.trajectory"]  # annotations only
    assert "kinretarget.io" in graph["kinretarget.spaces.data"]  # the io package's __init__ runs
    assert len(graph) > 70
    assert sum(len(v) for v in graph.values()) > 300


def test_a_circle_is_found() -> None:
    graph = {"a": frozenset({"b"}), "b": frozenset({"c"}), "c": frozenset({"a"}), "d": frozenset({"a"})}
    assert _cycles(graph) == [["a", "b", "c"]]
    assert _cycles({"a": frozenset({"b"}), "b": frozenset()}) == []


def test_no_import_circles() -> None:
    cycles = _cycles(_graph())
    assert cycles == [], f"import circles (counting deferred and TYPE_CHECKING imports): {cycles}"


def test_every_module_has_a_layer() -> None:
    unplaced = []
    for module in _graph():
        try:
            _layer(module)
        except LookupError:
            unplaced.append(module)
    assert unplaced == [], f"give these modules a layer in LAYERS and in docs/architecture.md: {unplaced}"


def test_imports_never_go_up_a_layer() -> None:
    upward = [
        f"{m} ({LAYERS[_layer(m)][0]}) -> {t} ({LAYERS[_layer(t)][0]})"
        for m, targets in sorted(_graph().items())
        for t in sorted(targets)
        if _layer(t) > _layer(m)
    ]
    assert upward == [], "imports from a lower layer to a higher one:\n" + "\n".join(upward)


def test_the_root_facade_imports_nothing_when_loaded() -> None:
    tree = ast.parse((PACKAGE / "__init__.py").read_text(encoding="utf-8"))
    eager = [
        ast.unparse(node)
        for node in tree.body
        if isinstance(node, (ast.Import, ast.ImportFrom))
        and any(
            n.startswith("kinretarget")
            for n in ([node.module or ""] if isinstance(node, ast.ImportFrom) else [a.name for a in node.names])
        )
    ]
    assert eager == []


def test_the_architecture_page_names_every_layer() -> None:
    page = (ROOT / "docs" / "architecture.md").read_text(encoding="utf-8")
    missing = [name for name, _ in LAYERS if f"| {name} |" not in page]
    assert missing == []


_HEAVY = ("pinocchio", "numba", "coal", "pybullet", "mujoco", "mink", "sklearn", "matplotlib")


@pytest.mark.parametrize(
    ("modules", "allowed"),
    [
        (("kinretarget", "kinretarget.errors", "kinretarget.status", "kinretarget.io", "kinretarget.trajectory"), ()),
        (("kinretarget.robots",), ("pinocchio", "numba", "coal")),
        (("kinretarget.retarget", "kinretarget.spaces", "kinretarget.recognition"), ("pinocchio", "numba", "coal")),
    ],
)
def test_light_modules_do_not_load_heavy_libraries(modules: tuple[str, ...], allowed: tuple[str, ...]) -> None:
    code = (
        f"import sys\nfor m in {modules!r}: __import__(m)\nprint(' '.join(sorted(set(sys.modules) & {set(_HEAVY)!r})))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT)
    loaded = set(out.stdout.split())
    assert loaded <= set(allowed), f"importing {modules} loads {sorted(loaded - set(allowed))}"


def test_plots_change_no_process_wide_state(tmp_path: Path) -> None:
    """kinretarget draws on Agg canvases outside pyplot: no backend selected, pyplot not even imported."""
    code = f"""
import sys
import numpy as np
import matplotlib
import kinretarget as kr
from kinretarget.trajectory import JointTrajectory
from kinretarget.viz import plot_joints
robot = kr.load_robot("hoap")
Q = np.tile(robot.q_neutral, (5, 1))
traj = JointTrajectory.from_configurations(robot, np.arange(5) * 0.1, Q)
png = plot_joints(traj, robot, {str(tmp_path / "joints.png")!r})
print(png.stat().st_size > 1000, "matplotlib.pyplot" in sys.modules, matplotlib.rcParams["backend"] == "agg")
"""
    env = {**os.environ, "MPLBACKEND": "svg"}  # a backend set by the user stays set
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT, env=env)
    assert out.stdout.split() == ["True", "False", "False"]


# -- sizes -------------------------------------------------------------------------------------------------
MAX_MODULE_LINES = 450  # the "about 400"
MAX_FUNCTION_LINES = 80
#: A function longer than the limit says why in a comment starting with this, on its ``def`` line or the
#: line above its decorators.
LONG_MARK = "# long:"
#: Modules allowed over the limit, and why.
LONG_MODULES: dict[str, str] = {}


def _long_functions(path: Path, root: Path = ROOT) -> list[str]:
    """The functions of ``path`` over the limit that do not say why."""
    lines = path.read_text(encoding="utf-8").splitlines()
    found = []
    for node in ast.walk(ast.parse("\n".join(lines))):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            assert node.end_lineno is not None
            if node.end_lineno - node.lineno + 1 <= MAX_FUNCTION_LINES:
                continue
            first = min([node.lineno, *(d.lineno for d in node.decorator_list)])
            said = LONG_MARK in lines[node.lineno - 1] or (first >= 2 and LONG_MARK in lines[first - 2])
            if not said:
                found.append(f"{path.relative_to(root)}:{node.lineno} {node.name}")
    return found


def test_the_size_rule_sees_a_long_function(tmp_path: Path) -> None:
    body = "\n".join(f"    x{i} = {i}" for i in range(MAX_FUNCTION_LINES))
    plain = tmp_path / "plain.py"
    plain.write_text(f"def f():\n{body}\n")
    marked = tmp_path / "marked.py"
    marked.write_text(f"{LONG_MARK} one loop the compiler must see whole\n@decorated\ndef f():\n{body}\n")
    assert _long_functions(plain, tmp_path) == ["plain.py:1 f"]
    assert _long_functions(marked, tmp_path) == []


def test_modules_and_functions_stay_small() -> None:
    """Modules of at most ~400 lines, functions of at most 80 unless a comment says why (issue 14)."""
    modules = _modules()
    assert len(modules) > 50
    big = {
        m: n for m, p in modules.items() if (n := len(p.read_text(encoding="utf-8").splitlines())) > MAX_MODULE_LINES
    }
    assert big == {}, f"modules over {MAX_MODULE_LINES} lines: {big}; split them by concept"
    long = [f for p in modules.values() for f in _long_functions(p)]
    assert long == [], f"functions over {MAX_FUNCTION_LINES} lines without a '{LONG_MARK} <why>' comment: {long}"
