"""Loading ontologies with their imports: parsing, round trips, the catalog, and every kind of bad file."""

from __future__ import annotations

from pathlib import Path

import pytest
from rdflib import Graph
from rdflib.compare import isomorphic
from rdflib.namespace import OWL, RDF

from kbrec import OntologyLoadError
from kbrec.kb import load_ontology, read_catalog

from ..conftest import ALL_FILES, ONTOLOGIES


@pytest.mark.parametrize("name", ALL_FILES)
@pytest.mark.slow
def test_shipped_ontology_parses_in_rdflib_and_round_trips(name: str) -> None:
    path = ONTOLOGIES / f"{name}.owl"
    first = Graph().parse(path, format="xml")
    assert len(first) > 200
    again = Graph().parse(data=first.serialize(format="xml"), format="xml")
    assert isomorphic(first, again)
    turtle = Graph().parse(data=first.serialize(format="turtle"), format="turtle")
    assert isomorphic(first, turtle)


@pytest.mark.parametrize("name", ALL_FILES)
def test_header_has_iri_version_license_and_labels(name: str) -> None:
    g = Graph().parse(ONTOLOGIES / f"{name}.owl", format="xml")
    (onto,) = list(g.subjects(RDF.type, OWL.Ontology))
    assert str(onto) == f"https://w3id.org/kbrec/ontologies/{name}"
    assert str(g.value(onto, OWL.versionIRI)).startswith("https://w3id.org/kbrec/ontologies/20")
    assert g.value(onto, OWL.versionInfo) is not None
    assert g.value(onto, URIRef_license()) is not None
    assert all(label.language == "en" for label in g.objects(None, URIRef_label()))


def URIRef_license():  # noqa: N802 - tiny helpers keep the assertions readable
    from rdflib.namespace import DCTERMS
    return DCTERMS.license


def URIRef_label():  # noqa: N802
    from rdflib.namespace import RDFS
    return RDFS.label


@pytest.mark.parametrize("name", ["office", "home", "tabletop"])
def test_domain_loads_with_core_through_catalog(name: str) -> None:
    kb = load_ontology(ONTOLOGIES / f"{name}.owl")
    assert [d.path.name for d in kb.documents] == [f"{name}.owl", "core.owl"]
    assert kb.root.imports == ("https://w3id.org/kbrec/ontologies/core",)
    assert len(kb) == sum(len(kb.document_graph(d)) for d in kb.documents)


def test_every_property_used_is_declared() -> None:
    kb = load_ontology(ONTOLOGIES / "tabletop.owl")
    rows = kb.query("""
        PREFIX owl: <http://www.w3.org/2002/07/owl#>
        SELECT DISTINCT ?p WHERE {
          ?s ?p ?o .
          FILTER(STRSTARTS(STR(?p), "https://w3id.org/kbrec/"))
          FILTER NOT EXISTS { VALUES ?t { owl:ObjectProperty owl:DatatypeProperty owl:AnnotationProperty } ?p a ?t }
        }""")
    assert rows == []


def test_catalog_maps_iris_to_local_files() -> None:
    mapping = read_catalog(ONTOLOGIES)
    assert mapping["https://w3id.org/kbrec/ontologies/core"] == (ONTOLOGIES / "core.owl").resolve()


def test_missing_file_is_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(OntologyLoadError, match=r"nope\.owl: no such file"):
        load_ontology(tmp_path / "nope.owl")


def test_malformed_rdfxml_names_the_file(mutated) -> None:
    path = mutated("office", ("</owl:Class>", "</owl:Clas>"))
    with pytest.raises(OntologyLoadError, match=r"office\.owl: not well-formed RDF/XML") as info:
        load_ontology(path)
    assert "Traceback" not in str(info.value)


def test_unresolved_import_says_how_to_fix(mutated) -> None:
    path = mutated("office", ('<owl:imports rdf:resource="https://w3id.org/kbrec/ontologies/core"/>',
                              '<owl:imports rdf:resource="https://w3id.org/kbrec/ontologies/core"/>\n'
                              '        <owl:imports rdf:resource="http://example.org/never/fetched"/>'))
    with pytest.raises(OntologyLoadError, match=r"imports <http://example\.org/never/fetched>, which resolves to no local file") as info:
        load_ontology(path)
    assert "catalog-v001.xml" in str(info.value)


def test_import_resolves_without_catalog_by_scanning_the_folder(mutated, tmp_path: Path) -> None:
    path = mutated("office")
    (tmp_path / "catalog-v001.xml").unlink()
    kb = load_ontology(path)
    assert [d.path.name for d in kb.documents] == ["office.owl", "core.owl"]


def test_import_cycle_is_reported(mutated, tmp_path: Path) -> None:
    office = mutated("office")
    core = tmp_path / "core.owl"
    core.write_text(core.read_text().replace(
        '<owl:versionIRI rdf:resource="https://w3id.org/kbrec/ontologies/2026-12-16/core"/>',
        '<owl:versionIRI rdf:resource="https://w3id.org/kbrec/ontologies/2026-12-16/core"/>\n'
        '        <owl:imports rdf:resource="https://w3id.org/kbrec/ontologies/office"/>'))
    with pytest.raises(OntologyLoadError, match="import cycle .*office -> .*core -> .*office"):
        load_ontology(office)


def test_query_binds_values_instead_of_pasting_them() -> None:
    kb = load_ontology(ONTOLOGIES / "office.owl")
    hostile = 'https://w3id.org/kbrec/ontologies/office#Object> . ?x ?y ?z } #'
    with pytest.raises(ValueError, match="query binding root=.* is not a valid IRI"):
        kb.query("classes", root=hostile)
    assert kb.query("classes", root="https://w3id.org/kbrec/ontologies/office#Nothing") == []
    assert kb.query("classes", root="https://w3id.org/kbrec/ontologies/office#Object")
