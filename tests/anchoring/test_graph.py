"""The scene graph on an anchor table: expansion through the context range, and recognition without a model."""

from __future__ import annotations

import numpy as np
import pytest

from kbrec import load_domain
from kbrec.anchoring import Detections, WorldParams
from kbrec.anchoring._association import Identities, create, fuse
from kbrec.anchoring._graph import expand, primitives, recognise
from kbrec.anchoring._table import AnchorTable
from kbrec.geometry import Supports, rotation_z


@pytest.fixture(scope="module")
def tabletop():
    return load_domain("tabletop")


def table_of(tabletop, centres, *, times: int = 2) -> AnchorTable:
    """Anchors of forks at ``centres``, each observed ``times`` times."""
    c = np.asarray(centres, float)
    table, ids = AnchorTable(len(tabletop.class_names), ()), Identities()
    det = Detections(c, rotation_z(np.zeros(len(c))), np.tile([0.2, 0.03, 0.015], (len(c), 1)))
    rows = create(table, ids, len(c), 0.0)
    for t in range(times):
        fuse(table, det, rows, float(t), ids.tracks, WorldParams())
    return table


def test_expansion_follows_chains_within_the_context_range_and_skips_the_far(tabletop) -> None:
    table = table_of(tabletop, [[0, 0, 0.76], [0, 0.15, 0.76], [0, 0.30, 0.76], [0, -0.6, 0.76]])
    found = expand(table, np.array([0]), tabletop, WorldParams())
    assert sorted(found.tolist()) == [1, 2]
    assert expand(table, np.zeros(0, np.intp), tabletop, WorldParams()).tolist() == []


def test_anchors_seen_once_do_not_join_as_context(tabletop) -> None:
    table = table_of(tabletop, [[0, 0, 0.76], [0, 0.15, 0.76]], times=1)
    assert expand(table, np.array([0]), tabletop, WorldParams()).tolist() == []
    assert expand(table, np.array([0]), tabletop, WorldParams(min_context_observations=1)).tolist() == [1]


def test_without_a_model_the_local_confidences_are_the_marginals(tabletop) -> None:
    table = table_of(tabletop, [[0, 0, 0.76], [0, 0.15, 0.76]])
    k = len(tabletop.class_names)
    table.confidence[0], table.n_conf[0] = np.eye(k)[3] * 2.0, 1
    rec = recognise(table, np.array([0, 1]), ["a", "b"], domain=tabletop, model=None, extractor=None,
                    support=Supports.none(1), params=WorldParams())
    assert rec.labels[0] == 3 and np.allclose(rec.proba[0], np.eye(k)[3]) and np.allclose(rec.proba[1], 1 / k)
    assert rec.edges.tolist() == [[0, 1]] and np.isnan(rec.atypicality).all() and rec.notes == ()
    empty = recognise(table, np.zeros(0, np.intp), [], domain=tabletop, model=None, extractor=None,
                      support=Supports.none(1), params=WorldParams())
    assert empty.proba.shape == (0, k) and empty.edges.shape == (0, 2)
    assert primitives(table).centroid.shape == (table.size, 3)
