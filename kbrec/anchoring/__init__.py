"""Anchoring and online recognition: a persistent world model of anchors, detection matching (SVM + Hungarian),
scene graphs that reach beyond the camera's view, and joint recognition with the CRF."""

from kbrec.anchoring._observations import ObservationBank
from kbrec.anchoring._planner import Change, anchors_to_batch
from kbrec.anchoring._detections import DetectionError, Detections, check_detections
from kbrec.anchoring._matcher import PAIR_FEATURES, AnchorMatcher, pair_features, simulated_pairs
from kbrec.anchoring._train import train_crf, train_matcher
from kbrec.anchoring._records import Anchor, FrameResult, RecognisedObject, WorldParams
from kbrec.anchoring._world import World

__all__ = [
    "Anchor",
    "AnchorMatcher",
    "Change",
    "DetectionError",
    "Detections",
    "FrameResult",
    "ObservationBank",
    "PAIR_FEATURES",
    "RecognisedObject",
    "World",
    "anchors_to_batch",
    "WorldParams",
    "check_detections",
    "pair_features",
    "simulated_pairs",
    "train_crf",
    "train_matcher",
]
