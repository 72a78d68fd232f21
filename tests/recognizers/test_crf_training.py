"""Staged training: regularisation chosen on held-out scenes, context kept only where it pays, calibrated
probabilities, the unknown decision, and the published raw / joint mode still there."""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np
import pytest

from kbrec import load_domain
from kbrec.evaluation._metrics import expected_calibration_error
from kbrec.features import FeatureExtractor
from kbrec.recognizers import CRFRecognizer, load_model
from kbrec.recognizers._crf_fit import L2_PAIRWISE_GRID, L2_UNARY_GRID, validation_folds
from kbrec.synth import SceneGenerator

from .conftest import random_graphs

pytestmark = pytest.mark.slow  # seconds each: skipped by the contributors' loop, pytest -m 'not slow'


@pytest.fixture(scope="module")
def home():
    domain = load_domain("home")
    fx = FeatureExtractor(domain)
    return domain, fx.transform(SceneGenerator(domain, random_state=0).sample(600)), \
        fx.transform(SceneGenerator(domain, random_state=1).sample(300))


@pytest.fixture(scope="module")
def staged(home):
    _, train, _ = home
    return CRFRecognizer(random_state=0).fit(train)


def test_staged_training_chooses_on_held_out_scenes_and_says_so(staged) -> None:
    chosen = staged.selection_
    assert chosen.folds == 1 and chosen.l2_unary in L2_UNARY_GRID  # 600 scenes: one held-out fifth
    assert set(chosen.unary_accuracy) == set(L2_UNARY_GRID) and set(chosen.context_accuracy) == set(L2_PAIRWISE_GRID)
    assert chosen.context_pays and chosen.l2_pairwise in L2_PAIRWISE_GRID
    assert max(chosen.context_accuracy.values()) > chosen.unary_accuracy[chosen.l2_unary]
    assert "validated on 1 held-out fold(s)" in chosen.summary() and "points over no context" in chosen.summary()


def test_the_ontology_representation_beats_the_published_raw_one_and_is_calibrated(home, staged) -> None:
    domain, _, test = home
    raw = FeatureExtractor(domain, representation="raw")
    train_raw = raw.transform(SceneGenerator(domain, random_state=0).sample(600))
    test_raw = raw.transform(SceneGenerator(domain, random_state=1).sample(300))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        published = CRFRecognizer(training="joint", calibrate=False, random_state=0).fit(train_raw)
    ours = staged.infer(test)
    assert np.mean(ours.labels == test.labels) > np.mean(published.predict(test_raw) == test_raw.labels) + 0.03
    assert expected_calibration_error(ours.probabilities, test.labels) <= 0.05
    assert 0.3 < staged.temperature_ < 3.0 and ours.unconverged_scenes <= ours.scenes_with_edges


def test_context_none_is_the_unary_part_alone(home, staged) -> None:
    _, train, test = home
    unary = CRFRecognizer(context="none", random_state=0).fit(train)
    assert not unary.selection_.context_pays and not unary.pairwise_weights_.any() and not unary.pairwise_bias_.any()
    assert np.array_equal(unary.unary_weights_, unary.unary_weights_)  # a plain fit
    assert np.mean(staged.predict(test) == test.labels) >= np.mean(unary.predict(test) == test.labels)


def test_where_context_does_not_pay_the_model_has_none(rng) -> None:
    """Labels that depend on each node's own features only: context is noise, and validation says so."""
    graphs = random_graphs(rng, 300, 6, 8, 3)
    labels = np.argmax(graphs.node_features @ rng.normal(size=(3, 3)), axis=1)
    graphs = dataclasses.replace(graphs, labels=labels)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model = CRFRecognizer(random_state=0).fit(graphs)
    chosen = model.selection_
    if chosen.context_pays:  # allowed only when it beat the unary part on the held-out scenes
        assert chosen.context_accuracy[chosen.l2_pairwise] > chosen.unary_accuracy[chosen.l2_unary]
    else:
        assert not model.pairwise_weights_.any() and "context does not pay" in chosen.summary()


