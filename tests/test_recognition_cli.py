"""The recognition front end (demonstration -> retargeted behaviour) and `kinretarget learn` / `recognize`.

Real data only: stretches of the bundled CMU clip 13_26 ("direct traffic, wave"), 3 s each, saved as
``.npz`` demonstrations, so these run without ``../shared``.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

import kinretarget as kr
from kinretarget.cli import main
from kinretarget.errors import InvalidInputError
from kinretarget.io import bundled_clip, read_demonstration
from kinretarget.recognition import (
    DEFAULT_RATE,
    Encoding,
    FrontEnd,
    Recognizer,
    Repertoire,
    behaviour_from_report,
    clean_cells,
    clean_cells_frames,
    encode_paths,
    grid_id,
    outlier_frames,
    paths_frames,
)
from kinretarget.retarget import Retargeter
from kinretarget.trajectory import Demonstration

SEGMENT = 360  # frames at 120 fps: 3 s, 90 frames once resampled to 30 Hz
LEARNT = ("s0", "s2", "s4", "s6")  # memorised; s3 lies between known ones and matches none of them well


@pytest.fixture(scope="module")
def cmu() -> Demonstration:
    return read_demonstration(bundled_clip())  # the reader drops the T-pose frame 0


@pytest.fixture(scope="module")
def retargeter() -> Retargeter:
    return Retargeter(kr.load_robot("hoap"))


@pytest.fixture(scope="module")
def segments(cmu: Demonstration, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Stretches of the CMU clip as .npz files, plus s2 played 1.3 times slower."""
    folder = tmp_path_factory.mktemp("segments")
    files = {}
    for k in range(8):
        files[f"s{k}"] = cmu.slice(k * SEGMENT, (k + 1) * SEGMENT).save(folder / f"s{k}.npz")
    s2 = cmu.slice(2 * SEGMENT, 3 * SEGMENT)
    slow = Demonstration(s2.time[0] + 1.3 * (s2.time - s2.time[0]), dict(s2.keypoints), "s2 slowed", s2.skeleton)
    files["s2_slow"] = slow.save(folder / "s2_slow.npz")
    return files


# ---------------------------------------------------------------------------------------------- front end


@pytest.mark.parametrize("encoding", ["cells", "paths"])
def test_the_same_clip_twice_gives_identical_behaviours(
    retargeter: Retargeter, segments: dict[str, Path], encoding: str
) -> None:
    front = FrontEnd(retargeter, encoding)
    a = front.behaviour(segments["s2"])
    b = front.behaviour(segments["s2"])
    assert a == b and a.name == "s2"
    other = front.behaviour(segments["s3"], name="s2")
    assert other != a  # another stretch of the clip is another behaviour


def test_cells_are_reachable_imitator_cells_without_self_transitions(
    retargeter: Retargeter, segments: dict[str, Path]
) -> None:
    front = FrontEnd(retargeter, "cells")
    obs = front.observe(segments["s2"])
    seq = obs.behaviour.sequence  # (K, 2, 3) cell centres [m]
    report = obs.report
    assert report.n_frames == SEGMENT // 4  # resampled from 120 Hz to 30 Hz
    assert obs.behaviour.resolution == retargeter.grids("left")[1].resolution
    index = np.searchsorted(report.time, obs.times)
    np.testing.assert_array_equal(report.time[index], obs.times)  # each element comes from one frame
    assert np.all(np.diff(obs.times) > 0)
    for a, side in enumerate(front.arms):
        grid = retargeter.grids(side)[1]
        cells = (seq[:, a] - grid.origin) / grid.resolution - 0.5
        np.testing.assert_allclose(cells, np.round(cells), atol=1e-9)  # exactly cell centres
        cells = np.round(cells).astype(np.int64)
        assert grid.is_reachable(cells).all()
        np.testing.assert_array_equal(cells, report.imitator_cells[side][index])
    assert not np.any(np.all(seq[1:] == seq[:-1], axis=(1, 2)))  # self-transitions discarded
    assert 10 < len(seq) < report.n_frames  # the wrists move, but not to a new cell every frame


