"""Evaluating recognisers on labelled scene files: a trained model, training on synthetic scenes first (the
published protocol), or cross-validation on the labelled data itself."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from sklearn.model_selection import GroupKFold

from kbrec._errors import KbrecError
from kbrec.domain import DomainModel
from kbrec.features import FeatureExtractor, GraphFeatures
from kbrec.evaluation._metrics import EvaluationReport, evaluate_labels
from kbrec.recognizers import Recognizer, get_recognizer
from kbrec.scenes import ReadReport, SceneBatch, iter_scene_batches

__all__ = ["load_label_map", "label_resolver", "evaluate_model", "cross_validate", "feature_set_of"]


def load_label_map(path: str | Path) -> dict[str, str | None]:
    """A JSON object mapping a data set's labels to the domain's class names (or null: keep the object unscored)."""
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as exc:
        raise KbrecError(f"{path}: cannot read the label map ({exc}); it must be a JSON object such as "
                         '{"desk": "TableTop", "monitor": "ComputerScreen", "lamp": null}') from None
    if not isinstance(data, dict) or not all(isinstance(v, (str, type(None))) for v in data.values()):
        raise KbrecError(f"{path}: the label map must be a JSON object from labels to class names or null")
    return data


def label_resolver(domain: DomainModel, label_map: dict[str, str | None] | None = None) -> Callable[[str], str | None]:
    """Label -> class name: through the label map first, then the domain's names, labels and IRIs."""
    mapping = label_map or {}

    def resolve(label: str) -> str | None:
        if label in mapping:
            target = mapping[label]
            if target is None:
                return None
            label = target
        try:
            return domain.resolve_class(label).name
        except KeyError:
            return label  # the reader reports it as an unknown class, with the known ones

    return resolve


def feature_set_of(model: Recognizer, domain: DomainModel) -> str:
    """The domain's feature set whose features are the ones the model was trained on."""
    unary = tuple(getattr(model, "unary_names_", ()))
    pairwise = tuple(getattr(model, "pairwise_names_", ()))
    extractors = [FeatureExtractor(domain, fs.iri) for fs in domain.feature_sets]
    for fx in extractors:  # exactly the model's features first: a unary-only CRF must not get a set with pairwise ones
        if fx.unary_names == unary and fx.pairwise_names == pairwise:
            return fx.feature_set.iri
    for fx in extractors:  # a recogniser without pairwise features ignores those of the set
        if fx.unary_names == unary and not pairwise:
            return fx.feature_set.iri
    raise KbrecError(f"no feature set of domain {domain.name} has the model's features {list(unary + pairwise)}; "
                     "was the model trained for another ontology?")


def _batches(domain: DomainModel, scenes: str | Path, label_map: dict[str, str | None] | None, skip_invalid: bool,
             report: ReadReport, chunk_size: int = 2000):
    return iter_scene_batches(scenes, classes=domain.class_names, skip_invalid=skip_invalid, report=report,
                              resolve_label=label_resolver(domain, label_map), chunk_size=chunk_size, domain=domain)


def evaluate_model(model: Recognizer, domain: DomainModel, scenes: str | Path, *, label_map: dict[str, str | None] | None = None,
                   skip_invalid: bool = False, context: dict[str, Any] | None = None) -> EvaluationReport:
    """Predict every labelled scene of a file with a trained model and score it (streamed in chunks).

    ``context`` adds fields to the report (what model, which protocol)."""
    if tuple(getattr(model, "classes_", ())) != domain.class_names:
        raise KbrecError(f"the model's classes {list(getattr(model, 'classes_', ()))} are not domain {domain.name}'s")
    feature_set = feature_set_of(model, domain)
    extractor = FeatureExtractor(domain, feature_set)
    report = ReadReport()
    truth, predicted = [], []
    n_scenes = 0
    for batch in _batches(domain, scenes, label_map, skip_invalid, report):
        graphs = extractor.transform(batch)
        truth.append(graphs.labels)
        predicted.append(model.predict(graphs))
        n_scenes += batch.n_scenes
    if not truth:
        raise KbrecError(f"{scenes}: no scenes to evaluate")
    return evaluate_labels(np.concatenate(truth), np.concatenate(predicted), domain.class_names,
                           ontology=domain.ontology_iri, ontology_version=domain.version_iri,
                           feature_set=domain.feature_set(feature_set).notation, scenes_file=str(scenes),
                           n_scenes=n_scenes, skipped=report.skipped, **(context or {}))


