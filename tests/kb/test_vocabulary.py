"""The closed KBREC namespace mirrors the core ontology, and typos raise."""

import pytest
from rdflib import Graph, URIRef

from kbrec.kb import KBREC, bind_prefixes

from ..conftest import ONTOLOGIES


def test_namespace_matches_core_ontology() -> None:
    g = Graph().parse(ONTOLOGIES / "core.owl", format="xml")
    declared = {str(s) for s in g.subjects() if isinstance(s, URIRef) and str(s).startswith(str(KBREC._NS))}
    in_python = {str(KBREC[name]) for name in KBREC.__annotations__}
    assert in_python == declared, (
        f"kbrec/kb/_vocabulary.py and ontologies/core.owl differ: only in Python {sorted(in_python - declared)}, "
        f"only in core.owl {sorted(declared - in_python)}")


def test_typo_raises() -> None:
    assert str(KBREC.frequencyOfOccurrence).endswith("core#frequencyOfOccurrence")
    with pytest.raises(AttributeError):
        KBREC.frequencyOfOcurrence  # noqa: B018


def test_bind_prefixes_policy() -> None:
    g = bind_prefixes(Graph(), policy="domains")
    assert dict(g.namespaces())["tabletop"] == URIRef("https://w3id.org/kbrec/ontologies/tabletop#")
    with pytest.raises(ValueError, match="prefix policy not supported: 'nope'"):
        bind_prefixes(Graph(), policy="nope")