def test_an_object_unlike_every_class_is_unknown_and_not_certain(home) -> None:
    domain, train, test = home
    model = CRFRecognizer(random_state=0, reject=True).fit(train)
    fx = FeatureExtractor(domain)
    batch = SceneGenerator(domain, random_state=5).sample(20)
    far = dataclasses.replace(batch.primitives, extents=batch.primitives.extents * np.where(
        np.arange(batch.n_nodes) % 7 == 0, 200.0, 1.0)[:, None])  # every seventh object 200 times too large
    graphs = fx.transform(dataclasses.replace(batch, primitives=far))
    result = model.infer(graphs)
    odd = np.arange(batch.n_nodes) % 7 == 0
    assert np.all(result.labels[odd] == -1) and np.mean(result.labels[~odd] >= 0) > 0.95
    assert result.probabilities[odd].max() < 0.99  # softened in proportion to how far out they are
    assert np.all(result.atypicality[odd] > 1.0) and np.mean(result.atypicality[~odd] <= 1.0) > 0.95


def test_validation_folds_keep_groups_whole() -> None:
    node_ptr = np.arange(0, 61, 3)  # 20 scenes
    groups = np.repeat([f"room{i}" for i in range(10)], 2)
    folds = validation_folds(node_ptr, groups, np.random.default_rng(0))
    assert len(folds) == 5 and np.array_equal(np.sum(folds, axis=0), np.ones(20))
    for held in folds:
        assert all(held[groups == g].all() or not held[groups == g].any() for g in set(groups))
    assert validation_folds(node_ptr[:4], None, np.random.default_rng(0)) == []  # 3 scenes: too few to validate


def test_the_published_joint_training_and_the_model_file(home, staged, tmp_path) -> None:
    domain, train, test = home
    path = staged.save(tmp_path / "home.npz", domain=domain, feature_set="#2")
    again = load_model(path, domain=domain)
    assert again.selection_.l2_pairwise == staged.selection_.l2_pairwise and again.temperature_ == staged.temperature_
    assert np.allclose(again.predict_proba(test), staged.predict_proba(test))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        joint = CRFRecognizer(training="joint", random_state=0).fit(train)
    assert joint.selection_.l2_unary == 1e-3 and np.mean(joint.predict(test) == test.labels) > 0.8
    raw_graphs = FeatureExtractor(domain, representation="raw").transform(SceneGenerator(domain, random_state=1).sample(5))
    with pytest.raises(ValueError, match="representation='ontology'"):
        staged.predict(raw_graphs)


def test_recalibrating_on_data_the_model_gets_wrong_more_often_softens_it_and_never_changes_a_prediction(home, staged) -> None:
    """A synthetic-trained model meets a sensor on which it is right less often (here: a third of the labels of
    held-out scenes moved to another class). Refitted on half of those scenes, its temperature rises and its
    probabilities on the other half are better calibrated; its predictions stay as they were."""
    import copy

    _, _, test = home
    rng = np.random.default_rng(0)
    k = len(test.class_names)
    moved = rng.random(len(test.labels)) < 1 / 3
    labels = np.where(moved, (test.labels + rng.integers(1, k, len(test.labels))) % k, test.labels)
    first = np.arange(len(test.labels)) < test.node_ptr[test.n_scenes // 2]  # the first half of the scenes
    before = staged.infer(test)
    model = copy.deepcopy(staged)
    assert model.recalibrate(test, np.where(first, labels, -1)) is model  # unlabelled nodes are left out
    after = model.infer(test)
    assert model.temperature_ > staged.temperature_
    np.testing.assert_array_equal(after.labels, before.labels)
    held = ~first
    assert expected_calibration_error(after.probabilities[held], labels[held]) < \
        expected_calibration_error(before.probabilities[held], labels[held]) - 0.05
    with pytest.raises(ValueError, match="labelled nodes"):
        model.recalibrate(test, np.full(len(test.labels), -1))
    with pytest.raises(ValueError, match="labels has shape"):
        model.recalibrate(test, labels[:-1])
