"""The knowledge base: ontologies with their imports in an Oxigraph-backed rdflib dataset, queries, reasoning."""

from kbrec.kb._catalog import CATALOG_NAME, read_catalog
from kbrec.kb._knowledge_base import KnowledgeBase, OntologyDocument, load_ontology, query_text, quiet_ill_typed_literals
from kbrec.kb._reasoning import ReasonerResult, check_consistency, java_available
from kbrec.kb._vocabulary import KBREC, ONTOLOGY_BASE, PREFIX_POLICIES, bind_prefixes

KBREC_NS = str(KBREC._NS)

__all__ = [
    "CATALOG_NAME",
    "KBREC",
    "KBREC_NS",
    "KnowledgeBase",
    "ONTOLOGY_BASE",
    "OntologyDocument",
    "PREFIX_POLICIES",
    "ReasonerResult",
    "bind_prefixes",
    "check_consistency",
    "java_available",
    "load_ontology",
    "query_text",
    "quiet_ill_typed_literals",
    "read_catalog",
]
