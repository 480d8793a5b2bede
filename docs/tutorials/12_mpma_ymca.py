"""Teach hoap the YMCA with multiple paired inverse/forward models (seed 002), then let it dance in PyBullet.

Seed 002 gives each of four modules an inverse model, a forward model and a responsibility predictor
(small recurrent networks); the forward models' predictions decide which module controls the arms, and
a feedback controller both corrects the motion and teaches the inverse models. This tutorial

1. makes the YMCA demonstration on hoap's four arm joints (Fig. 2's timing: Y, M at 48, C at 60, A at 72);
2. trains the architecture briefly on the fast kinematic plant (the paper needs about a thousand epochs
   to meet its stopping rule: ``benchmarks/bench_mpma.py`` runs those) and shows the tracking improve;
3. writes the model file, reads it back, and dances it on hoap in PyBullet (headless), writing the
   λ plot of Fig. 4-5 and printing which module controls which letter;
4. uses the trained modules as a recogniser (:class:`~kinretarget.mpma.MpmaRecognizer`): shown each letter's
   movement, which module's forward model explains it best.

The same architecture learns real motion: ``bandai(robot)`` (Bandai-Namco dataset-2 gestures, retargeted;
``../shared/data`` only) instead of ``ymca(robot)``, and ``ymca(robot, "full")`` drives both whole arms.

    python docs/tutorials/12_mpma_ymca.py [OUT_DIR]
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

import kinretarget as kr
from kinretarget.mpma import (
    BulletPlant,
    KinematicPlant,
    Mpma,
    MpmaParams,
    MpmaRecognizer,
    execution_report,
    play,
    plot_responsibilities,
    read_model,
    train,
    write_model,
    ymca,
)


def main(out_dir: Path) -> None:
    # 1. the demonstration: target states scaled to [0, 1] by the joints' ranges, one context column per letter
    robot = kr.load_robot("hoap")
    dance = ymca(robot)  # left/right shoulder roll and elbow; ymca(robot, [four joint names]) for others
    print(f"YMCA on {', '.join(dance.scale.names)}: {dance.n_steps} time steps, letters start at {dance.starts}")

    # 2. a short training (the paper's defaults; only max_epochs lowered)
    params = MpmaParams(max_epochs=80)
    rng = np.random.default_rng(0)
    mpma = Mpma(params, n_joints=4, n_context=4, rng=rng)
    training = train(mpma, KinematicPlant(4, params.dt), dance, rng, condition="self")
    print(training.report(params.stop_threshold))
    print(f"performance error pe: {training.pe[0]:.1f} at the first epoch, {training.pe[-1]:.1f} at the last")
    assert training.pe[-1] < 0.7 * training.pe[0], "the models should track better after training"

    # 3. the model file, and the dance in PyBullet (no learning, no noise; the feedback controller still acts)
    path = write_model(out_dir / "ymca_hoap.npz", mpma, dance, {"condition": "self", "epochs": training.epochs})
    model = read_model(path)
    plant = BulletPlant(robot, model.dance.scale.names, model.mpma.params.dt)
    try:
        epoch = play(model.mpma, model.dance, plant)
    finally:
        plant.close()
    report = execution_report(epoch, model.dance)
    pe, ratio, transitions = report["pe"], report["feedback_ratio"], report["transitions"]
    print(f"in PyBullet: pe {pe:.1f}, u_fb/u {ratio:.2f}, {transitions} transitions")
    for letter, row in report["letters"].items():
        print(f"  {letter}: module {row['module_in_control']} in control for {100 * row['share']:.0f} % of its steps")
    print(f"  wrote {plot_responsibilities(epoch, model.dance, out_dir / 'fig4_lambda.png', 'hoap, 80 epochs')}")

    # 4. the responsibilities as a recogniser: each letter's movement shown (no context), the modules' likelihoods
    recogniser = MpmaRecognizer.from_training(robot, model.mpma, model.dance)
    bounds = [*dance.starts, dance.n_steps]
    for letter, a, b in zip(dance.letters, bounds[:-1], bounds[1:], strict=True):
        verdict = recogniser.recognize(recogniser.frames_of(dance.states[a : b + 1]))
        print(f"  shown the {letter}: module {verdict.module + 1} explains it (posterior {verdict.modules.max():.2f})")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path("out"))
