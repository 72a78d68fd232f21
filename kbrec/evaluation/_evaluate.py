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
from kbrec.evaluation._screen import FeatureScreen, mask_measured, screen_measured
from kbrec.recognizers import Recognizer, get_recognizer
from kbrec.scenes import FeatureMap, ReadReport, SceneBatch, iter_scene_batches

__all__ = ["load_label_map", "label_resolver", "evaluate_model", "cross_validate", "extractor_for", "feature_set_of"]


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


def extractor_for(model: Recognizer, domain: DomainModel) -> FeatureExtractor:
    """The feature extractor that gives ``model`` the features it was trained on: its feature set, its representation."""
    return FeatureExtractor(domain, feature_set_of(model, domain),
                            representation=getattr(model, "representation_", "raw"))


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
             report: ReadReport, chunk_size: int = 2000, feature_map: FeatureMap | None = None):
    return iter_scene_batches(scenes, classes=domain.class_names, skip_invalid=skip_invalid, report=report,
                              resolve_label=label_resolver(domain, label_map), chunk_size=chunk_size, domain=domain,
                              feature_map=feature_map)


def evaluate_model(model: Recognizer, domain: DomainModel, scenes: str | Path, *, label_map: dict[str, str | None] | None = None,
                   skip_invalid: bool = False, context: dict[str, Any] | None = None,
                   feature_map: FeatureMap | None = None) -> EvaluationReport:
    """Predict every labelled scene of a file with a trained model and score it (streamed in chunks).

    ``context`` adds fields to the report (what model, which protocol)."""
    if tuple(getattr(model, "classes_", ())) != domain.class_names:
        raise KbrecError(f"the model's classes {list(getattr(model, 'classes_', ()))} are not domain {domain.name}'s")
    extractor = extractor_for(model, domain)
    feature_set = extractor.feature_set.iri
    report = ReadReport()
    truth, predicted, probabilities = [], [], []
    n_scenes, unconverged, with_edges = 0, 0, 0
    screens: list[FeatureScreen] | None = None
    for batch in _batches(domain, scenes, label_map, skip_invalid, report, feature_map=feature_map):
        if screens is None:  # a model that knows the features only from the ontology: test them on the file first
            screens = screen_measured(model, extractor, batch)[0] if _trained_on_ontology(model) else []
        batch = mask_measured(batch, [s.feature for s in screens if s.set_aside])
        graphs = extractor.transform(batch)
        truth.append(graphs.labels)
        labels, proba, not_converged, edged = infer_labels(model, graphs)
        predicted.append(labels)
        probabilities.append(proba)
        unconverged += not_converged
        with_edges += edged
        n_scenes += batch.n_scenes
    if not truth:
        raise KbrecError(f"{scenes}: no scenes to evaluate")
    inference = {"bp_unconverged_scenes": unconverged, "scenes_with_edges": with_edges} if with_edges else {}
    return evaluate_labels(np.concatenate(truth), np.concatenate(predicted), domain.class_names,
                           probabilities=np.concatenate(probabilities), ontology=domain.ontology_iri,
                           ontology_version=domain.version_iri, feature_set=domain.feature_set(feature_set).notation,
                           scenes_file=str(scenes), n_scenes=n_scenes, skipped=report.skipped,
                           feature_screens=[s.note() for s in screens or []], **inference, **(context or {}))


def infer_labels(model: Recognizer, graphs: GraphFeatures) -> tuple[np.ndarray, np.ndarray, int, int]:
    """Labels, probabilities, and (scenes BP did not converge on, scenes with edges): a CRF's ``infer`` gives all in
    one pass; another recogniser its ``predict`` and ``predict_proba``."""
    if hasattr(model, "infer"):
        result = model.infer(graphs)
        return result.labels, result.probabilities, result.unconverged_scenes, result.scenes_with_edges
    return model.predict(graphs), model.predict_proba(graphs), 0, 0


def _trained_on_ontology(model: Recognizer) -> bool:
    """Whether ``model`` learned the measured features from the ontology's synthetic scenes (not from the sensor)."""
    return getattr(model, "training_source_", None) == "synthetic"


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
                   skip_invalid: bool = False, random_state: int = 0, baselines: bool = False,
                   representation: str = "ontology", feature_map: FeatureMap | None = None,
                   **params: Any) -> EvaluationReport:
    """K-fold cross-validation on labelled scenes: train on the other folds, predict the held-out one, pool the
    predictions. ``group_by`` names a scene metadata field (e.g. the room): scenes sharing it stay in one fold, and
    in the recogniser's own validation folds within the training folds. ``random_state`` seeds the recogniser (its
    validation folds), so that a cross-validation gives the same figure every time.

    ``baselines`` also runs, on the same folds and features, the CRF without context (its unary part alone),
    kbrec's local recogniser (a logistic regression) and scikit-learn's RandomForest (300 trees): their micro
    accuracies go into the report's ``baselines``."""
    if folds < 2:
        raise ValueError(f"folds must be at least 2, got {folds}")
    report = ReadReport()
    parts = list(_batches(domain, scenes, label_map, skip_invalid, report, feature_map=feature_map))
    if not parts:
        raise KbrecError(f"{scenes}: no scenes to cross-validate")
    batch = SceneBatch.concatenate(parts) if len(parts) > 1 else parts[0]
    extractor = FeatureExtractor(domain, feature_set, representation=representation)
    graphs = extractor.transform(batch)
    groups = _group_keys(batch, group_by)
    if len(np.unique(groups)) < folds:
        raise KbrecError(f"{len(np.unique(groups))} groups of scenes cannot fill {folds} folds; use fewer folds")
    splits = list(GroupKFold(n_splits=folds).split(np.zeros(batch.n_scenes), groups=groups))

    def make() -> Recognizer:
        model = get_recognizer(recognizer, **params)
        if getattr(model, "random_state", 0) is None:
            model.random_state = random_state
        return model

    predicted, probabilities, per_fold, notes, bp = _cross_predict(make, graphs, groups, splits)
    context: dict[str, Any] = {"bp_unconverged_scenes": bp[0], "scenes_with_edges": bp[1]} if bp[1] else {}
    if baselines:
        context["baselines"] = _baselines(graphs, groups, splits, random_state)
    return evaluate_labels(graphs.labels, predicted, domain.class_names, probabilities=probabilities,
                           ontology=domain.ontology_iri, ontology_version=domain.version_iri,
                           feature_set=extractor.feature_set.notation, representation=representation,
                           scenes_file=str(scenes), n_scenes=batch.n_scenes, protocol=f"{folds}-fold cross-validation",
                           group_by=group_by, fold_accuracy=[round(a, 6) for a in per_fold], fold_training=notes,
                           skipped=report.skipped, **context)


