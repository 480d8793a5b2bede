"""A trained architecture played without learning, and the report of what the plant did."""

from __future__ import annotations

from typing import Any

import numpy as np

from kinretarget.mpma.architecture import Epoch, Mpma
from kinretarget.mpma.plant import Plant
from kinretarget.mpma.ymca import Dance

__all__ = ["execution_report", "play"]


def play(mpma: Mpma, dance: Dance, plant: Plant) -> Epoch:
    """One pass through ``dance`` on ``plant``, no noise and no learning (the feedback controller still acts)."""
    return mpma.run(plant, dance.states[1:], dance.context, dance.states[0], learn=False)


def execution_report(epoch: Epoch, dance: Dance) -> dict[str, Any]:
    """The played epoch's figures: pe, ``u_fb / u``, transitions, modules in control (overall and per letter),
    and the joints' tracking errors [rad]."""
    error_rad = np.abs(dance.scale.angles(epoch.states[1:]) - dance.scale.angles(dance.states[1:]))
    controller = epoch.controller
    bounds = [*dance.starts, dance.n_steps]
    letters = {}
    for name, a, b in zip(dance.letters, bounds[:-1], bounds[1:], strict=True):
        modules, counts = np.unique(controller[a:b], return_counts=True)
        letters[name] = {
            "steps": [int(a), int(b)],
            "module_in_control": int(modules[np.argmax(counts)]) + 1,
            "share": round(float(counts.max() / counts.sum()), 3),
        }
    return {
        "robot": dance.scale.robot,
        "joints": list(dance.scale.names),
        "time_steps": dance.n_steps,
        "pe": round(epoch.performance_error(dance.states), 4),
        "feedback_ratio": round(epoch.feedback_ratio, 4),
        "transitions": epoch.transitions,
        "unique_modules": epoch.unique_modules,
        "switch_steps": [int(s) + 1 for s in np.flatnonzero(np.diff(controller))],
        "letters": letters,
        "joint_error_rad": {
            name: {"mean": round(float(error_rad[:, j].mean()), 4), "max": round(float(error_rad[:, j].max()), 4)}
            for j, name in enumerate(dance.scale.names)
        },
    }
