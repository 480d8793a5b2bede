"""Multiple paired inverse/forward models that learn to dance the YMCA (seed 002).

See ``docs/mpma.md``. The parts, each a module:

- :mod:`~kinretarget.mpma.params`: every setting, with the paper's defaults (:class:`MpmaParams`);
- :mod:`~kinretarget.mpma.networks`: Elman networks for all modules at once, truncated BPTT
  (:class:`ElmanBank`);
- :mod:`~kinretarget.mpma.architecture`: the modules, responsibilities, feedback-error learning, one
  epoch (:class:`Mpma`, :func:`responsibilities`, :class:`Epoch`);
- :mod:`~kinretarget.mpma.plant`: what is controlled: a kinematic plant or the robot in PyBullet
  (:class:`KinematicPlant`, :class:`BulletPlant`, :func:`joint_scale`);
- :mod:`~kinretarget.mpma.ymca`: the YMCA demonstration, the joints driven (:func:`ymca`, :class:`Dance`,
  :func:`arm_joints`: four or the full arm);
- :mod:`~kinretarget.mpma.bandai`: Bandai dataset-2 gestures retargeted onto the robot as one demonstration
  (:func:`bandai`);
- :mod:`~kinretarget.mpma.recognise`: the responsibilities as a recogniser, a
  :class:`~kinretarget.learner.BehaviourLearner` (:class:`MpmaRecognizer`);
- :mod:`~kinretarget.mpma.training`: the stopping rule, the two conditions, Table 1 (:func:`train`,
  :func:`run_condition`, :func:`table_1`);
- :mod:`~kinretarget.mpma.play`, :mod:`~kinretarget.mpma.plots`, :mod:`~kinretarget.mpma.files`: playing
  a trained model and its report, the λ plot (Fig. 4-5), model files.

Importing this package loads numpy and Pinocchio (the robot's joint limits); PyBullet only when a
:class:`BulletPlant` is made, matplotlib only when a plot is drawn.
"""

from kinretarget.mpma.architecture import Epoch, Mpma, responsibilities
from kinretarget.mpma.bandai import DEFAULT_GESTURES, DEV_TAKES, bandai, bandai_root
from kinretarget.mpma.files import ModelFile, read_model, write_model
from kinretarget.mpma.networks import ElmanBank
from kinretarget.mpma.params import MpmaParams
from kinretarget.mpma.plant import BulletPlant, JointScale, KinematicPlant, Plant, joint_scale
from kinretarget.mpma.play import execution_report, play
from kinretarget.mpma.plots import plot_responsibilities
from kinretarget.mpma.recognise import ModuleVerdict, MpmaRecognizer, harness_factory, letter_owners
from kinretarget.mpma.training import (
    CONDITIONS,
    PAPER_TABLE_1,
    Condition,
    RunResult,
    Training,
    run_condition,
    table_1,
    train,
)
from kinretarget.mpma.ymca import (
    JOINT_CHOICES,
    LETTERS,
    SWITCHES,
    Dance,
    arm_joints,
    default_joints,
    make_dance,
    ymca,
)

__all__ = [
    "CONDITIONS",
    "DEFAULT_GESTURES",
    "DEV_TAKES",
    "JOINT_CHOICES",
    "LETTERS",
    "PAPER_TABLE_1",
    "SWITCHES",
    "BulletPlant",
    "Condition",
    "Dance",
    "ElmanBank",
    "Epoch",
    "JointScale",
    "KinematicPlant",
    "ModelFile",
    "ModuleVerdict",
    "Mpma",
    "MpmaParams",
    "MpmaRecognizer",
    "Plant",
    "RunResult",
    "Training",
    "arm_joints",
    "bandai",
    "bandai_root",
    "default_joints",
    "execution_report",
    "harness_factory",
    "joint_scale",
    "letter_owners",
    "make_dance",
    "play",
    "plot_responsibilities",
    "read_model",
    "responsibilities",
    "run_condition",
    "table_1",
    "train",
    "write_model",
    "ymca",
]