def test_paths_are_the_robot_wrists_relative_to_its_shoulders(
    retargeter: Retargeter, segments: dict[str, Path]
) -> None:
    obs = FrontEnd(retargeter, "paths").observe(segments["s4"])
    report = obs.report
    expected = np.stack([report.p_robot["left"], report.p_robot["right"]], axis=1)
    np.testing.assert_array_equal(obs.behaviour.sequence, expected)
    np.testing.assert_array_equal(obs.times, report.time)
    assert np.isclose(1.0 / np.median(np.diff(obs.times)), DEFAULT_RATE, rtol=1e-6)
    reach = max(arm.reach[1] for arm in retargeter.imitator.arms.values())
    assert np.linalg.norm(expected, axis=-1).max() <= reach + 1e-6  # within the robot's arm, shoulder frame
    # thinning: no frame kept where no wrist moved 1 cm from the last kept one
    thin = FrontEnd(retargeter, "paths", min_step=0.01).from_report(report, "s4").behaviour.sequence
    assert len(thin) < len(expected)
    assert np.all(np.linalg.norm(np.diff(thin, axis=0), axis=-1).max(axis=1) > 0.01)


def test_kept_frame_indices_are_the_encoders(retargeter: Retargeter, segments: dict[str, Path]) -> None:
    report = FrontEnd(retargeter, "cells").observe(segments["s6"]).report
    cells = np.stack([report.imitator_cells[s] for s in ("left", "right")], axis=1)
    for window, tolerance in ((5, 2), (5, 0), (1, 0)):
        index = clean_cells_frames(cells, window, tolerance)
        np.testing.assert_array_equal(cells[index], clean_cells(cells, window, tolerance))
    assert len(clean_cells_frames(cells, 5, 0)) < len(clean_cells_frames(cells, 5, 2))  # stricter: fewer kept
    # a spike of one frame goes, the steps either side of it stay, repeats collapse
    spiky = np.array([[0, 0, 0], [0, 0, 0], [1, 0, 0], [9, 9, 9], [1, 0, 0], [2, 0, 0], [2, 0, 0]])
    assert outlier_frames(spiky, 5, 2).tolist() == [False, False, False, True, False, False, False]
    np.testing.assert_array_equal(clean_cells_frames(spiky, 5, 2), [0, 2, 5])
    paths = np.stack([report.p_robot[s] for s in ("left", "right")], axis=1)
    for step in (0.0, 0.005, 0.02):
        np.testing.assert_array_equal(paths[paths_frames(paths, step)], encode_paths(paths, step))


def test_metadata_names_the_robot_and_its_grids(retargeter: Retargeter, segments: dict[str, Path]) -> None:
    keys = {side: retargeter.grids(side)[1].key for side in ("left", "right")}
    gid = grid_id(retargeter)
    assert gid == f"left:{keys['left'][:12]},right:{keys['right'][:12]}"
    for encoding in ("cells", "paths"):
        front = FrontEnd(retargeter, encoding)
        b = front.behaviour(segments["s0"])
        assert (b.robot, b.grid, b.arms, b.encoding) == ("hoap", gid, ("left", "right"), Encoding(encoding))
        assert b.source.endswith("s0.npz")
        assert (b.resolution is None) == (encoding == "paths")
        front.repertoire().add(b)  # fits the front end's own repertoire


def test_behaviour_from_report_is_the_front_end_and_refuses_another_robot(
    retargeter: Retargeter, cmu: Demonstration
) -> None:
    demo = cmu.slice(0, SEGMENT, 4)  # 30 Hz by hand
    _, report = retargeter.retarget(demo)
    for encoding in ("cells", "paths"):
        a = behaviour_from_report(report, encoding, retargeter, "x")
        b = FrontEnd(retargeter, encoding, rate=None).from_report(report, "x").behaviour
        assert a == b
    with pytest.raises(InvalidInputError, match="robot 'talos'"):
        FrontEnd(retargeter).from_report(dataclasses.replace(report, robot="talos"), "x")
    with pytest.raises(InvalidInputError, match="rate"):
        FrontEnd(retargeter, rate=0.0)
    with pytest.raises(InvalidInputError, match="encoding"):
        FrontEnd(retargeter, "angles")


