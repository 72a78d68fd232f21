"""Features: the registry of computations bound to the ontology's feature individuals, edges and extraction."""

from kbrec.features import _computations  # noqa: F401  (registers the computations)
from kbrec.features._affinity import UNSTATED_WEIGHT, data_affinity, expected_counts, neighbour_counts, pooled_affinity
from kbrec.features._edges import context_edges
from kbrec.features._extract import FeatureExtractor, GraphFeatures, scene_edges, unary_values
from kbrec.features._registry import PAIRWISE, UNARY, FeatureContext
from kbrec.features._shaping import log_shaped

__all__ = ["FeatureContext", "FeatureExtractor", "GraphFeatures", "PAIRWISE", "UNARY", "UNSTATED_WEIGHT",
           "context_edges", "data_affinity", "expected_counts", "log_shaped", "neighbour_counts", "pooled_affinity", "scene_edges",
           "unary_values"]
