"""Metrics against hand-computed examples, label maps, grouped folds, the JSON report and the plots."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import pytest

from kbrec import load_domain
from kbrec._errors import KbrecError
from kbrec.evaluation import cross_validate, evaluate_labels, evaluate_model, load_label_map, write_plots
from kbrec.recognizers import train
from kbrec.scenes import make_header, read_scenes, scene_dicts
from kbrec.synth import generate_scenes, write_synthetic

CLASSES = ("a", "b", "c", "d")


def test_metrics_on_a_hand_computed_unbalanced_example() -> None:
    # 8 objects of class a, 2 of b; the model calls 7 a's "a", one a "b", and both b's "a".
    truth = np.array([0] * 8 + [1] * 2)
    predicted = np.array([0] * 7 + [1] + [0] * 2)
    r = evaluate_labels(truth, predicted, CLASSES)
    assert r.confusion[:2, :2].tolist() == [[7, 1], [2, 0]]
    assert r.precision[0] == pytest.approx(7 / 9) and r.recall[0] == pytest.approx(7 / 8)
    assert r.precision[1] == 0.0 and r.recall[1] == 0.0
    assert np.isnan(r.precision[2]) and np.isnan(r.recall[2])  # absent from truth and predictions: left out
    assert r.micro_precision == r.micro_recall == pytest.approx(0.7)
    assert r.macro_precision == pytest.approx((7 / 9 + 0) / 2)
    assert r.macro_recall == pytest.approx((7 / 8 + 0) / 2)
    assert r.micro_precision != pytest.approx(r.macro_precision)  # unbalanced: micro and macro differ
    p, q = r.macro_precision, r.macro_recall
    assert r.f_measure == pytest.approx(2 * p * q / (p + q))


def test_class_predicted_but_absent_and_class_never_predicted() -> None:
    r = evaluate_labels(np.array([0, 0, 1]), np.array([0, 2, 0]), CLASSES)
    assert r.precision[1] == 0.0 and r.recall[1] == 0.0          # b occurs, never predicted: precision 0
    assert r.precision[2] == 0.0 and np.isnan(r.recall[2])       # c predicted, absent: recall undefined
    assert r.macro_recall == pytest.approx((0.5 + 0.0) / 2)
    assert evaluate_labels(np.array([], dtype=int), np.array([], dtype=int), CLASSES).f_measure == 0.0


def test_micro_precision_equals_micro_recall_with_one_class_per_object() -> None:
    rng = np.random.default_rng(0)
    truth, predicted = rng.integers(0, 4, 500), rng.integers(0, 4, 500)
    r = evaluate_labels(truth, predicted, CLASSES)
    assert r.micro_precision == r.micro_recall == pytest.approx(np.mean(truth == predicted))


def test_unlabelled_objects_are_not_scored() -> None:
    r = evaluate_labels(np.array([0, -1, 1]), np.array([0, 1, 1]), CLASSES)
    assert r.n_objects == 2 and r.correct == 2


def test_json_report_fields_and_plots(tmp_path: Path) -> None:
    r = evaluate_labels(np.array([0, 0, 1, 2]), np.array([0, 1, 1, 2]), CLASSES, ontology="o", feature_set="#2")
    data = json.loads(json.dumps(r.to_dict()))
    assert data["format"] == "kbrec-evaluation" and data["version"] == 1 and data["feature_set"] == "#2"
    for key in ("micro_precision", "micro_recall", "macro_precision", "macro_recall", "f_measure", "per_class", "confusion"):
        assert key in data
    assert data["per_class"]["d"] == {"precision": None, "recall": None, "support": 0, "predicted": 0, "unknown": 0}
    paths = write_plots(r, tmp_path / "plots")
    import matplotlib.image

    for path in paths:
        image = matplotlib.image.imread(path)
        assert image.shape[0] > 100 and image.shape[1] > 100 and image.std() > 0


@pytest.fixture(scope="module")
def office_model():
    office = load_domain("office")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model, _, _ = train(office, n_scenes=600, random_state=0)
    return office, model


def test_evaluate_a_model_on_a_scene_file(tmp_path: Path, office_model) -> None:
    office, model = office_model
    path = tmp_path / "test.jsonl"
    write_synthetic(office, 150, path, random_state=9, progress=False)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        report = evaluate_model(model, office, path)
    assert report.n_objects == read_scenes(path).n_nodes and report.micro_precision > 0.85
    assert report.context["feature_set"] == "#2" and report.context["n_scenes"] == 150


def test_label_map_and_skipping_foreign_labels(tmp_path: Path, office_model) -> None:
    office, model = office_model
    batch = generate_scenes(office, 40, random_state=3)
    rename = {"TableTop": "desk", "ComputerScreen": "monitor", "Wall": "plant"}
    lines = [json.dumps(make_header(classes=None))]
    for scene in scene_dicts(batch):
        for obj in scene["objects"]:
            obj["label"] = rename.get(obj["label"], obj["label"])
        lines.append(json.dumps(scene))
    foreign = tmp_path / "foreign.jsonl"
    foreign.write_text("\n".join(lines) + "\n")
    with pytest.raises(KbrecError, match="unknown class 'desk'"):
        evaluate_model(model, office, foreign)
    mapping = tmp_path / "map.json"
    mapping.write_text(json.dumps({"desk": "TableTop", "monitor": "ComputerScreen", "plant": None}))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        report = evaluate_model(model, office, foreign, label_map=load_label_map(mapping))
    walls = int(np.sum(batch.labels == office.class_names.index("Wall")))
    assert report.n_objects == batch.n_nodes - walls  # "plant" objects stay in the scenes but are not scored
    bad = tmp_path / "bad.json"
    bad.write_text("[1, 2]")
    with pytest.raises(KbrecError, match="label map must be a JSON object"):
        load_label_map(bad)


def test_grouped_folds_never_split_a_group(tmp_path: Path) -> None:
    office = load_domain("office")
    batch = generate_scenes(office, 60, random_state=4)
    lines = [json.dumps(make_header(office.ontology_iri, office.class_names))]
    for s, scene in enumerate(scene_dicts(batch)):
        scene["metadata"] = {"office": f"room-{s % 6}"}
        lines.append(json.dumps(scene))
    path = tmp_path / "rooms.jsonl"
    path.write_text("\n".join(lines) + "\n")
    from sklearn.model_selection import GroupKFold

    groups = np.array([s % 6 for s in range(60)])
    for train_idx, test_idx in GroupKFold(n_splits=3).split(np.zeros(60), groups=groups):
        assert not set(groups[train_idx]) & set(groups[test_idx])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        report = cross_validate(office, path, folds=3, group_by="office")
    assert report.context["protocol"] == "3-fold cross-validation" and len(report.context["fold_accuracy"]) == 3
    assert report.n_objects == batch.n_nodes and report.micro_precision > 0.7
    with pytest.raises(KbrecError, match="has no metadata field 'floor'"):
        cross_validate(office, path, folds=3, group_by="floor")
    with pytest.raises(KbrecError, match="6 groups of scenes cannot fill 7 folds"):
        cross_validate(office, path, folds=7, group_by="office")
