"""Teach a robot gestures and recognise them in anyone's style.

People perform the same gesture differently: higher or lower, larger or smaller, faster or slower, with
more or less of the other arm. The recognizer of seed 003 compared the robot's wrist paths point by point,
so a gesture performed 30 % larger and a few centimetres higher was taken for another one. The default
:class:`~kinretarget.recognition.Recognizer` now compares what does not change between performers
(:class:`~kinretarget.recognition.StyleFeatures`): positions centred on the performer's own running mean
and scaled by their own spread, directions of motion, and each arm weighted by how much it moves. It
keeps several exemplars per gesture, by several performers, and calls a performance novel from how far
apart the known performers of each gesture already are (:class:`~kinretarget.recognition.SpreadRule`).
Which gesture the distances point at is decided by a rule learnt from how the performers' exemplars lie to
one another (:class:`~kinretarget.recognition.CrossPerformerDiscriminant`), fitted whenever a gesture is
taught.

This tutorial uses the bundled CMU clip 13_26 ("direct traffic, wave"): four 3-second stretches of it
are the gestures. Two "performers" teach them: the clip as recorded, and the same motion performed
smaller, lower and faster. A third performer, 60 % larger, 6 cm higher and slower, is then recognised by
003's point-by-point comparison and by the default: both still name these four well-separated gestures,
but 003's best confidence falls from 1 to about a third, near its 0.25 limit, while the default's
distances stay within the thresholds its two teachers set (on real performers 003's comparison fails:
33-45 % across styles, against 81-98 % for the default). A stretch never taught must be called novel,
and one performance is followed frame by frame. Real performers and the measured figures (14 gestures, 19
styles, two robots, against tslearn, aeon and hmmlearn baselines): ``docs/recognition_experiment.md``.

    python docs/tutorials/08_recognise_any_style.py [OUT_DIR]

The same from the shell: ``kinretarget learn A.bvh B.bvh --name wave --performer anna --robot hoap
--repertoire R.npz``, then ``kinretarget recognize C.bvh --repertoire R.npz --online``.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

import kinretarget as kr
from kinretarget.io import bundled_clip, read_demonstration
from kinretarget.recognition import ConfidenceRule, FrontEnd, RawFeatures, Recognizer, Repertoire
from kinretarget.recognition.plots import draw_confidences
from kinretarget.retarget import Retargeter
from kinretarget.viz import save_figure

TAUGHT = (0, 2, 4, 6)  # stretches of the clip that are gestures
UNKNOWN = 3  # a stretch never taught


def restyled(p: np.ndarray, scale: float, lift: float, speed: float) -> np.ndarray:
    """A performance ``(T, A, 3)`` [m] by someone else: ``scale`` times larger about its centre, ``lift`` [m]
    higher, ``speed`` times faster (resampled in time)."""
    centre = p.mean(axis=0, keepdims=True)
    q = centre + scale * (p - centre) + np.array([0.0, 0.0, lift])
    t_new = np.arange(0.0, len(p) - 1, speed)
    flat = q.reshape(len(p), -1)
    return np.stack([np.interp(t_new, np.arange(len(p)), flat[:, k]) for k in range(flat.shape[1])], 1).reshape(
        len(t_new), *p.shape[1:]
    )


def main(out_dir: Path) -> None:
    robot = kr.load_robot("hoap")
    front = FrontEnd(Retargeter(robot), "paths")  # the robot's wrist paths, 30 Hz
    demo = read_demonstration(bundled_clip())
    paths = {
        f"signal-{k}": front.behaviour(demo.slice(360 * k, 360 * (k + 1)), f"signal-{k}").sequence
        for k in (*TAUGHT, UNKNOWN)
    }
    performers = {  # (scale, lift [m], speed): how each performer differs from the recording
        "recorded": (1.0, 0.0, 1.0),
        "small-low-fast": (0.8, -0.03, 1.2),
        "large-high-slow": (1.6, 0.06, 0.75),
    }
    teachers, newcomer = ("recorded", "small-low-fast"), "large-high-slow"
    names = [f"signal-{k}" for k in TAUGHT]

    # 1. teach: every gesture by two performers, tagged, into one repertoire
    def repertoire() -> Repertoire:
        rep = front.repertoire()  # carries hoap's reach, which scales the features
        for who in teachers:
            for name in names:
                rep.add(rep.behaviour(rep.free_name(name), restyled(paths[name], *performers[who]), "", name, who))
        return rep

    default = Recognizer(repertoire())
    point_by_point = Recognizer(
        repertoire(), features=RawFeatures(), normalisation="path", novelty=ConfidenceRule()
    )  # 003's comparison, for contrast
    print(f"taught {robot.name} {len(default.names)} gestures by {len(teachers)} performers: {default.names}")
    # two performers per gesture: the gesture rule has rows to learn from (with one it is the nearest exemplar)
    assert not default.correction.is_identity, "two performers per gesture should give a learnt gesture rule"

    # 2. the newcomer performs every gesture
    counts = {"003 point by point": 0, "default": 0}
    for name in names:
        performance = restyled(paths[name], *performers[newcomer])
        for label, rec in (("003 point by point", point_by_point), ("default", default)):
            verdict = rec.recognize(performance)
            counts[label] += verdict.recognised == name
            print(f"  {name} by {newcomer}, {label}: {verdict.recognised or 'novel'} ({rec.why(verdict)})")
    for label, n in counts.items():
        print(f"{label}: {n} of {len(names)} recognised")
    assert counts["default"] == len(names), "the default recognizer should recognise every restyled gesture"

    # 3. a stretch never taught, by the newcomer: novel, then learnt as a new gesture
    unknown = restyled(paths[f"signal-{UNKNOWN}"], *performers[newcomer])
    verdict = default.recognize(unknown)
    print(f"signal-{UNKNOWN} (never taught): {'novel' if verdict.novel else verdict.best} ({default.why(verdict)})")
    assert verdict.novel, "a gesture never taught should be novel"
    learnt = default.fit([unknown], [f"signal-{UNKNOWN}"], performers=[newcomer])
    print(f"learnt {learnt}: the robot now knows {default.names}")

    # 4. online: the verdict while one performance unfolds, at each quarter of it
    performance = restyled(paths["signal-4"], *performers[newcomer])
    default.reset()
    quarters = {int(np.ceil(f * len(performance))) - 1: f for f in (0.25, 0.5, 0.75, 1.0)}
    for t, frame in enumerate(performance):
        default.update(frame)
        if t in quarters:
            now = default.result(complete=False)
            print(f"  at {quarters[t]:.0%} of signal-4: {now.recognised or 'novel'} (best {now.best})")
    # the same as a figure (003 Fig. 8): every gesture's open-end confidence over time
    fig = Figure(figsize=(8.0, 4.2))
    FigureCanvasAgg(fig)
    times = np.arange(len(performance)) / front.rate  # [s]
    trace = default.confidence_trace(performance)
    draw_confidences(fig.subplots(), times, trace, default.names, "signal-4", f"signal-4 by {newcomer}")
    print(f"confidence over time written to {save_figure(fig, out_dir / 'confidence_any_style.png')}")
    rep_file = default.repertoire.save(out_dir / "any_style_repertoire.npz")
    print(f"repertoire ({len(default.repertoire)} exemplars, performers tagged) written to {rep_file}")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path("out"))
