"""What the README's Protégé steps do, as a script: add the class SaucerPlate to a copy of the tabletop ontology.

SaucerPlate ⊑ Tableware, occurs with frequency low, has typical length, width, height and distance from the table
border, each with its variability as an axiom annotation, and is near a Mug (frequency medium).

    cp -r ontologies my-ontologies
    .venv/bin/python examples/add_saucer.py my-ontologies/tabletop.owl
"""

from __future__ import annotations

import sys
from decimal import Decimal
from pathlib import Path

from rdflib import OWL, RDF, RDFS, XSD, BNode, Graph, Literal, Namespace, URIRef

K = Namespace("https://w3id.org/kbrec/ontologies/core#")
T = Namespace("https://w3id.org/kbrec/ontologies/tabletop#")


def add_saucer(path: Path) -> None:
    g = Graph().parse(path, format="xml")
    saucer = T.SaucerPlate
    if (saucer, RDF.type, OWL.Class) in g:
        raise SystemExit(f"{path}: already has SaucerPlate")
    g.add((saucer, RDF.type, OWL.Class))
    g.add((saucer, RDFS.subClassOf, T.Tableware))  # step 2
    g.add((saucer, RDFS.label, Literal("saucer plate", lang="en")))
    g.add((saucer, RDFS.comment, Literal("A small plate under a cup or for bread. Elicited from common knowledge of "
                                         "restaurant tables; units: m.", lang="en")))
    g.add((saucer, K.frequencyOfOccurrence, K.low))  # step 3
    g.add((saucer, K.hasShapeModel, K.boxShape))
    typical = [(K.hasLength, "0.15", K.low), (K.hasWidth, "0.15", K.low), (K.hasHeight, "0.02", K.veryLow),
               (K.hasDistanceFromSupportBorder, "0.2", K.medium)]
    for prop, value, variability in typical:  # steps 4 and 5
        _annotated_restriction(g, saucer, prop, OWL.hasValue, Literal(Decimal(value), datatype=XSD.decimal),
                               K.variability, variability)
    _annotated_restriction(g, saucer, K.isNearTo, OWL.someValuesFrom, T.Mug, K.frequency, K.medium)  # step 6
    text = g.serialize(format="xml")  # plain RDF/XML: rdflib's pretty-xml drops statements on list nodes
    path.write_text(text)
    print(f"{path}: added SaucerPlate (5 axioms with their annotations)")


def _annotated_restriction(g: Graph, cls: URIRef, prop: URIRef, kind: URIRef, value: object, annotation: URIRef,
                           level: URIRef) -> None:
    """``cls ⊑ (prop kind value)``, and the OWL axiom annotation ``annotation level`` on that SubClassOf axiom."""
    restriction = BNode()
    g.add((restriction, RDF.type, OWL.Restriction))
    g.add((restriction, OWL.onProperty, prop))
    g.add((restriction, kind, value))
    g.add((cls, RDFS.subClassOf, restriction))
    axiom = BNode()
    g.add((axiom, RDF.type, OWL.Axiom))
    g.add((axiom, OWL.annotatedSource, cls))
    g.add((axiom, OWL.annotatedProperty, RDFS.subClassOf))
    g.add((axiom, OWL.annotatedTarget, restriction))
    g.add((axiom, annotation, level))


if __name__ == "__main__":
    add_saucer(Path(sys.argv[1]))
