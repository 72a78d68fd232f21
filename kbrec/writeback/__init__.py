"""Write-back: recognised anchors as OWL individuals in the knowledge-base store (named graph per robot, atomic
replacement, SHACL-validated), queried with SPARQL and exported as an OWL file that imports the domain ontology."""

from kbrec.writeback._export import export_owl
from kbrec.writeback._inference import InferenceReport, write_inferences
from kbrec.writeback._mirror import StoreMirror
from kbrec.writeback._sparql import SparqlStore, StoreUnavailableError, oxigraph_executable
from kbrec.writeback._store import SHACL_LIMIT, StoreBackend, WorldStore, WriteBackError, WriteReport, check_anchors
from kbrec.writeback._triples import (RELATION_PROPERTIES, WORLD_BASE, WriteContext, anchor_iri, anchor_ntriples,
                                     support_iri)

__all__ = ["InferenceReport", "RELATION_PROPERTIES", "SHACL_LIMIT", "WORLD_BASE", "SparqlStore", "StoreBackend", "StoreMirror",
           "StoreUnavailableError",
           "WorldStore", "WriteBackError", "WriteContext", "WriteReport", "anchor_iri", "anchor_ntriples", "check_anchors",
           "export_owl", "open_store", "oxigraph_executable", "support_iri", "write_inferences"]


def open_store(spec: str) -> StoreBackend:
    """A store from a command-line spec: an ``http(s)://`` URL is a SPARQL server, anything else a directory."""
    return SparqlStore(spec) if spec.startswith(("http://", "https://")) else WorldStore(spec)
