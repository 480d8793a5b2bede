"""Learning movement sequences without labels (seed 000): base primitives, specializers, sequence learners.

See ``docs/sequences.md``. The pieces, from the bottom (000 Fig. 1):

- :mod:`~kinretarget.sequences.params`: the layers' parameters (:class:`HierarchyParams` and its parts);
- :mod:`~kinretarget.sequences.primitives`: :class:`BasePrimitive`, the joints each owns (§3.1);
- :mod:`~kinretarget.sequences.segments`: locally linear models of joint velocities, segmentation by an
  error bound, online (:class:`OnlineSegmenter`) or whole (:func:`segment_movement`), :func:`reconstruct`;
- :mod:`~kinretarget.sequences.specializers`: :class:`SpecializerPool` (§3.2);
- :mod:`~kinretarget.sequences.hmm`: scaled forward-backward recursions; :mod:`~kinretarget.sequences.competition`:
  :class:`SequenceLearners`, HMMs in winner-takes-all competition (§3.3);
- :mod:`~kinretarget.sequences.hierarchy`: :class:`MovementSequences`, the three layers as a
  :class:`~kinretarget.learner.BehaviourLearner`; :mod:`~kinretarget.sequences.verdict` what it answers;
- :mod:`~kinretarget.sequences.model_file`: its ``.npz`` file;
- :mod:`~kinretarget.sequences.aerobic`: the synthetic aerobic sequences of the experiment (§4.3);
- :mod:`~kinretarget.sequences.plots`: :func:`plot_reconstruction` (Fig. 4);
- :mod:`~kinretarget.sequences.playback`: a learnt sequence played back as a joint trajectory
  (:func:`play`), made valid by the pose machinery (:func:`valid_motion`); :mod:`~kinretarget.sequences.memory`
  the timing it needs.
"""

from kinretarget.sequences.aerobic import (
    AEROBIC_POSES,
    AEROBIC_SEQUENCES,
    AerobicSequence,
    AerobicTiming,
    key_frames,
    perform,
    performance_trajectory,
)
from kinretarget.sequences.competition import SequenceLearners
from kinretarget.sequences.hierarchy import MovementSequences
from kinretarget.sequences.memory import PlaybackMemory
from kinretarget.sequences.model_file import FORMAT, FORMAT_VERSION
from kinretarget.sequences.params import HierarchyParams, LearnerParams, PrimitiveParams, SpecializerParams
from kinretarget.sequences.playback import (
    Playback,
    PlayedMovement,
    joint_dtw_distance,
    most_likely_symbols,
    play,
    valid_motion,
)
from kinretarget.sequences.primitives import (
    BasePrimitive,
    arm_primitives,
    frame_joints,
    frame_limits,
    make_primitive,
    neutral_frame,
    shoulder_primitives,
)
from kinretarget.sequences.segments import GramTable, OnlineSegmenter, Segment, reconstruct, segment_movement
from kinretarget.sequences.specializers import Activation, SpecializerPool
from kinretarget.sequences.verdict import Presentation, SequenceVerdict

__all__ = [
    "AEROBIC_POSES",
    "AEROBIC_SEQUENCES",
    "FORMAT",
    "FORMAT_VERSION",
    "Activation",
    "AerobicSequence",
    "AerobicTiming",
    "BasePrimitive",
    "GramTable",
    "HierarchyParams",
    "LearnerParams",
    "MovementSequences",
    "OnlineSegmenter",
    "Playback",
    "PlaybackMemory",
    "PlayedMovement",
    "Presentation",
    "PrimitiveParams",
    "Segment",
    "SequenceLearners",
    "SequenceVerdict",
    "SpecializerParams",
    "SpecializerPool",
    "arm_primitives",
    "frame_joints",
    "frame_limits",
    "joint_dtw_distance",
    "key_frames",
    "make_primitive",
    "most_likely_symbols",
    "neutral_frame",
    "perform",
    "performance_trajectory",
    "play",
    "reconstruct",
    "segment_movement",
    "shoulder_primitives",
    "valid_motion",
]
