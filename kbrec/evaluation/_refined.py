"""The published comparison on real data, with refinement: a CRF trained only on synthetic scenes of an ontology that
``kbrec refine`` fitted to labelled training scenes, against the CRF trained on those same real objects.

In cross-validation every fold refines on its training folds only (the held-out rooms never touch the ontology),
writes the refined ontology as ``kbrec refine`` would, loads it back, samples synthetic scenes from it, trains, and
recognises the held-out fold the way a deployed synthetic-trained model does (measured features screened first).
"""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from kbrec._errors import KbrecError
from kbrec.domain import DomainModel, load_domain
from kbrec.evaluation._evaluate import _batches, _group_keys, cross_validate, extractor_for, infer_labels
from kbrec.evaluation._metrics import EvaluationReport, evaluate_labels
from kbrec.evaluation._screen import mask_measured, screen_measured
from kbrec.features import GraphFeatures
from kbrec.recognizers import Recognizer, train
from kbrec.refinement import DEFAULT_PRIOR_WEIGHT, estimate_refinement, write_refined
from kbrec.scenes import FeatureMap, ReadReport, SceneBatch

__all__ = ["labelled_scenes", "refine_and_train", "calibrate_on", "cross_validate_refined", "resolve_cooccurrence"]


def resolve_cooccurrence(params: dict[str, Any], domain: DomainModel) -> dict[str, Any]:
    """CRF parameters with ``cooccurrence='auto'`` made concrete for ``domain``: 'stated' where it states neighbour
    affinities (a refined ontology) and training is staged, 'learned' otherwise; other values as they are."""
    if params.get("cooccurrence") != "auto":
        return params
    stated = bool(domain.affinities) and params.get("training", "staged") == "staged"
    return params | {"cooccurrence": "stated" if stated else "learned"}


def labelled_scenes(domain: DomainModel, scenes: str | Path, *, label_map: dict[str, str | None] | None = None,
                    skip_invalid: bool = False, feature_map: FeatureMap | None = None) -> tuple[SceneBatch, ReadReport]:
    """A whole labelled scene file as one batch of ``domain``'s classes (labels through ``label_map``)."""
    report = ReadReport()
    parts = list(_batches(domain, scenes, label_map, skip_invalid, report, feature_map=feature_map))
    if not parts:
        raise KbrecError(f"{scenes}: no scenes in the file")
    return (SceneBatch.concatenate(parts) if len(parts) > 1 else parts[0]), report


def refine_and_train(domain: DomainModel, batch: SceneBatch, folder: str | Path, *, n_synthetic: int, random_state: int,
                     prior_weight: float = DEFAULT_PRIOR_WEIGHT, data_file: str | Path | None = None,
                     feature_set: str | None = None, representation: str = "ontology",
                     **params: Any) -> tuple[Recognizer, DomainModel]:
    """Refine ``domain`` on ``batch``, write the refined ontology into ``folder``, load it, and train a CRF on
    ``n_synthetic`` synthetic scenes of it: the model and the refined domain model. ``cooccurrence='auto'`` is
    resolved against the refined ontology (:func:`resolve_cooccurrence`)."""
    refinement = estimate_refinement(domain, batch, prior_weight=prior_weight)
    path = write_refined(refinement, Path(folder) / f"{domain.name}-refined.owl", data_file=data_file)
    refined = load_domain(path)
    model, _, _ = train(refined, n_scenes=n_synthetic, random_state=random_state, feature_set=feature_set,
                        representation=representation, **resolve_cooccurrence(params, refined))
    return model, refined


def _screened_graphs(model: Recognizer, domain: DomainModel, batch: SceneBatch) -> tuple[GraphFeatures, list[str]]:
    """Real scenes as a synthetic-trained model reads them: measured features it cannot trust set aside first."""
    extractor = extractor_for(model, domain)
    screens = screen_measured(model, extractor, batch)[0]
    graphs = extractor.transform(mask_measured(batch, [s.feature for s in screens if s.set_aside]))
    return graphs, [s.note() for s in screens if s.set_aside]


def calibrate_on(model: Recognizer, domain: DomainModel, batch: SceneBatch, *, group_by: str | None = None) -> Recognizer:
    """A synthetic-trained CRF's temperature (and a stated co-occurrence bias's strength) refitted on labelled real
    scenes (``CRFRecognizer.recalibrate``), read as it will read real scenes; ``group_by``: the scene metadata field
    whose scenes are held out together while the strength is chosen (each scene alone without it). Other
    recognisers are returned as they are."""
    if hasattr(model, "recalibrate"):
        model.recalibrate(_screened_graphs(model, domain, batch)[0], groups=_group_keys(batch, group_by))
    return model


