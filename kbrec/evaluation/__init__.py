"""Evaluation: the published metrics, reports as text, JSON and PNG, model evaluation and cross-validation."""

from kbrec.evaluation._evaluate import (cross_validate, evaluate_model, extractor_for, feature_set_of, label_resolver,
                                        load_label_map)
from kbrec.evaluation._screen import FeatureScreen, mask_measured, screen_measured
from kbrec.evaluation._metrics import EvaluationReport, confusion_matrix, evaluate_labels
from kbrec.evaluation._plots import write_plots
from kbrec.evaluation._refined import (calibrate_on, cross_validate_refined, labelled_scenes, refine_and_train,
                                      resolve_cooccurrence)

__all__ = ["EvaluationReport", "FeatureScreen", "calibrate_on", "confusion_matrix", "cross_validate", "cross_validate_refined",
           "evaluate_labels", "evaluate_model", "extractor_for", "feature_set_of", "label_resolver", "labelled_scenes",
           "load_label_map", "mask_measured", "refine_and_train", "resolve_cooccurrence", "screen_measured", "write_plots"]
