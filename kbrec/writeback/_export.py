"""Export a written-back world as an OWL file (RDF/XML) that imports the domain ontology, for Protégé and HermiT."""

from __future__ import annotations

from pathlib import Path

from rdflib import OWL, RDF, URIRef

from kbrec._atomic import atomic_write
from kbrec.domain import DomainModel
from kbrec.kb import bind_prefixes
from kbrec.writeback._store import StoreBackend
from kbrec.writeback._triples import WriteContext

__all__ = ["export_owl"]


def export_owl(store: StoreBackend, domain: DomainModel, path: str | Path, context: WriteContext | None = None) -> Path:
    """Write ``context.robot``'s anchors as an ontology ``<world>/<robot>`` importing the domain ontology.

    Open it in Protégé next to the domain's folder (its catalog resolves the import offline).
    """
    context = context or WriteContext()
    g = store.graph(context.graph.value)
    onto = URIRef(f"{context.prefix}{context.robot}")
    g.add((onto, RDF.type, OWL.Ontology))
    if domain.ontology_iri:
        g.add((onto, OWL.imports, URIRef(domain.ontology_iri)))
    bind_prefixes(g, policy="domains")
    g.bind("world", f"{context.prefix}{context.robot}/")
    path = Path(path)
    data = g.serialize(format="pretty-xml")
    with atomic_write(path, "w", encoding="utf-8") as fh:
        fh.write(data)
    return path
