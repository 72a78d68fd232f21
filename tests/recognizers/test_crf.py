"""The CRF: analytic gradients, pseudo-likelihood recovery, confidences, the estimator contract, model files."""

from __future__ import annotations

import dataclasses
import itertools
import warnings
from pathlib import Path

import numpy as np
import pytest

from kbrec import load_domain
from kbrec._errors import KbrecError, ModelFileError, NotFittedError
from kbrec.features import FeatureExtractor, GraphFeatures
from kbrec.recognizers import (CRFRecognizer, LocalRecognizer, available_recognizers, exact_map, get_recognizer,
                               load_model, scores)
from kbrec.synth import SceneGenerator

from .conftest import random_graphs


@pytest.mark.parametrize("reverse", ["one-sided", "signed", "mixed"])
@pytest.mark.parametrize("free", ["unary", "pairwise", "all"])
@pytest.mark.parametrize("tying", ["full", "symmetric", "diagonal"])
@pytest.mark.parametrize("confidence", ["multiply", "log"])
def test_gradient_matches_finite_differences(rng, tying: str, confidence: str, free: str, reverse: str) -> None:
    """The objectives' analytic gradients, class features and confidences included, against central differences;
    with edge features whose reading from the other end is unrelated ('one-sided': each edge counted both ways) and
    +- the first ('signed': folded into the weights), and one of each ('mixed')."""
    from kbrec.recognizers._crf_objectives import Design, Layout, pseudo_likelihood

    k, fu, fc, fp = 3, 3, 2, 2
    labels = rng.integers(0, k, 40)
    conf = rng.dirichlet(np.ones(k), size=40)
    conf[::3] = 1.0 if confidence == "multiply" else 0.0  # objects without confidences
    graphs = random_graphs(rng, 8, 5, 6, k, labels=labels)
    design = Design(graphs.node_features, rng.normal(size=(40, k, fc)), graphs.edge_features,
                    conf if confidence == "multiply" else np.log(conf + 1e-6), confidence, graphs.edges, graphs.node_ptr,
                    {"one-sided": rng.normal(size=graphs.edge_features.shape),
                     "signed": graphs.edge_features * np.array([1.0, -1.0]),
                     "mixed": np.stack([-graphs.edge_features[:, 0], rng.normal(size=len(graphs.edges))], axis=1)}[reverse])
    layout = Layout(k, fu, fc, fp)
    crf = CRFRecognizer(tying=tying)
    fixed = rng.normal(size=layout.n_unary)
    objective = pseudo_likelihood(design, labels, layout, free=free, tie=crf._tie, l2_unary=0.1, l2_pairwise=0.05,
                                  fixed_unary=fixed)
    size = {"unary": layout.n_unary, "pairwise": layout.n_pairwise, "all": layout.n_unary + layout.n_pairwise}[free]
    x = rng.normal(size=size)
    _, g = objective(x)
    h = 1e-6
    numeric = np.array([(objective(x + h * np.eye(len(x))[i])[0] - objective(x - h * np.eye(len(x))[i])[0]) / (2 * h)
                        for i in range(len(x))])
    assert np.allclose(g, numeric, rtol=1e-4, atol=1e-7)


def test_folding_a_signed_reading_is_the_same_model(rng) -> None:
    """Edges whose reading from the other end is +- the first are counted once, the second reading folded into the
    weights: the same pseudo-likelihood and gradient as counting each edge both ways, and the same potentials."""
    from kbrec.recognizers._crf_objectives import Design, Layout, edge_parity, pairwise_table, pseudo_likelihood

    k = 3
    labels = rng.integers(0, k, 40)
    graphs = random_graphs(rng, 8, 5, 6, k, labels=labels)
    signed = graphs.edge_features * np.array([1.0, -1.0])
    nudged = signed + 1e-9 * rng.normal(size=signed.shape)  # no longer +-: each edge counted both ways
    assert list(edge_parity(graphs.edge_features, signed)) == [1.0, -1.0]
    assert list(edge_parity(graphs.edge_features, nudged)) == [0.0, 0.0]
    layout = Layout(k, 3, 0, 2)
    x = rng.normal(size=layout.n_unary + layout.n_pairwise)
    results = [pseudo_likelihood(Design(graphs.node_features, None, graphs.edge_features, None, "multiply", graphs.edges,
                                        graphs.node_ptr, xr), labels, layout, free="all", tie=lambda a: a, l2_unary=0.1,
                                 l2_pairwise=0.05)(x) for xr in (signed, nudged)]
    assert np.isclose(results[0][0], results[1][0], rtol=1e-7)
    assert np.allclose(results[0][1], results[1][1], atol=1e-7)
    t, bb = layout.pairwise(x[layout.n_unary:])
    assert np.allclose(pairwise_table(graphs.edge_features, signed, t, bb),
                       pairwise_table(graphs.edge_features, nudged, t, bb), atol=1e-7)