def _cross_predict(make: Callable[[], Recognizer], graphs: GraphFeatures, groups: np.ndarray,
                   splits: list) -> tuple[np.ndarray, np.ndarray, list[float], list[str], tuple[int, int]]:
    """Held-out predictions and probabilities of every node, per-fold accuracies, what each fold's training chose,
    and (scenes BP did not converge on, scenes with edges)."""
    predicted = np.full(len(graphs.labels), -1, dtype=np.int64)
    probabilities = np.zeros((len(graphs.labels), len(graphs.class_names)))
    per_fold, notes = [], []
    unconverged = with_edges = 0
    for train, _ in splits:
        keep_train = np.zeros(graphs.n_scenes, bool)
        keep_train[train] = True
        train_graphs, train_groups = _labelled(graphs.select_scenes(keep_train), groups[keep_train])
        model = make()
        model = model.fit(train_graphs, groups=train_groups) if _takes_groups(model) else model.fit(train_graphs)
        if hasattr(model, "selection_"):
            notes.append(model.selection_.summary())
        test_graphs = graphs.select_scenes(~keep_train)
        node_test = np.repeat(~keep_train, np.diff(graphs.node_ptr))
        predicted[node_test], probabilities[node_test], not_converged, edged = infer_labels(model, test_graphs)
        unconverged += not_converged
        with_edges += edged
        labelled = test_graphs.labels >= 0
        per_fold.append(float(np.mean(predicted[node_test][labelled] == test_graphs.labels[labelled])))
    return predicted, probabilities, per_fold, notes, (unconverged, with_edges)


def _baselines(graphs: GraphFeatures, groups: np.ndarray, splits: list, random_state: int) -> dict[str, float]:
    """Micro accuracies of the no-context baselines on the same folds and features."""
    from sklearn.ensemble import RandomForestClassifier

    from kbrec.recognizers import CRFRecognizer, LocalRecognizer

    labelled = graphs.labels >= 0
    out = {}
    for name, make in (("kbrec CRF, unary part only (no context)",
                        lambda: CRFRecognizer(context="none", random_state=random_state)),
                       ("kbrec local recogniser (logistic regression)", LocalRecognizer)):
        predicted = _cross_predict(make, graphs, groups, splits)[0]
        out[name] = round(float(np.mean(predicted[labelled] == graphs.labels[labelled])), 6)
    columns = np.nan_to_num(graphs.unary_columns(), nan=0.0)
    predicted = np.full(len(graphs.labels), -1)
    node_fold = np.repeat(np.arange(graphs.n_scenes), np.diff(graphs.node_ptr))
    for train, test in splits:
        fit_nodes = np.isin(node_fold, train) & labelled
        forest = RandomForestClassifier(n_estimators=300, random_state=random_state, n_jobs=1)
        forest.fit(columns[fit_nodes], graphs.labels[fit_nodes])
        test_nodes = np.isin(node_fold, test)
        predicted[test_nodes] = forest.predict(columns[test_nodes])
    out["scikit-learn RandomForest, 300 trees (no context)"] = round(
        float(np.mean(predicted[labelled] == graphs.labels[labelled])), 6)
    return out


def _labelled(graphs: GraphFeatures, groups: np.ndarray) -> tuple[GraphFeatures, np.ndarray]:
    """Training needs every node labelled: scenes with an unlabelled object are left out of training."""
    unlabelled = np.zeros(graphs.n_scenes, bool)
    scene_of = np.repeat(np.arange(graphs.n_scenes), np.diff(graphs.node_ptr))
    unlabelled[scene_of[graphs.labels < 0]] = True
    return (graphs, groups) if not unlabelled.any() else (graphs.select_scenes(~unlabelled), groups[~unlabelled])


def _takes_groups(model: Recognizer) -> bool:
    """Whether ``fit`` accepts ``groups`` (the grouped validation of its own regularisation)."""
    import inspect

    return "groups" in inspect.signature(model.fit).parameters