def _recognise(model: Recognizer, domain: DomainModel, batch: SceneBatch) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """Labels and probabilities of a synthetic-trained model on real scenes, measured features screened first."""
    graphs, screened = _screened_graphs(model, domain, batch)
    labels, probabilities, _, _ = infer_labels(model, graphs)
    return labels, probabilities, screened


def cross_validate_refined(domain: DomainModel, scenes: str | Path, *, folds: int = 5, group_by: str | None = None,
                           n_synthetic: int = 1500, random_state: int = 0, prior_weight: float = DEFAULT_PRIOR_WEIGHT,
                           feature_set: str | None = None, label_map: dict[str, str | None] | None = None,
                           skip_invalid: bool = False, feature_map: FeatureMap | None = None,
                           representation: str = "ontology", real_trained: bool = True, calibrate: bool = True,
                           **params: Any) -> EvaluationReport:
    """Grouped K-fold cross-validation of refine -> synthesise -> train, and beside it (``real_trained``) the CRF
    trained directly on the same folds' real objects (``kbrec.evaluation.cross_validate``, same folds).
    ``calibrate``: the synthetic-trained CRF's temperature is refitted on the training folds' real objects, the
    ones refinement fitted the ontology to (see :func:`calibrate_on`), and with ``cooccurrence='stated'`` the
    strength of the neighbour affinities refinement wrote, each group of the training folds held out in turn."""
    from sklearn.model_selection import GroupKFold

    batch, report = labelled_scenes(domain, scenes, label_map=label_map, skip_invalid=skip_invalid, feature_map=feature_map)
    groups = _group_keys(batch, group_by)
    if len(np.unique(groups)) < folds:
        raise KbrecError(f"{len(np.unique(groups))} groups of scenes cannot fill {folds} folds; use fewer folds")
    splits = list(GroupKFold(n_splits=folds).split(np.zeros(batch.n_scenes), groups=groups))
    truth = batch.labels
    predicted = np.full(batch.n_nodes, -1, dtype=np.int64)
    probabilities = np.zeros((batch.n_nodes, len(domain.class_names)))
    node_scene = batch.scene_of
    per_fold, notes, set_aside = [], [], []
    with tempfile.TemporaryDirectory(prefix="kbrec-refine-cv-") as tmp:
        for k, (train_scenes, test_scenes) in enumerate(splits):
            fold = Path(tmp) / f"fold-{k}"
            fold.mkdir()
            training = SceneBatch.concatenate([batch], select=train_scenes.tolist())
            model, refined = refine_and_train(domain, training, fold, n_synthetic=n_synthetic, random_state=random_state,
                                              prior_weight=prior_weight, data_file=scenes, feature_set=feature_set,
                                              representation=representation, **params)
            if calibrate:
                calibrate_on(model, refined, training, group_by=group_by)
            labels, probs, screened = _recognise(model, refined, SceneBatch.concatenate([batch], select=test_scenes.tolist()))
            nodes = np.isin(node_scene, test_scenes)
            predicted[nodes], probabilities[nodes] = labels, probs
            known = truth[nodes] >= 0
            per_fold.append(float(np.mean(labels[known] == truth[nodes][known])))
            if hasattr(model, "selection_"):
                refitted = f"; refitted on the training folds' real objects: {model.temperature_:.2f}" if calibrate else ""
                notes.append(model.selection_.summary() + refitted)
            set_aside += [f"fold {k + 1}: {line}" for line in screened]
    stated = getattr(model, "cooccurrence", "learned") == "stated"  # as the (last) fold's training resolved it
    context: dict[str, Any] = {"evaluated": f"CRF trained on {n_synthetic} synthetic scenes of the ontology refined on "
                                            f"the training folds (seed {random_state})"
                                            + ("; its co-occurrence bias the refined neighbour affinities" if stated else ""),
                               "refinement_prior_weight": prior_weight,
                               "calibrated_on": "the training folds' real objects" if calibrate else "synthetic scenes"}
    if real_trained:  # the published comparison: its co-occurrence learned from the real objects themselves
        real = cross_validate(domain, scenes, folds=folds, group_by=group_by, feature_set=feature_set, label_map=label_map,
                              skip_invalid=skip_invalid, random_state=random_state, representation=representation,
                              feature_map=feature_map, **(params | {"cooccurrence": "learned"}))
        context["baselines"] = {"kbrec CRF trained on the same folds' real objects": round(real.micro_recall, 6)}
    return evaluate_labels(truth, predicted, domain.class_names, probabilities=probabilities, ontology=domain.ontology_iri,
                           ontology_version=domain.version_iri, feature_set=domain.feature_set(feature_set).notation,
                           representation=representation, scenes_file=str(scenes), n_scenes=batch.n_scenes,
                           protocol=f"{folds}-fold cross-validation, refined on the training folds", group_by=group_by,
                           fold_accuracy=[round(a, 6) for a in per_fold], fold_training=notes,
                           feature_screens=set_aside, skipped=report.skipped, **context)