def sample_exact(unary, pairwise, edges, rng):
    """Draw a labelling from P(y) proportional to exp(score), by enumeration (small scenes only)."""
    n, k = unary.shape
    states = np.array(list(itertools.product(range(k), repeat=n)))
    logp = np.array([scores(unary, pairwise, edges, y)[0] for y in states])
    p = np.exp(logp - logp.max())
    return states[rng.choice(len(states), p=p / p.sum())]


def test_pseudo_likelihood_recovers_the_generating_model(rng) -> None:
    k, n_nodes = 3, 5
    true = CRFRecognizer(tying="full")
    true.classes_, true.unary_names_, true.pairwise_names_ = ("a", "b", "c"), ("u0", "u1", "u2"), ("p0", "p1")
    true.class_feature_names_, true.class_weights_, true.representation_ = (), np.zeros((k, 0)), "raw"
    true.unary_weights_ = rng.normal(size=(k, 3)) * 1.5
    true.unary_bias_ = rng.normal(size=k) * 0.5
    true.pairwise_weights_ = rng.normal(size=(k, k, 2)) * 1.0
    true.pairwise_bias_ = rng.normal(size=(k, k)) * 1.0
    true.temperature_, true.atypicality_scale_ = 1.0, np.zeros((k, 0))  # a complete model: _check_fitted asks for all
    true.affinity_, true.affinity_strength_ = np.zeros((k, k)), 0.0  # co-occurrence learned, nothing stated
    from kbrec.recognizers._preprocess import Standardizer

    true.unary_scaler_ = Standardizer(np.zeros(3), np.ones(3), np.zeros(0, dtype=np.int64))
    true.pairwise_scaler_ = Standardizer(np.zeros(2), np.ones(2), np.zeros(0, dtype=np.int64))

    def labelled(n_scenes: int) -> GraphFeatures:
        g = random_graphs(rng, n_scenes, n_nodes, 6, k, reverse=True)
        u, p = true.potentials(g)
        y = np.concatenate([sample_exact(u[s * n_nodes:(s + 1) * n_nodes], p[g.edges[:, 0] // n_nodes == s],
                                         g.edges[g.edges[:, 0] // n_nodes == s] - s * n_nodes, rng) for s in range(n_scenes)])
        return dataclasses.replace(g, labels=y)

    train, test = labelled(1500), random_graphs(rng, 200, n_nodes, 6, k, reverse=True)
    learned = CRFRecognizer(inference="exact", training="joint", l2_unary=1e-4, l2_pairwise=1e-4).fit(train)
    u, p = true.potentials(test)
    truth = exact_map(u, p, test.edges, node_ptr=test.node_ptr)
    agreement = np.mean(learned.predict(test) == truth)
    assert agreement >= 0.9, agreement


def _reordered(g: GraphFeatures, order: np.ndarray) -> GraphFeatures:
    """The same scenes with their objects listed in another order (node k of the result is node ``order[k]``;
    ``order`` permutes within scenes): edges renumbered and re-sorted, an edge whose ends swap places read from
    its other end."""
    new = np.empty_like(order)
    new[order] = np.arange(len(order))
    i, j = new[g.edges[:, 0]], new[g.edges[:, 1]]
    swap = i > j
    forward = np.where(swap[:, None], g.reverse_edge_features, g.edge_features)
    backward = np.where(swap[:, None], g.edge_features, g.reverse_edge_features)
    edges = np.stack([np.minimum(i, j), np.maximum(i, j)], axis=1)
    sort = np.lexsort((edges[:, 1], edges[:, 0]))
    return dataclasses.replace(g, node_features=g.node_features[order], edges=edges[sort], edge_features=forward[sort],
                               reverse_edge_features=backward[sort], labels=g.labels[order],
                               class_features=None if g.class_features is None else g.class_features[order])


def test_recognition_and_training_ignore_the_order_of_a_scenes_objects() -> None:
    """A scene file may list its objects in any order (Robot@Home lists walls and floor last): the order is no
    knowledge of the world, so the CRF's probabilities on the same scene listed backwards are the same, and so is its
    training objective. Tabletop's pairwise features include one-sided ones (offsets seen from one object's side
    of the table) and signed ones (vertical distance)."""
    from kbrec.recognizers._crf_objectives import pseudo_likelihood

    tabletop = load_domain("tabletop")
    fx = FeatureExtractor(tabletop)
    train = fx.transform(SceneGenerator(tabletop, random_state=0).sample(300))
    test = fx.transform(SceneGenerator(tabletop, random_state=1).sample(60))
    assert not np.allclose(np.nan_to_num(test.edge_features), np.nan_to_num(test.reverse_edge_features))
    order = np.concatenate([np.arange(hi - 1, lo - 1, -1) for lo, hi in zip(test.node_ptr[:-1], test.node_ptr[1:])])
    backwards = _reordered(test, order)
    crf = CRFRecognizer(random_state=0, context="always").fit(train)
    assert np.abs(crf.pairwise_weights_).max() > 0.1  # context is really used
    assert np.allclose(crf.predict_proba(backwards), crf.predict_proba(test)[order], atol=1e-5)
    assert np.array_equal(crf.predict(backwards), crf.predict(test)[order])
    layout, x = crf._layout(), np.concatenate([crf._unary_x, crf._pairwise_x])
    losses = [pseudo_likelihood(crf._design(g), g.labels, layout, free="all", tie=crf._tie, l2_unary=1e-3,
                                l2_pairwise=1e-3)(x) for g in (test, backwards)]
    assert np.isclose(losses[0][0], losses[1][0], rtol=1e-10)
    assert np.allclose(losses[0][1], losses[1][1], atol=1e-10)


@pytest.fixture(scope="module")
def office_graphs():
    office = load_domain("office")
    fx = FeatureExtractor(office)
    return office, fx.transform(SceneGenerator(office, random_state=0).sample(800)), fx.transform(SceneGenerator(office, random_state=1).sample(300))


def test_crf_beats_the_local_baseline_with_context(office_graphs) -> None:
    _, train, test = office_graphs
    crf = CRFRecognizer(random_state=0).fit(train)
    local = LocalRecognizer().fit(train)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        crf_acc = np.mean(crf.predict(test) == test.labels)
        icm_acc = np.mean(crf.predict(test, inference="icm") == test.labels)
    local_acc = np.mean(local.predict(test) == test.labels)
    assert crf_acc > local_acc and icm_acc > local_acc and crf_acc > 0.9
    proba = crf.predict_proba(test)
    assert proba.shape == (len(test.labels), 7) and np.allclose(proba.sum(axis=1), 1.0)


def test_confidences_enter_the_unary_factor(office_graphs) -> None:
    _, train, test = office_graphs
    rng = np.random.default_rng(0)
    k = len(test.class_names)
    good = np.full((len(test.labels), k), 0.02)
    good[np.arange(len(test.labels)), test.labels] = 1.0
    noisy = dataclasses.replace(test, node_features=test.node_features + rng.normal(0, 2.0, test.node_features.shape),
                                class_features=test.class_features + rng.normal(0, 2.0, test.class_features.shape))
    with_conf = dataclasses.replace(noisy, confidence=good)
    for mode in ("multiply", "log"):
        crf = CRFRecognizer(confidence=mode, inference="icm", random_state=0).fit(train)
        without = np.mean(crf.predict(noisy) == test.labels)
        helped = np.mean(crf.predict(with_conf) == test.labels)
        assert helped > without + 0.05, (mode, without, helped)


def test_estimator_contract(office_graphs) -> None:
    _, train, test = office_graphs
    crf = CRFRecognizer("icm", tying="symmetric", l2_unary=0.5)
    assert crf.get_params()["tying"] == "symmetric" and crf.l2_unary == 0.5  # __init__ stores, unchanged
    with pytest.raises(NotFittedError, match="call 'fit'"):
        crf.predict(test)
    assert crf.fit(train) is crf and crf.n_iter_ > 0 and crf.classes_ == train.class_names
    with pytest.raises(ValueError, match=r"The 'inference' parameter of CRFRecognizer must be one of \{'bp', 'exact', 'icm'\}. Got 'gibbs'."):
        CRFRecognizer("gibbs").fit(train)
    with pytest.raises(ValueError, match=r"The 'l2_unary' parameter of CRFRecognizer must be one of \{'auto'\} or a "
                                         r"number >= 0.0. Got -1"):
        CRFRecognizer(l2_unary=-1).fit(train)
    fewer = dataclasses.replace(test, node_features=test.node_features[:, :3], unary_names=test.unary_names[:3])
    with pytest.raises(ValueError, match="X has 3 unary features .* but CRFRecognizer expects 4"):
        crf.predict(fewer)
    with pytest.raises(ValueError, match="nodes have no label"):
        CRFRecognizer().fit(train, labels=np.full(len(train.labels), -1))


def test_symmetric_and_diagonal_tying_shape_the_weights(office_graphs) -> None:
    _, train, _ = office_graphs
    sym = CRFRecognizer(tying="symmetric").fit(train)
    assert np.allclose(sym.pairwise_weights_, np.swapaxes(sym.pairwise_weights_, 0, 1))
    diag = CRFRecognizer(tying="diagonal").fit(train)
    off = ~np.eye(7, dtype=bool)
    assert np.all(diag.pairwise_weights_[off] == 0) and np.all(diag.pairwise_bias_[off] == 0)


def test_missing_features_get_indicators(office_graphs) -> None:
    _, train, test = office_graphs
    holes = train.node_features.copy()
    holes[::5, 0] = np.nan
    gappy = GraphFeatures(holes, train.edges, train.edge_features, train.node_ptr, train.labels, None, train.unary_names,
                          train.pairwise_names, train.class_names)
    crf = CRFRecognizer(max_iter=80).fit(gappy)
    assert crf.unary_weights_.shape == (7, 5)  # four features and one missing-value indicator
    blank = test.node_features.copy()
    blank[:, 0] = np.nan
    missing = GraphFeatures(blank, test.edges, test.edge_features, test.node_ptr, test.labels, None, test.unary_names,
                            test.pairwise_names, test.class_names)
    assert np.all(np.isfinite(crf.predict_proba(missing)))


def test_save_load_round_trip_and_bad_files(office_graphs, tmp_path: Path) -> None:
    office, train, test = office_graphs
    crf = CRFRecognizer(random_state=0).fit(train)
    path = crf.save(tmp_path / "office.npz", domain=office, feature_set="#2")
    again = load_model(path, domain=office)
    assert isinstance(again, CRFRecognizer) and again.get_params() == crf.get_params()
    assert np.array_equal(again.predict(test), crf.predict(test))
    assert np.allclose(again.predict_proba(test), crf.predict_proba(test))
    with pytest.raises(ModelFileError, match="does not match the current ontology: trained for ontology .*office"):
        load_model(path, domain=load_domain("home"))
    truncated = tmp_path / "cut.npz"
    truncated.write_bytes(path.read_bytes()[:300])
    with pytest.raises(ModelFileError, match="cut.npz: not a readable kbrec model file.*truncated or corrupt"):
        load_model(truncated)
    junk = tmp_path / "junk.npz"
    junk.write_text("not a zip")
    with pytest.raises(ModelFileError, match="junk.npz: not a readable kbrec model file"):
        CRFRecognizer.load(junk)
    with pytest.raises(ModelFileError, match="no such model file"):
        load_model(tmp_path / "none.npz")
    from kbrec.recognizers.model_file import load_model_file, save_model_file

    meta, arrays = load_model_file(path, kind="crf", what="a CRF")
    del meta["edges_read"]  # as a CRF saved before it read each edge from both ends
    one_sided = save_model_file(tmp_path / "one-sided.npz", {k: v for k, v in meta.items() if k not in ("format", "version")},
                                arrays)
    with pytest.raises(ModelFileError, match="one-sided.npz: a CRF from an earlier kbrec, which read each edge from its "
                                             "first object only.*train it again"):
        load_model(one_sided)
    local_path = LocalRecognizer().fit(train).save(tmp_path / "local.npz", domain=office)
    assert isinstance(load_model(local_path), LocalRecognizer)
    with pytest.raises(ModelFileError, match="holds a 'local' model, not a CRF"):
        CRFRecognizer.load(local_path)


def test_registry_and_an_entry_point_plugin(tmp_path: Path, monkeypatch) -> None:
    assert {"crf", "local"} <= set(available_recognizers())
    with pytest.raises(KbrecError, match="No recognizer 'crf2'; available: crf, local"):
        get_recognizer("crf2")
    assert isinstance(get_recognizer("crf", inference="icm"), CRFRecognizer)
    # A third-party package registering a recogniser through the kbrec.recognizers entry-point group.
    (tmp_path / "majority_plugin.py").write_text(
        "import numpy as np\n"
        "class Majority:\n"
        "    def __init__(self): pass\n"
        "    def fit(self, graphs, labels=None):\n"
        "        self.classes_ = graphs.class_names\n"
        "        self.top_ = int(np.bincount(graphs.labels).argmax()); return self\n"
        "    def predict(self, graphs): return np.full(len(graphs.labels), self.top_)\n"
        "    def predict_proba(self, graphs):\n"
        "        p = np.zeros((len(graphs.labels), len(self.classes_))); p[:, self.top_] = 1; return p\n"
        "    def save(self, path, **kw): return path\n")
    dist = tmp_path / "majority_plugin-1.0.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: majority-plugin\nVersion: 1.0\n")
    (dist / "entry_points.txt").write_text("[kbrec.recognizers]\nmajority = majority_plugin:Majority\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    assert "majority" in available_recognizers()
    graphs = random_graphs(np.random.default_rng(0), 3, 4, 2, 2, labels=np.array([1] * 10 + [0] * 2))
    model = get_recognizer("majority").fit(graphs)
    assert model.predict(graphs).tolist() == [1] * 12
