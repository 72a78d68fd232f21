"""Recognisers: the contract and registry, the CRF (default) and the local no-context baseline, and inference;
what an estimator written elsewhere (kbrec's point recogniser and anchor matcher, a plugin) builds on: the estimator
base with its fitted check and model files (:class:`ModelFileEstimator`, on :mod:`kbrec.recognizers.model_file`),
input checks, standardisation and the training report."""

from kbrec.recognizers._crf import CRFRecognizer
from kbrec.recognizers._estimator import ModelFileEstimator
from kbrec.recognizers._inference import BPResult, exact_map, exact_marginals, graph_coloring, icm, loopy_bp, scores
from kbrec.recognizers._local import LocalRecognizer
from kbrec.recognizers._registry import ENTRY_POINT_GROUP, Recognizer, available_recognizers, get_recognizer, load_model
from kbrec.recognizers._preprocess import Standardizer
from kbrec.recognizers._train import TrainingReport, train
from kbrec.recognizers._validation import check_graphs, check_params

__all__ = [
    "BPResult",
    "CRFRecognizer",
    "ENTRY_POINT_GROUP",
    "LocalRecognizer",
    "ModelFileEstimator",
    "Recognizer",
    "Standardizer",
    "available_recognizers",
    "check_graphs",
    "check_params",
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
