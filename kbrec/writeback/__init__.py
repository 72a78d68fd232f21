"""Write-back: recognised anchors as OWL individuals in the knowledge-base store (named graph per robot, atomic
replacement, SHACL-validated), queried with SPARQL and exported as an OWL file that imports the domain ontology."""

from kbrec.writeback._check import RecoveryReport, StoreCheck, check_store, recover_store
from kbrec.writeback._export import export_owl
from kbrec.writeback._inference import InferenceReport, write_inferences
from kbrec.writeback._journal import StoreDamagedError
from kbrec.writeback._mirror import StoreMirror
from kbrec.writeback._sparql import (SparqlStore, StoreResponseError, StoreUnavailableError, StoreWarning,
                                    oxigraph_executable)
from kbrec.writeback._constraints import check_anchors
from kbrec.writeback._embedded import WorldStore
from kbrec.writeback._store import SHACL_LIMIT, StoreBackend, WriteBackError, WriteReport
from kbrec.writeback._triples import (RELATION_PROPERTIES, WORLD_BASE, WriteContext, anchor_iri, anchor_ntriples,
                                     support_iri)

__all__ = ["InferenceReport", "RELATION_PROPERTIES", "RecoveryReport", "SHACL_LIMIT", "WORLD_BASE", "SparqlStore",
           "StoreBackend", "StoreCheck", "StoreDamagedError", "StoreMirror", "StoreResponseError", "StoreUnavailableError",
           "StoreWarning", "WorldStore",
           "WriteBackError", "WriteContext", "WriteReport", "anchor_iri", "anchor_ntriples", "check_anchors",
           "check_store", "export_owl", "open_store", "oxigraph_executable", "recover_store", "support_iri",
           "write_inferences"]


def open_store(spec: str, *, read_only: bool = False, timeout: float | None = None) -> StoreBackend:
    """A store from a command-line spec: an ``http(s)://`` URL is a SPARQL server, anything else a directory.

    ``read_only`` opens a directory for queries (nothing on disk changes); ``timeout`` bounds each request to a
    server (seconds; :class:`SparqlStore`'s default otherwise)."""
    if spec.startswith(("http://", "https://")):
        return SparqlStore(spec) if timeout is None else SparqlStore(spec, timeout=timeout)
    return WorldStore(spec, read_only=read_only)
