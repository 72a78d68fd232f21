"""Recognisers: the contract and registry, the CRF (default) and the local no-context baseline, and inference."""

from kbrec.recognizers._crf import CRFRecognizer
from kbrec.recognizers._inference import BPResult, exact_map, exact_marginals, graph_coloring, icm, loopy_bp, scores
from kbrec.recognizers._local import LocalRecognizer
from kbrec.recognizers._registry import ENTRY_POINT_GROUP, Recognizer, available_recognizers, get_recognizer, load_model
from kbrec.recognizers._train import TrainingReport, train

__all__ = [
    "BPResult",
    "CRFRecognizer",
    "ENTRY_POINT_GROUP",
    "LocalRecognizer",
    "Recognizer",
    "available_recognizers",
    "exact_map",
    "exact_marginals",
    "get_recognizer",
    "graph_coloring",
    "icm",
    "load_model",
    "loopy_bp",
    "scores",
    "train",
    "TrainingReport",
]
