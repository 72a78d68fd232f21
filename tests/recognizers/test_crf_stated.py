"""A CRF whose co-occurrence bias is stated by the ontology (``cooccurrence='stated'``): the bias is the neighbour
affinities at a strength chosen on held-out scenes, or refitted on labelled scenes of the data the model will meet.

The scenes: rooms of two kinds, one holding mostly classes 0 and 1, the other 2 and 3. One feature tells {0, 2} from
{1, 3} well; another tells 0 from 2 (and 1 from 3) only weakly, so which kind of room it is, which the neighbours
say, decides between them.
"""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest
from sklearn.base import clone

from kbrec.features import GraphFeatures, neighbour_counts
from kbrec.features import data_affinity as affinity_of_counts
from kbrec.recognizers import CRFRecognizer


def rooms(rng: np.random.Generator, n_scenes: int, kinded: bool = True, size: int = 10, fp: int = 1) -> GraphFeatures:
    """Scenes of ``size`` objects with about six neighbours each; ``kinded``: nine in ten objects of a scene are of
    its kind (the rest any class), else classes are mixed at random."""
    labels = []
    for _ in range(n_scenes):
        y = rng.integers(0, 4, size)
        if kinded:
            own = rng.random(size) < 0.9
            y[own] = 2 * rng.integers(0, 2) + rng.integers(0, 2, own.sum())
        labels.append(y)
    y = np.concatenate(labels)
    x = np.stack([np.where(y % 2 == 1, 2.0, -2.0) + rng.normal(0, 0.5, len(y)),
                  np.where(y >= 2, 0.4, -0.4) + rng.normal(0, 1.0, len(y))], axis=1)
    pairs = np.array(list(itertools.combinations(range(size), 2)))
    edges = np.concatenate([pairs[np.sort(rng.choice(len(pairs), 3 * size, replace=False))] + s * size
                            for s in range(n_scenes)])
    return GraphFeatures(x, edges, rng.normal(size=(len(edges), fp)), np.arange(0, len(y) + 1, size, dtype=np.int64),
                         y, None, ("u0", "u1"), tuple(f"p{i}" for i in range(fp)), ("C0", "C1", "C2", "C3"))


def with_affinity(graphs: GraphFeatures, affinity: np.ndarray) -> GraphFeatures:
    return dataclasses.replace(graphs, class_affinity=affinity)


def data_affinity(graphs: GraphFeatures) -> np.ndarray:
    return affinity_of_counts(neighbour_counts(graphs.edges, graphs.labels, 4))


def accuracy(model: CRFRecognizer, graphs: GraphFeatures) -> float:
    return float(np.mean(model.predict(graphs) == graphs.labels))


def test_a_stated_affinity_is_the_bias_at_the_strength_held_out_scenes_choose() -> None:
    rng = np.random.default_rng(0)
    train, test = rooms(rng, 120), rooms(rng, 60)
    affinity = data_affinity(train)
    assert affinity[0, 1] > 0.3 and affinity[0, 3] < -0.5 and affinity[0, 2] < -0.5  # kinds: 0 with 1, rarely 2 or 3
    stated = CRFRecognizer(cooccurrence="stated", random_state=0).fit(with_affinity(train, affinity))
    alone = CRFRecognizer(context="none", random_state=0).fit(train)
    assert stated.affinity_strength_ > 0
    assert np.allclose(stated.pairwise_bias_ + stated.pairwise_bias_.T, stated.affinity_strength_ * affinity)
    assert stated.selection_.strength == stated.affinity_strength_ and "stated co-occurrence" in stated.selection_.summary()
    assert accuracy(stated, with_affinity(test, affinity)) > accuracy(alone, test) + 0.1
    assert clone(stated).get_params()["cooccurrence"] == "stated"


def test_without_pairwise_features_the_stated_bias_is_all_the_context() -> None:
    rng = np.random.default_rng(5)
    train, test = rooms(rng, 120, fp=0), rooms(rng, 60, fp=0)
    affinity = data_affinity(train)
    model = CRFRecognizer(cooccurrence="stated", random_state=0).fit(with_affinity(train, affinity))
    assert model.pairwise_weights_.shape[2] == 0 and model.affinity_strength_ > 0
    alone = CRFRecognizer(context="none", random_state=0).fit(train)
    assert accuracy(model, with_affinity(test, affinity)) > accuracy(alone, test) + 0.1