def test_front_end_behaviours_are_recognised(retargeter: Retargeter, segments: dict[str, Path]) -> None:
    front = FrontEnd(retargeter, "cells")
    rep = front.repertoire()
    for name in LEARNT:
        rep.add(front.behaviour(segments[name]))
    rec = Recognizer(rep)
    exact = rec.recognize(front.behaviour(segments["s2"]))
    assert exact.recognised == "s2" and exact.confidence("s2") == pytest.approx(1.0, abs=1e-12)
    slow = rec.recognize(front.behaviour(segments["s2_slow"]))
    assert slow.recognised == "s2" and slow.confidence("s2") > 0.8


# ------------------------------------------------------------------------------------------ command line


def _lines(capsys: pytest.CaptureFixture[str]) -> tuple[list[str], str]:
    out = capsys.readouterr()
    return out.out.splitlines(), out.err


def test_learn_then_recognize(segments: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rep_file = tmp_path / "sub" / "hoap.npz"
    learn = ["learn", *(str(segments[n]) for n in LEARNT), "--robot", "hoap", "--repertoire", str(rep_file)]
    assert main([*learn, "--encoding", "cells"]) == 0
    out, _ = _lines(capsys)
    assert sum(line.startswith("learnt ") for line in out) == 4 and "4 behaviours" in out[-1]
    rep = Repertoire.load(rep_file)
    assert rep.names == LEARNT and rep.robot == "hoap" and rep.encoding is Encoding.CELLS

    # a fifth one, under its own name, added to the existing file
    assert main(["learn", str(segments["s7"]), "--robot", "hoap", "--repertoire", str(rep_file), "--name", "w"]) == 0
    capsys.readouterr()
    assert Repertoire.load(rep_file).names == (*LEARNT, "w")

    # an exact copy: confidence 1, sorted first, recognised
    png = tmp_path / "plots" / "s2.png"
    assert main(["recognize", str(segments["s2"]), "--repertoire", str(rep_file), "--plot", str(png)]) == 0
    out, _ = _lines(capsys)
    rows = [line.split() for line in out if line.startswith("  s") or line.startswith("  w ")]
    assert rows[0][0] == "s2" and len(rows) == 5
    confidences = [float(r[1]) for r in rows]
    assert confidences == sorted(confidences, reverse=True) and confidences[0] == pytest.approx(1.0, abs=5e-4)
    assert any(line.startswith("recognised 's2'") for line in out)
    assert out[0].endswith("gesture rule: nearest exemplar)")  # cells: 003's rule
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert [p.name for p in png.parent.iterdir()] == ["s2.png"]  # no temporary file left

    # slower, and something between the known ones
    assert main(["recognize", str(segments["s2_slow"]), "--repertoire", str(rep_file)]) == 0
    assert any(line.startswith("recognised 's2'") for line in _lines(capsys)[0])
    assert main(["recognize", str(segments["s3"]), "--repertoire", str(rep_file)]) == 0
    assert any(line.startswith("novel: ") for line in _lines(capsys)[0])


def test_learn_and_recognize_with_paths(
    segments: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rep_file = tmp_path / "paths.npz"
    args = ["learn", str(segments["s0"]), str(segments["s4"]), "--robot", "hoap", "--repertoire", str(rep_file)]
    assert main(args) == 0  # paths: the default encoding
    rep = Repertoire.load(rep_file)
    assert rep.encoding is Encoding.PATHS and rep.reach == pytest.approx(0.2, abs=0.01)  # hoap's arm reach [m]
    capsys.readouterr()
    assert main(["recognize", str(segments["s4"]), "--repertoire", str(rep_file), "--online"]) == 0
    out = _lines(capsys)[0]
    assert any(line.startswith("recognised 's4'") for line in out)
    # online: a line at 25, 50, 75 and 100 % of the performance at least, the last one the final verdict
    online = [line.split() for line in out if line.startswith("  ") and "%" in line]
    assert len(online) >= 4 and online[-1][2] == "100.0" and online[-1][4] == "s4", online


def test_recognize_learns_its_gesture_rule_from_tagged_performers(
    segments: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rep_file = tmp_path / "tagged.npz"
    base = ["learn", "--robot", "hoap", "--repertoire", str(rep_file)]
    for clip, name, who in (("s0", "a", "ann"), ("s2", "a", "bob"), ("s4", "b", "ann"), ("s6", "b", "bob")):
        assert main([*base, str(segments[clip]), "--name", name, "--performer", who]) == 0
    capsys.readouterr()
    assert main(["recognize", str(segments["s2"]), "--repertoire", str(rep_file)]) == 0
    out = _lines(capsys)[0]
    assert "gesture rule: learnt across performers" in out[0], out[0]
    assert any(line.startswith("recognised 'a'") for line in out), out


def test_learn_adds_exemplars_of_a_known_gesture_and_replace_forgets_them(
    segments: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rep_file = tmp_path / "ex.npz"
    base = ["learn", "--robot", "hoap", "--repertoire", str(rep_file), "--name", "greet"]
    assert main([*base, str(segments["s0"]), str(segments["s2"])]) == 0
    assert main([*base, str(segments["s4"])]) == 0
    rep = Repertoire.load(rep_file)
    assert rep.labels == ("greet",) and rep.names == ("greet", "greet#2", "greet#3")
    assert main([*base, str(segments["s6"]), "--replace"]) == 0
    rep = Repertoire.load(rep_file)
    assert rep.names == ("greet",) and Path(rep["greet"].source).name == "s6.npz", rep["greet"].source
    capsys.readouterr()


def test_learn_refuses_another_robot_encoding_or_a_taken_name(
    segments: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rep_file = tmp_path / "r.npz"
    assert (
        main(["learn", str(segments["s0"]), "--robot", "hoap", "--repertoire", str(rep_file), "--encoding", "cells"])
        == 0
    )
    capsys.readouterr()
    before = rep_file.read_bytes()
    cases = [
        (["--robot", "talos"], ["'hoap'", "'talos'"]),
        (["--robot", "hoap", "--encoding", "paths"], ["cells", "paths"]),
    ]
    for extra, words in cases:
        assert main(["learn", str(segments["s0"]), "--repertoire", str(rep_file), *extra]) == 2
        _, err = _lines(capsys)
        assert err.count("\n") == 1 and err.startswith("kinretarget: error: "), err
        assert all(w in err for w in words), err
    assert rep_file.read_bytes() == before  # nothing written by a refused command


def test_recognize_errors_are_one_line(
    retargeter: Retargeter, segments: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["recognize", str(segments["s0"]), "--repertoire", str(tmp_path / "none.npz")]) == 2
    err = _lines(capsys)[1]
    assert err.count("\n") == 1 and "does not exist" in err
    empty = FrontEnd(retargeter, "cells").repertoire()
    empty.save(tmp_path / "empty.npz")
    assert main(["recognize", str(segments["s0"]), "--repertoire", str(tmp_path / "empty.npz")]) == 2
    assert "holds no behaviour" in _lines(capsys)[1]
    # recorded on grids of hoap that are not today's
    foreign = Repertoire("hoap", "cells", grid="left:000000000000,right:000000000000", resolution=empty.resolution)
    foreign.add(foreign.behaviour("b", np.zeros((2, 2, 3))))
    foreign.save(tmp_path / "foreign.npz")
    assert main(["recognize", str(segments["s0"]), "--repertoire", str(tmp_path / "foreign.npz")]) == 2
    err = _lines(capsys)[1]
    assert err.count("\n") == 1 and "other imitator grids" in err
