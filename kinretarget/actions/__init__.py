"""Parametric actions with object context (seed 001 §II): pushes of a box classified by what they do to it.

See ``docs/actions.md``. The steps, each a module:

- :mod:`~kinretarget.actions.params`: every threshold (:class:`ActionParams` and its parts);
- :mod:`~kinretarget.actions.demo`: :class:`ObjectDemo`, a demonstration (object and hand positions);
- :mod:`~kinretarget.actions.segment`: segmentation by object motion (:func:`segment_motion`);
- :mod:`~kinretarget.actions.cover`: Algorithm 1, Gaussians by arc length (:func:`cover_path`);
- :mod:`~kinretarget.actions.merge`: λM, left-right HMMs merged by Kullback-Leibler divergence
  (:class:`ActionModel`, :func:`kl_divergence`); :mod:`~kinretarget.actions.decode`: its Viterbi paths
  (hmmlearn);
- :mod:`~kinretarget.actions.classes`: state strings, longest common substrings, primitives, the
  primitive graph and its classes (:func:`primitive_graph`);
- :mod:`~kinretarget.actions.learner`: :class:`ActionLearner`, online learning and classification, and
  each class's path for generation;
- :mod:`~kinretarget.actions.behaviours`: the learner behind the common learner interface
  (:class:`ActionBehaviours`, a :class:`~kinretarget.learner.BehaviourLearner` of object motion);
- :mod:`~kinretarget.actions.synthetic`: synthetic pushes in four directions (:func:`synthetic_push`);
- :mod:`~kinretarget.actions.smoothing`: the Savitzky-Golay operators of the segmentation;
- :mod:`~kinretarget.actions.files`: recorded demonstrations (npz, csv, C3D markers);
  :mod:`~kinretarget.actions.scene` and :mod:`~kinretarget.actions.push`: a robot pushing a box in
  PyBullet (imported on their own: they load the robot and the simulator).

Importing this package loads numpy, scipy and hmmlearn only (no robot, no simulator).
"""

from kinretarget.actions.behaviours import ActionBehaviours, ActionVerdict
from kinretarget.actions.classes import (
    PrimitiveGraph,
    find_primitives,
    longest_common_substring,
    occurrences,
    primitive_graph,
    state_changes,
)
from kinretarget.actions.cover import Covering, cover_path
from kinretarget.actions.decode import Decoder, OnlineViterbi, VectorisedGaussianHMM
from kinretarget.actions.demo import ObjectDemo
from kinretarget.actions.learner import ActionLearner, ClassGaussians, Classification
from kinretarget.actions.merge import ActionModel, Merge, kl_divergence, kl_matrix
from kinretarget.actions.params import ActionParams, CoverParams, MergeParams, SegmentParams
from kinretarget.actions.segment import Segment, arc_lengths, segment_motion, smoothed_speed
from kinretarget.actions.synthetic import (
    DIRECTION_NAMES,
    DIRECTIONS,
    Direction,
    SyntheticPush,
    min_jerk,
    push_duration,
    push_set,
    synthetic_push,
)

__all__ = [
    "DIRECTIONS",
    "DIRECTION_NAMES",
    "ActionBehaviours",
    "ActionLearner",
    "ActionModel",
    "ActionParams",
    "ActionVerdict",
    "ClassGaussians",
    "Classification",
    "CoverParams",
    "Covering",
    "Decoder",
    "Direction",
    "Merge",
    "MergeParams",
    "ObjectDemo",
    "OnlineViterbi",
    "PrimitiveGraph",
    "Segment",
    "SegmentParams",
    "SyntheticPush",
    "VectorisedGaussianHMM",
    "arc_lengths",
    "cover_path",
    "find_primitives",
    "kl_divergence",
    "kl_matrix",
    "longest_common_substring",
    "min_jerk",
    "occurrences",
    "primitive_graph",
    "push_duration",
    "push_set",
    "segment_motion",
    "smoothed_speed",
    "state_changes",
    "synthetic_push",
]