def test_an_affinity_of_chance_everywhere_adds_nothing() -> None:
    rng = np.random.default_rng(1)
    train = rooms(rng, 60)
    model = CRFRecognizer(cooccurrence="stated", random_state=0).fit(with_affinity(train, np.zeros((4, 4))))
    assert model.affinity_strength_ == 0.0  # every strength scores alike: the weakest
    assert not model.pairwise_bias_.any()


def test_recalibrating_on_labelled_scenes_sets_the_strength_the_training_scenes_could_not() -> None:
    """Trained on scenes that mix classes at random (as synthetic scenes that do not know the rooms' kinds), the
    held-out training scenes want no co-occurrence; labelled scenes of the real kind of rooms, each held out from the
    affinity it is scored with, want it, and the model then does better on new rooms of that kind."""
    rng = np.random.default_rng(2)
    labelled, test = rooms(rng, 40), rooms(rng, 60)
    affinity = data_affinity(labelled)
    model = CRFRecognizer(cooccurrence="stated", random_state=0).fit(with_affinity(rooms(rng, 120, kinded=False), affinity))
    before = accuracy(model, with_affinity(test, affinity))
    assert model.affinity_strength_ == 0.0
    model.recalibrate(with_affinity(labelled, affinity), groups=np.arange(40) // 2)
    assert model.affinity_strength_ >= 0.125
    assert "each group held out" in model.selection_.summary()
    assert np.allclose(model.pairwise_bias_ + model.pairwise_bias_.T, model.affinity_strength_ * affinity)
    assert accuracy(model, with_affinity(test, affinity)) > before + 0.1
    with pytest.raises(ValueError, match="groups has 3 entries"):
        model.recalibrate(with_affinity(labelled, affinity), groups=np.arange(3))


def test_stated_needs_affinities_and_staged_training() -> None:
    rng = np.random.default_rng(3)
    graphs = rooms(rng, 20)
    with pytest.raises(ValueError, match="kbrec:neighbourAffinity"):
        CRFRecognizer(cooccurrence="stated").fit(graphs)
    with pytest.raises(ValueError, match="training='staged'"):
        CRFRecognizer(cooccurrence="stated", training="joint").fit(with_affinity(graphs, data_affinity(graphs)))
    with pytest.raises(ValueError, match="cooccurrence"):
        CRFRecognizer(cooccurrence="ontology").fit(graphs)


def test_a_stated_model_file_keeps_its_affinities(tmp_path) -> None:
    rng = np.random.default_rng(4)
    train, test = rooms(rng, 60), rooms(rng, 20)
    affinity = data_affinity(train)
    model = CRFRecognizer(cooccurrence="stated", random_state=0).fit(with_affinity(train, affinity))
    loaded = CRFRecognizer.load(model.save(tmp_path / "stated.npz"))
    assert loaded.cooccurrence == "stated" and loaded.affinity_strength_ == model.affinity_strength_
    assert np.array_equal(loaded.affinity_, affinity)
    assert np.array_equal(loaded.predict(test), model.predict(test))
    assert loaded.selection_.strength == model.selection_.strength


def _pairs_telling(graphs: GraphFeatures, clear: bool, rng: np.random.Generator) -> GraphFeatures:
    """An edge feature that tells whether the two objects are of one kind of room (``clear``) or says nothing."""
    y = graphs.labels
    same = (y[graphs.edges[:, 0]] >= 2) == (y[graphs.edges[:, 1]] >= 2)
    x = (np.where(same, 3.0, -3.0) if clear else 0.0) + rng.normal(0, 0.3, len(same))
    return dataclasses.replace(graphs, edge_features=x[:, None])


@pytest.mark.parametrize("clear", [True, False])
def test_recalibrating_keeps_the_pairwise_features_only_where_the_labelled_scenes_find_them_worth_it(clear) -> None:
    """Trained where an edge feature tells same-kind pairs apart: on labelled scenes where it still does, its
    weights stay; where it says nothing (a sensor whose pairs look otherwise), they are dropped."""
    rng = np.random.default_rng(6)
    train = _pairs_telling(rooms(rng, 120), True, rng)
    labelled = _pairs_telling(rooms(rng, 40), clear, rng)
    affinity = data_affinity(labelled)
    model = CRFRecognizer(cooccurrence="stated", context="always", random_state=0).fit(with_affinity(train, affinity))
    assert np.any(model.pairwise_weights_)
    model.recalibrate(with_affinity(labelled, affinity), groups=np.arange(40) // 2)
    assert bool(np.any(model.pairwise_weights_)) is clear
    assert ("pairwise features' weights from the training scenes dropped" in model.selection_.summary()) is not clear


@pytest.mark.parametrize("params, says", [({"context": "none"}, "context='none'"), ({"tying": "diagonal"}, "tying='diagonal'")])
def test_stated_is_refused_where_the_model_has_no_context_between_classes(params, says) -> None:
    graphs = rooms(np.random.default_rng(7), 20)
    with pytest.raises(ValueError, match=says):
        CRFRecognizer(cooccurrence="stated", **params).fit(with_affinity(graphs, data_affinity(graphs)))


def test_a_malformed_affinity_matrix_is_refused_with_its_shape() -> None:
    graphs = rooms(np.random.default_rng(8), 20)
    with pytest.raises(ValueError, match=r"finite symmetric \(4, 4\) matrix.*got shape \(3, 3\)"):
        CRFRecognizer(cooccurrence="stated").fit(with_affinity(graphs, np.zeros((3, 3))))
    lopsided = np.zeros((4, 4))
    lopsided[0, 1] = 1.0
    with pytest.raises(ValueError, match="symmetric"):
        CRFRecognizer(cooccurrence="stated").fit(with_affinity(graphs, lopsided))


def test_one_group_of_labelled_scenes_cannot_choose_a_strength() -> None:
    rng = np.random.default_rng(9)
    train, labelled = rooms(rng, 120), rooms(rng, 10)
    affinity = data_affinity(train)
    model = CRFRecognizer(cooccurrence="stated", random_state=0).fit(with_affinity(train, affinity))
    fitted = model.affinity_strength_
    model.recalibrate(with_affinity(labelled, affinity), groups=np.zeros(10))
    assert model.affinity_strength_ == fitted and "none can be held out" in model.selection_.summary()


def test_a_recalibrated_model_file_keeps_what_recalibration_chose(tmp_path) -> None:
    rng = np.random.default_rng(6)
    train = _pairs_telling(rooms(rng, 120), True, rng)
    labelled, test = _pairs_telling(rooms(rng, 40), False, rng), _pairs_telling(rooms(rng, 20), False, rng)
    affinity = data_affinity(labelled)
    model = CRFRecognizer(cooccurrence="stated", context="always", random_state=0).fit(with_affinity(train, affinity))
    model.recalibrate(with_affinity(labelled, affinity), groups=np.arange(40) // 2)
    loaded = CRFRecognizer.load(model.save(tmp_path / "recalibrated.npz"))
    assert not loaded.pairwise_weights_.any() and loaded.affinity_strength_ == model.affinity_strength_
    assert loaded.temperature_ == model.temperature_ and loaded.selection_.summary() == model.selection_.summary()
    assert np.array_equal(loaded.predict_proba(test), model.predict_proba(test))


def test_a_model_file_from_before_stated_affinities_loads_as_learned(tmp_path) -> None:
    from kbrec._errors import ModelFileError
    from kbrec.recognizers.model_file import load_model_file, save_model_file

    rng = np.random.default_rng(10)
    train, test = rooms(rng, 40), rooms(rng, 10)
    for cooccurrence, graphs in (("learned", train), ("stated", with_affinity(train, data_affinity(train)))):
        model = CRFRecognizer(cooccurrence=cooccurrence, random_state=0).fit(graphs)
        meta, arrays = load_model_file(model.save(tmp_path / f"{cooccurrence}.npz"))
        del arrays["affinity"], arrays["affinity_strength"]  # as files written before 2026-12-22
        old = save_model_file(tmp_path / f"old-{cooccurrence}.npz",
                              {k: v for k, v in meta.items() if k not in ("format", "version")}, arrays)
        if cooccurrence == "learned":
            loaded = CRFRecognizer.load(old)
            assert not loaded.affinity_.any() and loaded.affinity_strength_ == 0.0
            assert np.array_equal(loaded.predict(test), model.predict(test))
        else:
            with pytest.raises(ModelFileError, match="no affinities"):
                CRFRecognizer.load(old)
