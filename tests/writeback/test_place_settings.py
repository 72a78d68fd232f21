"""The waiter's question after write-back: HermiT classifies complete place settings; SPARQL lists the incomplete
ones and what they lack."""

from __future__ import annotations

import numpy as np
import pytest

from kbrec import load_domain
from kbrec._resources import ontologies_dir, shipped_ontology
from kbrec.anchoring import Anchor
from kbrec.geometry import Supports
from kbrec.kb import check_consistency, load_ontology
from kbrec.writeback import WorldStore, WriteContext
from kbrec.writeback._store import _to_rdflib

from ..conftest import requires_java

T = "https://w3id.org/kbrec/ontologies/tabletop#"
TABLE = Supports(np.array([[0.0, 0.0, 0.75]]), np.array([[[0.7, 0.45], [-0.7, 0.45], [-0.7, -0.45], [0.7, -0.45]]]))


def thing(i: int, cls: str, x: float, y: float, ext: tuple[float, float, float], names) -> Anchor:
    dist = {n: (0.96 if n == cls else 0.005) for n in names}
    return Anchor(id=f"anchor-{i:06d}", class_name=cls, probability=0.96, distribution=dist,
                  centroid=(x, y, 0.75 + ext[2] / 2), extents=ext, last_seen=4.0, observations=3)


@pytest.fixture(scope="module")
def table():
    d = load_domain("tabletop")
    n = d.class_names
    plate, cutlery = (0.26, 0.26, 0.025), (0.03, 0.19, 0.015)  # cutlery along y: pointing at the diner
    anchors = [
        # A diner at the front border (y = -0.45) faces +y: their left is -x. Fork left, knife right: complete.
        thing(0, "Plate", 0.0, -0.28, plate, n), thing(1, "Fork", -0.18, -0.28, cutlery, n),
        thing(2, "Knife", 0.18, -0.28, cutlery, n),
        # A diner at the back border faces -y: their left is +x. Only a fork: the knife is missing.
        thing(3, "Plate", 0.0, 0.28, plate, n), thing(4, "Fork", 0.18, 0.28, cutlery, n),
    ]
    store = WorldStore()
    store.write(anchors, d, WriteContext(), support=TABLE)
    store.add_ontology(d)  # the question reads its rule (CompletePlaceSetting's definition) from there
    return d, store


def test_sparql_lists_the_incomplete_setting_and_what_it_lacks(table) -> None:
    _, store = table
    query = (ontologies_dir() / "queries" / "incomplete-place-settings.rq").read_text()
    rows = store.query(query)
    assert [(r["plate"].rsplit("/", 1)[1], r["lacks"]) for r in rows] == [("anchor-000003", "a knife to its right")]


@requires_java
def test_hermit_classifies_the_complete_place_setting(table) -> None:
    _, store = table
    extra = _to_rdflib(store.graph_quads(WriteContext().graph.value))
    result = check_consistency(load_ontology(shipped_ontology("tabletop")), reasoner="hermit", extra=extra)
    assert result.consistent
    complete = {iri.rsplit("/", 1)[1] for iri, types in result.inferred_types.items() if T + "CompletePlaceSetting" in types}
    assert complete == {"anchor-000000"}
