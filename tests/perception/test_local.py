"""The local point recogniser: the recogniser contract, calibration, model files, and that it beats chance."""

from __future__ import annotations

import numpy as np
import pytest

from kbrec._errors import ModelFileError, NotFittedError
from kbrec.perception import DESCRIPTOR_NAMES, PointCloudRecognizer, descriptor_graphs
from kbrec.recognizers import available_recognizers, get_recognizer, load_model

pytestmark = pytest.mark.slow  # seconds each: skipped by the contributors' loop, pytest -m 'not slow'


def test_it_recognises_rendered_objects_well_above_chance(point_data, point_model) -> None:
    _, test = point_data
    y = test.graphs.labels
    proba = point_model.predict_proba(test.graphs)
    np.testing.assert_allclose(proba.sum(axis=1), 1.0)
    accuracy = np.mean(proba.argmax(axis=1) == y)
    assert accuracy > 0.6, accuracy  # nine classes: chance is about 0.2 (the most frequent class)
    plates = test.graphs.class_names.index("Plate")
    assert np.mean(proba[y == plates].argmax(axis=1) == plates) > 0.8


def test_probabilities_are_calibrated(point_data, point_model) -> None:
    _, test = point_data
    proba = point_model.predict_proba(test.graphs)
    conf, right = proba.max(axis=1), proba.argmax(axis=1) == test.graphs.labels
    assert abs(conf.mean() - right.mean()) < 0.12  # average confidence matches accuracy
    assert 0.2 < point_model.temperature_ < 5


def test_model_file_round_trip_and_plugin_lookup(tmp_path, point_model, point_data, tabletop) -> None:
    path = point_model.save(tmp_path / "points.npz", domain=tabletop)
    again = load_model(path, domain=tabletop)
    assert isinstance(again, PointCloudRecognizer)
    np.testing.assert_allclose(again.predict_proba(point_data[1].graphs), point_model.predict_proba(point_data[1].graphs))
    assert "points" in available_recognizers()
    assert isinstance(get_recognizer("points", alpha=2.0), PointCloudRecognizer)


def test_corrupt_and_wrong_model_files_fail_clearly(tmp_path, point_model, tabletop, office) -> None:
    path = point_model.save(tmp_path / "points.npz", domain=tabletop)
    with pytest.raises(ModelFileError, match="does not match the current ontology"):
        PointCloudRecognizer.load(path, domain=office)
    data = dict(np.load(path))
    data["w0"] = data["w0"][:5]
    np.savez(tmp_path / "bad.npz", **data)
    with pytest.raises(ModelFileError, match="inconsistent shapes; the file is corrupt"):
        PointCloudRecognizer.load(tmp_path / "bad.npz")
    (tmp_path / "cut.npz").write_bytes(path.read_bytes()[:200])
    with pytest.raises(ModelFileError):
        PointCloudRecognizer.load(tmp_path / "cut.npz")


def test_contract_checks(point_data) -> None:
    with pytest.raises(NotFittedError, match="call 'fit'"):
        PointCloudRecognizer().predict(point_data[1].graphs)
    with pytest.raises(ValueError, match=r"The 'alpha' parameter of PointCloudRecognizer must be a number >= 0.0. Got -1"):
        PointCloudRecognizer(alpha=-1).fit(point_data[0].graphs)
    one_class = descriptor_graphs(np.zeros((3, len(DESCRIPTOR_NAMES))), np.zeros(3, np.int64), class_names=("A", "B"))
    with pytest.raises(ValueError, match="at least two classes"):
        PointCloudRecognizer().fit(one_class)
    model = PointCloudRecognizer(random_state=0).fit(point_data[0].graphs)
    wrong = descriptor_graphs(np.zeros((2, 5)), class_names=point_data[0].graphs.class_names)
    wrong = wrong.__class__(*[getattr(wrong, f) for f in ("node_features", "edges", "edge_features", "node_ptr", "labels",
                                                          "confidence")], ("a", "b", "c", "d", "e"), (), wrong.class_names)
    with pytest.raises(ValueError, match="X has 5 unary features"):
        model.predict(wrong)


def test_fit_is_deterministic_with_a_seed(point_data) -> None:
    a = PointCloudRecognizer(random_state=3).fit(point_data[0].graphs).predict_proba(point_data[1].graphs)
    b = PointCloudRecognizer(random_state=3).fit(point_data[0].graphs).predict_proba(point_data[1].graphs)
    np.testing.assert_allclose(a, b)