def _group_keys(batch: SceneBatch, group_by: str | None) -> np.ndarray:
    if group_by is None:
        return np.arange(batch.n_scenes)
    keys = []
    for sid, meta in zip(batch.scene_ids, batch.metadata):
        if group_by not in meta:
            raise KbrecError(f"scene {sid!r} has no metadata field {group_by!r} to group folds by; add it to every "
                             "scene's \"metadata\" or drop --group-by")
        keys.append(str(meta[group_by]))
    return np.unique(np.array(keys), return_inverse=True)[1]


def cross_validate(domain: DomainModel, scenes: str | Path, *, folds: int = 5, group_by: str | None = None,
                   feature_set: str | None = None, recognizer: str = "crf", label_map: dict[str, str | None] | None = None,
                   skip_invalid: bool = False, **params: Any) -> EvaluationReport:
    """K-fold cross-validation on labelled scenes: train on the other folds, predict the held-out one, pool the
    predictions. ``group_by`` names a scene metadata field (e.g. the room): scenes sharing it stay in one fold."""
    if folds < 2:
        raise ValueError(f"folds must be at least 2, got {folds}")
    report = ReadReport()
    parts = list(_batches(domain, scenes, label_map, skip_invalid, report))
    if not parts:
        raise KbrecError(f"{scenes}: no scenes to cross-validate")
    batch = SceneBatch.concatenate(parts) if len(parts) > 1 else parts[0]
    extractor = FeatureExtractor(domain, feature_set)
    graphs = extractor.transform(batch)
    groups = _group_keys(batch, group_by)
    if len(np.unique(groups)) < folds:
        raise KbrecError(f"{len(np.unique(groups))} groups of scenes cannot fill {folds} folds; use fewer folds")
    predicted = np.full(len(graphs.labels), -1, dtype=np.int64)
    fold_of = np.zeros(batch.n_scenes, dtype=np.int64)
    per_fold = []
    for f, (train, test) in enumerate(GroupKFold(n_splits=folds).split(np.zeros(batch.n_scenes), groups=groups)):
        fold_of[test] = f
        keep_train = np.zeros(batch.n_scenes, bool)
        keep_train[train] = True
        model = get_recognizer(recognizer, **params).fit(_labelled(graphs.select_scenes(keep_train)))
        test_graphs = graphs.select_scenes(~keep_train)
        node_test = np.repeat(~keep_train, np.diff(graphs.node_ptr))
        predicted[node_test] = model.predict(test_graphs)
        per_fold.append(float(np.mean(predicted[node_test][test_graphs.labels >= 0] == test_graphs.labels[test_graphs.labels >= 0])))
    return evaluate_labels(graphs.labels, predicted, domain.class_names, ontology=domain.ontology_iri,
                           ontology_version=domain.version_iri, feature_set=extractor.feature_set.notation,
                           scenes_file=str(scenes), n_scenes=batch.n_scenes, protocol=f"{folds}-fold cross-validation",
                           group_by=group_by, fold_accuracy=[round(a, 6) for a in per_fold], skipped=report.skipped)


def _labelled(graphs: GraphFeatures) -> GraphFeatures:
    """Training needs every node labelled: scenes with an unlabelled object are left out of training."""
    unlabelled = np.zeros(graphs.n_scenes, bool)
    scene_of = np.repeat(np.arange(graphs.n_scenes), np.diff(graphs.node_ptr))
    unlabelled[scene_of[graphs.labels < 0]] = True
    return graphs if not unlabelled.any() else graphs.select_scenes(~unlabelled)
