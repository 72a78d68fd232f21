"""The place-setting rule is the ontology's: the domain model reads tabletop:CompletePlaceSetting's definition, and the
shipped SPARQL question and the demo's Python check both apply it, so that an edited definition changes both."""

from __future__ import annotations

import numpy as np
import pytest

from kbrec import load_domain
from kbrec._resources import ontologies_dir
from kbrec.anchoring import Anchor, anchors_to_batch
from kbrec.demo import incomplete_place_settings
from kbrec.geometry import Supports, box_gap
from kbrec.synth import relation_holds
from kbrec.writeback import WorldStore, WriteContext

K = "https://w3id.org/kbrec/ontologies/core#"
T = "https://w3id.org/kbrec/ontologies/tabletop#"
TABLE = Supports(np.array([[0.0, 0.0, 0.75]]), np.array([[[0.7, 0.45], [-0.7, 0.45], [-0.7, -0.45], [0.7, -0.45]]]))
PLATE, CUTLERY = (0.26, 0.26, 0.025), (0.03, 0.19, 0.015)  # cutlery along y: pointing at the diner
QUESTION = (ontologies_dir() / "queries" / "incomplete-place-settings.rq").read_text()


class _World:
    """The part of the world model the Python check uses: its domain, its anchors, and ``related`` (the planner's
    geometry, as ``World.related`` computes it)."""

    def __init__(self, domain, anchors) -> None:
        self.domain, self._anchors, self.support = domain, anchors, TABLE

    def anchors(self) -> list[Anchor]:
        return list(self._anchors)

    def related(self, anchor_id: str, relation: str) -> list[Anchor]:
        j = [a.id for a in self._anchors].index(anchor_id)
        others = np.array([i for i in range(len(self._anchors)) if i != j], dtype=np.int64)
        batch = anchors_to_batch(self._anchors, self.domain.class_names, self.support)
        others = others[box_gap(batch.primitives, others, np.full(len(others), j)) <= self.domain.context_range]
        holds = relation_holds(batch, others, np.full(len(others), j), np.full(len(others), relation),
                               context_range=self.domain.context_range, contact_tolerance=self.domain.contact_tolerance)
        return [self._anchors[i] for i in others[holds]]


def _table(domain) -> list[Anchor]:
    def thing(i: int, cls: str, x: float, y: float, ext: tuple[float, float, float], unknown: bool = False) -> Anchor:
        dist = {n: (0.96 if n == cls else 0.005) for n in domain.class_names}
        return Anchor(id=f"anchor-{i:06d}", class_name=cls, probability=0.96, distribution=dist,
                      centroid=(x, y, 0.75 + ext[2] / 2), extents=ext, last_seen=4.0, observations=3, unknown=unknown)

    return [
        # A diner at the front border (y = -0.45) faces +y: their left is -x. Fork left, knife right: complete.
        thing(0, "Plate", 0.0, -0.28, PLATE), thing(1, "Fork", -0.18, -0.28, CUTLERY),
        thing(2, "Knife", 0.18, -0.28, CUTLERY),
        # A diner at the back border faces -y: their left is +x. Only a fork (and a spoon on the right).
        thing(3, "Plate", 0.0, 0.28, PLATE), thing(4, "Fork", 0.18, 0.28, CUTLERY), thing(5, "Spoon", -0.18, 0.28, CUTLERY),
        # A plate at the right border, with an unknown object (most like a knife) to its right, which fits no class.
        thing(6, "Plate", 0.45, 0.0, PLATE), thing(7, "Knife", 0.45, 0.18, CUTLERY, unknown=True),
    ]


def _both_answers(domain) -> tuple[list[tuple[str, str]], list[tuple[str, str]]]:
    anchors = _table(domain)
    store = WorldStore()
    store.write(anchors, domain, WriteContext(), support=TABLE)
    store.add_ontology(domain)
    sparql = sorted((r["plate"].rsplit("/", 1)[1], r["lacks"]) for r in store.query(QUESTION))
    return sparql, incomplete_place_settings(_World(domain, anchors))


def test_the_domain_model_reads_the_definition() -> None:
    (defined,) = load_domain("tabletop").defined_classes
    assert (defined.iri, defined.label, defined.base) == (T + "CompletePlaceSetting", "complete place setting", T + "Plate")
    assert {(r.property_iri, r.inverse_iri, r.class_iri, r.description) for r in defined.requirements} == {
        (K + "isRightOf", K + "isLeftOf", T + "Fork", "a fork to its left"),
        (K + "isLeftOf", K + "isRightOf", T + "Knife", "a knife to its right")}


@pytest.mark.parametrize("name", ["office", "home"])
def test_the_room_domains_define_no_rules(name: str) -> None:
    assert load_domain(name).defined_classes == ()


def test_sparql_and_python_give_the_same_answer() -> None:
    sparql, python = _both_answers(load_domain("tabletop"))
    expected = [("anchor-000003", "a knife to its right"), ("anchor-000006", "a fork to its left"),
                ("anchor-000006", "a knife to its right")]
    assert sparql == expected
    assert python == expected


def test_an_edited_definition_changes_both_answers(mutated) -> None:
    """Knife -> Spoon in the definition alone: a spoon to the plate's right completes it, for SPARQL and Python."""
    knife = f'<owl:onProperty rdf:resource="{K}isLeftOf"/>\n                        <owl:someValuesFrom rdf:resource="{T}Knife"/>'
    spoon = knife.replace(T + "Knife", T + "Spoon")
    domain = load_domain(mutated("tabletop", (knife, spoon)))
    sparql, python = _both_answers(domain)
    expected = [("anchor-000000", "a spoon to its right"), ("anchor-000006", "a fork to its left"),
                ("anchor-000006", "a spoon to its right")]
    assert sparql == expected
    assert python == expected


def test_a_store_without_the_ontology_says_so_instead_of_answering_none() -> None:
    domain = load_domain("tabletop")
    store = WorldStore()
    store.write(_table(domain), domain, WriteContext(), support=TABLE)
    (row,) = store.query(QUESTION)
    assert row["plate"] is None and "lacks the tabletop ontology" in row["lacks"]
