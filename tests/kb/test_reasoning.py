"""OWL reasoning: HermiT (owlready2, Java) and the owlrl fallback on shipped and inconsistent ontologies."""

from __future__ import annotations

import pytest
import owlready2

from kbrec.kb import check_consistency, load_ontology

from ..conftest import ALL_FILES, ONTOLOGIES, requires_java

INCONSISTENT = (
    "</rdf:RDF>",
    '<owl:NamedIndividual rdf:about="https://w3id.org/kbrec/ontologies/office#thing1">\n'
    '  <rdf:type rdf:resource="https://w3id.org/kbrec/ontologies/office#Wall"/>\n'
    '  <rdf:type rdf:resource="https://w3id.org/kbrec/ontologies/office#Floor"/>\n'
    "</owl:NamedIndividual>\n</rdf:RDF>",
)


@pytest.mark.parametrize("name", ALL_FILES)
def test_shipped_ontology_parses_in_owlready2(name: str) -> None:
    world = owlready2.World()
    kb = load_ontology(ONTOLOGIES / f"{name}.owl")
    for doc in reversed(kb.documents):
        with open(doc.path, "rb") as fh:
            onto = world.get_ontology(doc.iri).load(fileobj=fh, only_local=True)
    assert len(list(onto.classes())) >= 5
    world.close()


@requires_java
@pytest.mark.parametrize("name", ALL_FILES)
def test_shipped_ontology_is_consistent_under_hermit(name: str) -> None:
    result = check_consistency(load_ontology(ONTOLOGIES / f"{name}.owl"), reasoner="hermit")
    assert result.reasoner == "HermiT"
    assert result.consistent and result.unsatisfiable_classes == ()


@pytest.mark.parametrize("name", ["office", "tabletop"])
def test_shipped_ontology_is_consistent_under_owlrl(name: str) -> None:
    result = check_consistency(load_ontology(ONTOLOGIES / f"{name}.owl"), reasoner="owlrl")
    assert result.reasoner == "owlrl" and result.ok, result.messages


@requires_java
def test_hermit_finds_an_individual_in_two_disjoint_classes(mutated) -> None:
    result = check_consistency(load_ontology(mutated("office", INCONSISTENT)), reasoner="hermit")
    assert not result.consistent


def test_owlrl_finds_an_individual_in_two_disjoint_classes(mutated) -> None:
    result = check_consistency(load_ontology(mutated("office", INCONSISTENT)), reasoner="owlrl")
    assert not result.consistent and result.messages


def test_unknown_reasoner_is_rejected() -> None:
    with pytest.raises(ValueError, match="reasoner not supported: 'pellet'"):
        check_consistency(load_ontology(ONTOLOGIES / "office.owl"), reasoner="pellet")  # type: ignore[arg-type]
