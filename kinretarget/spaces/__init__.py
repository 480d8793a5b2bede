"""Kinematic spaces and the gestural language (seed 004, Chapter 3): see ``docs/spaces.md``.

The pieces, in the order a language is built:

- :mod:`~kinretarget.spaces.segment`: strokes (zero-velocity crossing, sum-of-squares velocity,
  zero-acceleration crossing), duration limits, continuity;
- :mod:`~kinretarget.spaces.encode`: strokes as via-point vectors on unit time (cubic splines) and back;
- :mod:`~kinretarget.spaces.spaces`: the binary hierarchy of kinematic spaces of a chain;
- :mod:`~kinretarget.spaces.cluster`: the clusterers (Fig. 3-6 with KD-trees, UPGMA), building the cluster
  trees of :mod:`~kinretarget.spaces.forest` (:class:`Forest`, and its lookup, Fig. 3-8);
- :mod:`~kinretarget.spaces.language`: :class:`GesturalLanguage` (validity, reconstruction, queries), with
  :mod:`~kinretarget.spaces.params` (its parameters), :mod:`~kinretarget.spaces.graphs` (links, transition
  graphs) and :mod:`~kinretarget.spaces.language_file` (its ``.npz`` file);
- :mod:`~kinretarget.spaces.analysis`: PCA reconstruction error and LLE/PCA topology (scikit-learn);
- :mod:`~kinretarget.spaces.search`: feature search and motor mimicry (``FeatureSearch``, ``mimic``), built on
  :mod:`~kinretarget.spaces.activation` (which primitives are candidates), :mod:`~kinretarget.spaces.chains`
  (chain kinematics, gaze plane, mirror joints), :mod:`~kinretarget.spaces.curves` (normalisation, F) and
  :mod:`~kinretarget.spaces.responses` (matches, responses, the moves between them);
- :mod:`~kinretarget.spaces.sequence`: paths of several movements answered by sequences of primitives;
- :mod:`~kinretarget.spaces.data`: motion files as torso-arm trajectories, 2-D paths from files.
"""

from kinretarget.spaces.activation import SearchParams
from kinretarget.spaces.analysis import (
    PcaCurve,
    TopologyComparison,
    lle_vs_pca,
    pca_reconstruction_error,
    topological_error,
)
from kinretarget.spaces.cluster import Clusterer, NearestPairs, Upgma
from kinretarget.spaces.encode import column, decode, encode, encode_stroke, spline_range, via_times
from kinretarget.spaces.forest import Forest, node_values
from kinretarget.spaces.language import (
    FORMAT_VERSION,
    GesturalLanguage,
    LanguageParams,
    Links,
    TransitionGraph,
    chain_limits,
)
from kinretarget.spaces.search import FeatureSearch, MimicResponse, mimic, search
from kinretarget.spaces.segment import (
    DEFAULT_CUTOFF,
    Segmenter,
    Strokes,
    SumOfSquares,
    ZeroAcceleration,
    ZeroVelocity,
    chain_positions,
    filtered_velocities,
    segment,
)
from kinretarget.spaces.sequence import SequenceResponse, mimic_sequence, split_path
from kinretarget.spaces.spaces import KinematicSpace, SpaceHierarchy, cog_chain

__all__ = [
    "DEFAULT_CUTOFF",
    "FORMAT_VERSION",
    "Clusterer",
    "FeatureSearch",
    "Forest",
    "GesturalLanguage",
    "KinematicSpace",
    "LanguageParams",
    "Links",
    "MimicResponse",
    "NearestPairs",
    "PcaCurve",
    "SearchParams",
    "Segmenter",
    "SequenceResponse",
    "SpaceHierarchy",
    "Strokes",
    "SumOfSquares",
    "TopologyComparison",
    "TransitionGraph",
    "Upgma",
    "ZeroAcceleration",
    "ZeroVelocity",
    "chain_limits",
    "chain_positions",
    "cog_chain",
    "column",
    "decode",
    "encode",
    "encode_stroke",
    "filtered_velocities",
    "lle_vs_pca",
    "mimic",
    "mimic_sequence",
    "node_values",
    "pca_reconstruction_error",
    "search",
    "segment",
    "spline_range",
    "split_path",
    "topological_error",
    "via_times",
]
