"""Output sets: several files written as a whole, a manifest last, leftovers of killed runs cleaned."""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import pytest

from kinretarget.atomic import atomic_write_text
from kinretarget.errors import InvalidInputError
from kinretarget.outputs import STALE_AFTER, OutputSet, verify_output_set


def _write(out: OutputSet, run: str) -> None:
    for suffix in (".npz", "_report.json", "_hands.png"):
        atomic_write_text(out.path(suffix), f"{run} {suffix}\n")


def test_a_set_is_put_in_place_whole_with_its_manifest_last(tmp_path: Path) -> None:
    with OutputSet(tmp_path, "clip_hoap") as out:
        _write(out, "run 1")
        assert not out.final(".npz").exists()  # staged until every file is written
    assert verify_output_set(tmp_path, "clip_hoap") == []
    files = json.loads((tmp_path / "clip_hoap_manifest.json").read_text())["files"]
    assert sorted(files) == ["clip_hoap.npz", "clip_hoap_hands.png", "clip_hoap_report.json"]
    assert (tmp_path / "clip_hoap.npz").read_text() == "run 1 .npz\n"
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []  # no staging left


def test_a_failed_run_leaves_the_previous_set_as_it_was(tmp_path: Path) -> None:
    with OutputSet(tmp_path, "clip_hoap") as out:
        _write(out, "run 1")
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    with pytest.raises(RuntimeError, match="plot failed"), OutputSet(tmp_path, "clip_hoap") as out:
        atomic_write_text(out.path(".npz"), "run 2\n")
        raise RuntimeError("plot failed")
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == before
    assert verify_output_set(tmp_path, "clip_hoap") == []


def test_a_run_killed_while_putting_the_set_in_place_is_seen_as_a_mixture(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    with OutputSet(tmp_path, "clip_hoap") as out:
        _write(out, "run 1")
    moved = []
    real_replace = os.replace

    def replace_then_die(src: str | Path, dst: str | Path) -> None:
        if moved:
            raise KeyboardInterrupt  # the process dies after the first file of run 2 is in place
        moved.append(dst)
        real_replace(src, dst)

    monkeypatch.setattr(os, "replace", replace_then_die)
    with pytest.raises(KeyboardInterrupt), OutputSet(tmp_path, "clip_hoap") as out:
        _write_direct(out, "run 2")
    monkeypatch.setattr(os, "replace", real_replace)
    problems = verify_output_set(tmp_path, "clip_hoap")
    assert problems and "manifest" in problems[0]  # no manifest vouches for the mixture


def _write_direct(out: OutputSet, run: str) -> None:
    for suffix in (".npz", "_report.json", "_hands.png"):
        out.path(suffix).write_text(f"{run} {suffix}\n")  # os.replace is reserved for putting the set in place


def test_a_file_changed_after_the_set_was_written_is_reported(tmp_path: Path) -> None:
    with OutputSet(tmp_path, "clip_hoap") as out:
        _write(out, "run 1")
    (tmp_path / "clip_hoap_report.json").write_text("another run\n")
    (tmp_path / "clip_hoap_hands.png").unlink()
    problems = verify_output_set(tmp_path, "clip_hoap")
    assert any("clip_hoap_report.json is not the file of this set" in p for p in problems)
    assert any("clip_hoap_hands.png is missing" in p for p in problems)


def test_leftovers_of_killed_runs_are_removed_when_stale_and_only_then(tmp_path: Path) -> None:
    old_staging = tmp_path / ".clip_hoap.run-dead"
    old_staging.mkdir()
    (old_staging / "clip_hoap.npz").write_text("half\n")
    old_tmp = tmp_path / ".clip_hoap.npz.abc.tmp"
    old_tmp.write_text("half\n")
    fresh_tmp = tmp_path / ".clip_hoap.csv.def.tmp"  # a run in progress right now
    fresh_tmp.write_text("writing\n")
    other = tmp_path / ".other_hoap.npz.x.tmp"  # another stem's
    other.write_text("x\n")
    past = time.time() - STALE_AFTER - 60.0
    for p in (old_staging, old_tmp, other):
        os.utime(p, (past, past))
    with OutputSet(tmp_path, "clip_hoap") as out:
        _write(out, "run 1")
    assert not old_staging.exists() and not old_tmp.exists()
    assert fresh_tmp.exists() and other.exists()


def test_bad_stems_and_paths_are_refused(tmp_path: Path) -> None:
    for stem in ("", "a/b", ".hidden"):
        with pytest.raises(InvalidInputError, match="stem"):
            OutputSet(tmp_path, stem)
    with OutputSet(tmp_path, "clip") as out:
        out.path(".npz")
        with pytest.raises(InvalidInputError, match="new plain file name"):
            out.path(".npz")
    with pytest.raises(InvalidInputError, match="with-block"):
        out.path(".csv")
