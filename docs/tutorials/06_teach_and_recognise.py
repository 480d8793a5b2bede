"""Teach the robot gestures and let it recognise them.

The imitator of seed 003 (§5) memorises what it is shown, in its own terms: a demonstration goes through
the retargeting pipeline, and what the robot's wrists would do becomes a behaviour
(:class:`~kinretarget.recognition.FrontEnd`). A later demonstration is compared, while it unfolds, with
every memorised behaviour by online dynamic time warping; the confidences say which one it is, or that it
is none of them (novel), and a novel one is learnt (003 Fig. 8, Fig. 9).

This tutorial teaches the HOAP-like robot a few gestures and shows it other performances:

- with the Bandai-Namco motion data in ``../shared/data/mocap/bandai`` (read-only, CC BY-NC 4.0; nothing
  of it is copied): five upper-body gestures in the ``normal`` style as the repertoire, then the same
  gestures performed in other styles, then a sixth gesture it does not know, learnt, then recognised in
  another style;
- without them: stretches of the bundled CMU clip 13_26 ("direct traffic, wave") play the gestures.

It prints the confidences and writes the confidence-over-time plot (003 Fig. 8) into the output folder:

    python docs/tutorials/06_teach_and_recognise.py [OUT_DIR]

The same from the shell: ``kinretarget learn FILE... --robot hoap --repertoire R.npz``, then
``kinretarget recognize FILE --repertoire R.npz --plot P.png``. How well this works across all styles of
14 gestures, and what goes wrong, is in ``docs/recognition_experiment.md``.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

import kinretarget as kr
from kinretarget.io import bundled_clip, read_demonstration
from kinretarget.recognition import FrontEnd, Recognizer, Repertoire
from kinretarget.recognition.plots import plot_confidences
from kinretarget.retarget import Retargeter
from kinretarget.trajectory import Demonstration

BANDAI = Path(__file__).resolve().parents[3] / "shared" / "data" / "mocap" / "bandai"


def bandai(dataset: int, gesture: str, style: str, take: int = 1) -> Path:
    return BANDAI / f"dataset-{dataset}" / f"dataset-{dataset}_{gesture}_{style}_{take:03d}.bvh"


Source = Path | Demonstration  # a file to read, or a demonstration already in memory


def cmu_lessons() -> tuple[dict[str, Source], list[tuple[str, Source]], str, Source, Source]:
    """Without the Bandai data: 3 s stretches of the CMU clip as the gestures (120 fps)."""
    demo = read_demonstration(bundled_clip())  # the reader drops the T-pose frame 0

    def part(k: int, slower: float = 1.0) -> Demonstration:
        d = demo.slice(360 * k, 360 * (k + 1))
        # a performance at another speed: the same poses on a stretched clock
        return Demonstration(d.time[0] + slower * (d.time - d.time[0]), dict(d.keypoints), f"cmu 13_26 part {k}")

    taught: dict[str, Source] = {f"signal-{k}": part(k) for k in (0, 2, 4, 6)}
    # every one performed again, a quarter slower
    shown: list[tuple[str, Source]] = [(f"signal-{k}", part(k, 1.25)) for k in (0, 2, 4, 6)]
    return taught, shown, "signal-3", part(3), part(3, 0.8)


def main(out_dir: Path) -> None:
    robot = kr.load_robot("hoap")
    retargeter = Retargeter(robot)  # loads (or builds, once) the reachable grids of human -> hoap
    front = FrontEnd(retargeter, "paths")  # the robot's wrist paths; "cells" is 003's grid-cell encoding
    taught: dict[str, Source]
    shown: list[tuple[str, Source]]
    new_first: Source
    new_later: Source
    if BANDAI.is_dir():
        print(f"Bandai-Namco gestures from {BANDAI}")
        gestures = [(1, "guide"), (2, "wave-right-hand"), (2, "raise-up-left-hand"), (2, "raise-up-both-hands")]
        taught = {g: bandai(d, g, "normal") for d, g in gestures}
        shown = [
            ("guide", bandai(1, "guide", "sad")),
            ("wave-right-hand", bandai(2, "wave-right-hand", "masculine")),
            ("raise-up-left-hand", bandai(2, "raise-up-left-hand", "elderly")),
            ("raise-up-both-hands", bandai(2, "raise-up-both-hands", "exhausted")),
            # not every style is understood: this wave is nearer to the memorised guide (see the experiment)
            ("wave-right-hand", bandai(2, "wave-right-hand", "feminine")),
        ]
        new_name, new_first, new_later = "bow", bandai(1, "bow", "normal"), bandai(1, "bow", "old")
    else:
        print(f"no Bandai-Namco data at {BANDAI}: stretches of the bundled CMU clip 13_26 play the gestures")
        taught, shown, new_name, new_first, new_later = cmu_lessons()

    # 1. teach: each demonstration retargeted, its wrist paths memorised under the gesture's name
    repertoire = front.repertoire()
    for name, source in taught.items():
        repertoire.add(front.behaviour(source, name))
    print(f"taught {robot.name}: {', '.join(repertoire.names)}")
    # a repertoire is a small .npz; this one is derived from the demonstrations, so it stays in OUT_DIR
    saved = repertoire.save(out_dir / "repertoire.npz")

    # 2. show other performances: confidences of every memorised gesture, and the verdict
    recognizer = Recognizer(Repertoire.load(saved, robot=robot.name))
    print(f"confidence scale tau = {recognizer.tau:.3f} m (the median distance between neighbouring gestures)")
    results = []
    for truth, source in shown:
        obs = front.observe(source, truth)
        verdict = recognizer.recognize(obs.behaviour)
        results.append((obs, verdict.recognised == truth))
        label = Path(source).stem if isinstance(source, Path) else source.source
        print(f"  {'ok' if results[-1][1] else '  '} {label}: {verdict}")
    print(f"{sum(ok for _, ok in results)} of {len(shown)} performances recognised as the gesture performed")

    # 3. the confidences while one of them unfolds (003 Fig. 8): the first recognised one
    obs = next((o for o, ok in results if ok), results[0][0])
    png = plot_confidences(recognizer, obs, out_dir / "confidence_over_time.png", performed=obs.behaviour.name)
    print(f"confidence over time of {obs.behaviour.name!r} written to {png}")

    # 4. a gesture it does not know, shown frame by frame: no confidence stands out -> learnt (003 Fig. 9)
    recognizer.reset()
    for frame in front.behaviour(new_first, new_name).sequence:
        confidences = recognizer.update(frame)  # open-end confidences after this frame, in names order
    print(f"a new gesture: latest confidences {np.round(confidences, 2).tolist()} for {list(recognizer.names)}")
    verdict = recognizer.result()  # the whole performance: both ends aligned
    print(f"  verdict: {verdict}")
    assert verdict.novel, "the unknown gesture should have been novel"
    recognizer.learn(new_name)  # what was observed becomes a memorised gesture (refused if it was recognised)
    print(f"  learnt {new_name!r}; the robot knows {len(recognizer.repertoire)} gestures")
    later = recognizer.recognize(front.behaviour(new_later, new_name))
    print(f"  another performance of it: {later}")
    assert later.recognised == new_name, "the learnt gesture should be recognised"


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path("out"))
