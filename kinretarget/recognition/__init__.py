"""Recognising and learning demonstrated behaviours (003 §5): behaviours, online DTW, repertoire, recogniser.

See ``docs/recognition.md``. The pieces, from the bottom:

- :mod:`~kinretarget.recognition.behaviour`: :class:`Behaviour` and the two encodings (grid cells, wrist paths);
- :mod:`~kinretarget.recognition.dtw`: offline and online (open-end) DTW, one compiled kernel for a whole repertoire;
- :mod:`~kinretarget.recognition.repertoire`: :class:`Repertoire` and its ``.npz`` file format;
- :mod:`~kinretarget.recognition.recognizer`: :class:`Recognizer` (confidences, novelty, learning).
"""

from kinretarget.recognition.behaviour import (
    Behaviour,
    Encoding,
    clean_cells,
    encode_cells,
    encode_paths,
    outlier_frames,
    shoulder_frame_paths,
)
from kinretarget.recognition.dtw import DtwResult, DtwTrace, OnlineDtw, dtw_distance, pairwise_distances
from kinretarget.recognition.recognizer import Recognition, Recognizer, confidences_of, repertoire_tau
from kinretarget.recognition.repertoire import FORMAT_VERSION, Repertoire

__all__ = [
    "FORMAT_VERSION",
    "Behaviour",
    "DtwResult",
    "DtwTrace",
    "Encoding",
    "OnlineDtw",
    "Recognition",
    "Recognizer",
    "Repertoire",
    "clean_cells",
    "confidences_of",
    "dtw_distance",
    "encode_cells",
    "encode_paths",
    "outlier_frames",
    "pairwise_distances",
    "repertoire_tau",
    "shoulder_frame_paths",
]
