"""owlrl 7 reports every zero xsd:double as ill-typed; kbrec must not call a knowledge base with a 0.0 inconsistent."""

from rdflib import Graph, Literal, URIRef
from rdflib.namespace import XSD

from kbrec._resources import shipped_ontology
from kbrec.kb import check_consistency, load_ontology


def test_zero_doubles_are_not_inconsistent() -> None:
    g = Graph()
    for i, lexical in enumerate(["0.0", "0", "-0.0", "0.0E0"]):
        g.add((URIRef(f"urn:kbrec:test:{i}"), URIRef("https://w3id.org/kbrec/ontologies/core#boxYaw"),
               Literal(lexical, datatype=XSD.double)))
    result = check_consistency(load_ontology(shipped_ontology("tabletop")), reasoner="owlrl", extra=g)
    assert result.consistent, result.messages
