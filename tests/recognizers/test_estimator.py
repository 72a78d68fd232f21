"""ModelFileEstimator, the base of the four estimators that save themselves (CRF, local and point recognisers,
anchor matcher): save -> load round-trips, a file of another kind is refused naming the file, the fitted check."""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from sklearn.base import clone
from sklearn.exceptions import NotFittedError as SklearnNotFittedError
from sklearn.utils.validation import check_is_fitted

from kbrec._errors import ModelFileError, NotFittedError
from kbrec.anchoring import AnchorMatcher, ObservationBank
from kbrec.perception import DESCRIPTOR_NAMES, PointCloudRecognizer, descriptor_graphs
from kbrec.recognizers import CRFRecognizer, LocalRecognizer, ModelFileEstimator, load_model
from kbrec.recognizers.model_file import read_model_metadata
from tests.recognizers.conftest import random_graphs

KINDS = {"crf": CRFRecognizer, "local": LocalRecognizer, "points": PointCloudRecognizer, "anchor-matcher": AnchorMatcher}


def _inputs() -> dict[str, Any]:
    rng = np.random.default_rng(0)
    graphs = random_graphs(rng, 12, 5, 6, 3, labels=rng.integers(0, 3, 60))
    points = descriptor_graphs(rng.normal(size=(80, len(DESCRIPTOR_NAMES))), rng.integers(0, 3, 80), class_names=("A", "B", "C"))
    pairs = np.abs(rng.normal(size=(200, 3)))
    return {"crf": (graphs,), "local": (graphs,), "points": (points,), "anchor-matcher": (pairs, (pairs[:, 0] < 0.8).astype(np.int64))}


INPUTS = _inputs()
ESTIMATORS = {"crf": CRFRecognizer(random_state=0, max_iter=30), "local": LocalRecognizer(C=0.5),
              "points": PointCloudRecognizer(hidden=(8,), max_iter=50, random_state=0),
              "anchor-matcher": AnchorMatcher(C=2.0, random_state=1)}


@pytest.fixture(scope="module")
def saved(tmp_path_factory) -> dict[str, tuple[ModelFileEstimator, Path]]:
    """Each kind fitted and saved once."""
    folder = tmp_path_factory.mktemp("models")
    out = {}
    for kind, estimator in ESTIMATORS.items():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # a few iterations: the optimisers do not converge
            model = clone(estimator).fit(*INPUTS[kind])
        out[kind] = model, model.save(folder / kind)
    return out


@pytest.mark.parametrize("kind", KINDS)
def test_save_load_round_trip(saved, kind: str) -> None:
    model, path = saved[kind]
    assert path.suffix == ".npz" and read_model_metadata(path)["recognizer"] == kind
    again = KINDS[kind].load(path)
    assert type(again) is type(model) and again.get_params() == model.get_params()
    x = INPUTS[kind][0]
    np.testing.assert_array_equal(again.predict_proba(x), model.predict_proba(x))
    if kind != "anchor-matcher":
        np.testing.assert_array_equal(again.predict(x), model.predict(x))
        assert isinstance(load_model(path), KINDS[kind])
    assert clone(again).get_params() == model.get_params()


@pytest.mark.parametrize("kind", KINDS)
def test_a_file_of_another_kind_is_refused_naming_the_file(saved, kind: str) -> None:
    for other, (_, path) in saved.items():
        if other != kind:
            with pytest.raises(ModelFileError, match=rf"{path.name}: holds a '{other}' model, not {KINDS[kind]._what}"):
                KINDS[kind].load(path)
    bank = ObservationBank(("A", "B", "C"), np.full((3, 3), 1 / 3), np.array([0, 1, 2])).save(saved[kind][1].parent / "bank")
    with pytest.raises(ModelFileError, match=rf"bank.npz: holds a 'observation-bank' model, not {KINDS[kind]._what}$"):
        KINDS[kind].load(bank)
    with pytest.raises(ModelFileError, match=rf"{kind}.npz: holds a '{kind}' model, not an observation bank"):
        ObservationBank.load(saved[kind][1])


def test_the_hint_to_load_model_is_given_for_recognisers_only(saved) -> None:
    with pytest.raises(ModelFileError, match="not a CRF; load it with kbrec.load_model"):
        CRFRecognizer.load(saved["points"][1])
    with pytest.raises(ModelFileError, match="not a CRF$"):
        CRFRecognizer.load(saved["anchor-matcher"][1])


def test_a_corrupt_entry_is_reported_with_the_file_and_its_kind(saved, tmp_path: Path) -> None:
    data = dict(np.load(saved["local"][1]))
    del data["coef"]
    np.savez(tmp_path / "holed.npz", **data)
    with pytest.raises(ModelFileError, match=r"holed.npz: corrupt or incomplete 'local' model file \(KeyError: 'coef'\)"):
        LocalRecognizer.load(tmp_path / "holed.npz")


@pytest.mark.parametrize("kind", KINDS)
def test_the_fitted_check(kind: str) -> None:
    fresh = clone(ESTIMATORS[kind])
    with pytest.raises(NotFittedError, match=rf"This {KINDS[kind].__name__} is not fitted yet; call 'fit'"):
        fresh._check_fitted()
    with pytest.raises(SklearnNotFittedError):
        check_is_fitted(fresh)
    with pytest.raises(NotFittedError):
        fresh.save("never-written")


def test_a_model_not_trained_for_an_ontology_takes_no_domain(saved) -> None:
    model, path = saved["anchor-matcher"]
    with pytest.raises(TypeError, match="takes no 'domain'"):
        model.save(path, domain=object())
    with pytest.raises(TypeError, match="takes no 'domain'"):
        AnchorMatcher.load(path, domain=object())
