"""Recognising and learning demonstrated behaviours (003 §5): behaviours, online DTW, repertoire, recogniser.

See ``docs/recognition.md``. The pieces, from the bottom:

- :mod:`~kinretarget.recognition.behaviour`: :class:`Behaviour` and the two encodings (grid cells, wrist paths);
- :mod:`~kinretarget.recognition.features`: what is compared (:class:`StyleFeatures`, :class:`RawFeatures`);
- :mod:`~kinretarget.recognition.dtw`: offline and online (open-end) DTW, one compiled kernel for a whole repertoire
  (:mod:`~kinretarget.recognition.dtw_kernels`);
- :mod:`~kinretarget.recognition.repertoire`: :class:`Repertoire` and its ``.npz`` file format;
- :mod:`~kinretarget.recognition.novelty`: when a performance is new (:class:`SpreadRule`, :class:`ConfidenceRule`);
- :mod:`~kinretarget.recognition.discriminant`: which gesture the distances point at, learnt across performers
  (:class:`CrossPerformerDiscriminant`, :class:`NearestExemplar`);
- :mod:`~kinretarget.recognition.recognizer`: :class:`Recognizer` (confidences, novelty, learning);
- :mod:`~kinretarget.recognition.frontend`: :class:`FrontEnd`, demonstrations retargeted into behaviours.
"""

from kinretarget.recognition.behaviour import (
    Behaviour,
    Encoding,
    clean_cells,
    clean_cells_frames,
    encode_cells,
    encode_paths,
    outlier_frames,
    paths_frames,
    shoulder_frame_paths,
)
from kinretarget.recognition.discriminant import CrossPerformerDiscriminant, DistanceCorrection, NearestExemplar
from kinretarget.recognition.dtw import DtwResult, DtwTrace, OnlineDtw, dtw_distance, pairwise_distances
from kinretarget.recognition.features import Features, RawFeatures, StyleFeatures, default_features
from kinretarget.recognition.frontend import DEFAULT_RATE, FrontEnd, Observation, behaviour_from_report, grid_id
from kinretarget.recognition.novelty import ConfidenceRule, SpreadRule
from kinretarget.recognition.recognizer import (
    Recognition,
    Recognizer,
    confidences_of,
    repertoire_tau,
)
from kinretarget.recognition.repertoire import FORMAT_VERSION, Repertoire

__all__ = [
    "DEFAULT_RATE",
    "FORMAT_VERSION",
    "Behaviour",
    "ConfidenceRule",
    "CrossPerformerDiscriminant",
    "DistanceCorrection",
    "DtwResult",
    "DtwTrace",
    "Encoding",
    "Features",
    "FrontEnd",
    "NearestExemplar",
    "Observation",
    "OnlineDtw",
    "RawFeatures",
    "Recognition",
    "Recognizer",
    "Repertoire",
    "SpreadRule",
    "StyleFeatures",
    "behaviour_from_report",
    "clean_cells",
    "clean_cells_frames",
    "confidences_of",
    "default_features",
    "dtw_distance",
    "encode_cells",
    "encode_paths",
    "grid_id",
    "outlier_frames",
    "pairwise_distances",
    "paths_frames",
    "repertoire_tau",
    "shoulder_frame_paths",
]
