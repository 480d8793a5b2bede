"""The documentation runs: every numbered tutorial script, and every ```python block of the guides."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
TUTORIALS = sorted((ROOT / "docs" / "tutorials").glob("[0-9][0-9]_*.py"))
# every guide: a page added to docs/ is run without anyone having to remember to list it
DOCUMENTS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
TIMEOUT = 1200.0  # [s] per tutorial: a guard against a hang, not a speed goal (benchmarks/ time them)
_FENCE = re.compile(r"^```python[ \t]*\n(.*?)^```[ \t]*$", re.MULTILINE | re.DOTALL)


def python_blocks(path: Path) -> list[str]:
    """The contents of the ```python fenced blocks of a Markdown file, in order."""
    return _FENCE.findall(path.read_text(encoding="utf-8")) if path.is_file() else []


def _block_cases() -> list[tuple[Path, int, str]]:
    return [(path, i, code) for path in DOCUMENTS for i, code in enumerate(python_blocks(path))]


def test_there_is_something_to_test() -> None:
    assert TUTORIALS, "no docs/tutorials/NN_*.py found"
    assert python_blocks(ROOT / "README.md"), "README.md has no ```python block"
    assert python_blocks(ROOT / "docs" / "getting_started.md"), "getting_started.md has no ```python block"


@pytest.mark.parametrize("script", TUTORIALS, ids=[p.name for p in TUTORIALS])
def test_tutorial_runs(script: Path, tmp_path: Path) -> None:
    # tutorials that write files (figures) take their output folder as the first argument
    try:
        proc = subprocess.run(
            [sys.executable, str(script), str(tmp_path)],
            cwd=ROOT,
            capture_output=True,
            text=True,
            timeout=TIMEOUT,
            check=False,
        )
    except subprocess.TimeoutExpired as exc:
        pytest.fail(f"{script.name} took longer than {TIMEOUT:.0f} s: {exc}")
    assert proc.returncode == 0, f"{script.name} exited with {proc.returncode}:\n{proc.stdout[-3000:]}\n{proc.stderr}"
    assert proc.stdout.strip(), f"{script.name} printed nothing"
    for png in tmp_path.glob("*.png"):
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", f"{png.name} is not a whole PNG"


@pytest.mark.parametrize(
    ("path", "index", "code"),
    _block_cases(),
    ids=[f"{p.name}-{i}" for p, i, _ in _block_cases()],
)
def test_documented_python_block_runs(path: Path, index: int, code: str) -> None:
    namespace: dict[str, object] = {"__name__": f"docs_block_{index}"}
    exec(compile(code, f"{path.name}[python block {index}]", "exec"), namespace)
