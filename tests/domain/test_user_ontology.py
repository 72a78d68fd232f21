"""A user's own ontology that follows the pattern works with no code change.

The ontology is written here with rdflib (not copied from a shipped file), imports the core through its own
catalog, and declares a kitchen with three classes, inherited typical values and a relation.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from rdflib import BNode, Graph, Literal, Namespace, URIRef
from rdflib.namespace import OWL, RDF, RDFS, SKOS, XSD

from kbrec import load_domain
from kbrec.kb import KBREC

from ..conftest import ONTOLOGIES

KITCHEN = Namespace("http://example.org/kitchen#")
KITCHEN_IRI = URIRef("http://example.org/kitchen")
CORE_IRI = URIRef("https://w3id.org/kbrec/ontologies/core")


def _annotated_subclass(g: Graph, cls: URIRef, prop: URIRef, kind: URIRef, value, annotation: URIRef, qv: URIRef) -> None:
    restriction = BNode()
    g.add((cls, RDFS.subClassOf, restriction))
    g.add((restriction, RDF.type, OWL.Restriction))
    g.add((restriction, OWL.onProperty, prop))
    g.add((restriction, kind, value))
    target, axiom = BNode(), BNode()
    g.add((target, RDF.type, OWL.Restriction))
    g.add((target, OWL.onProperty, prop))
    g.add((target, kind, value))
    g.add((axiom, RDF.type, OWL.Axiom))
    g.add((axiom, OWL.annotatedSource, cls))
    g.add((axiom, OWL.annotatedProperty, RDFS.subClassOf))
    g.add((axiom, OWL.annotatedTarget, target))
    g.add((axiom, annotation, qv))


def write_kitchen(folder: Path, sizes: bool = False) -> Path:
    """The kitchen ontology; with ``sizes`` every class also gets a length, width and height (boxes to synthesise)."""
    g = Graph()
    g.add((KITCHEN_IRI, RDF.type, OWL.Ontology))
    g.add((KITCHEN_IRI, OWL.imports, CORE_IRI))
    g.add((KITCHEN_IRI, RDFS.label, Literal("my kitchen", lang="en")))
    for name, parent in [("Thing", KBREC.PhysicalObject), ("Appliance", KITCHEN.Thing), ("Counter", KITCHEN.Thing),
                         ("Kettle", KITCHEN.Appliance), ("Toaster", KITCHEN.Appliance)]:
        g.add((KITCHEN[name], RDF.type, OWL.Class))
        g.add((KITCHEN[name], RDFS.subClassOf, parent))
        g.add((KITCHEN[name], RDFS.label, Literal(name.lower(), lang="en")))
    for name, freq in [("Counter", KBREC.veryHigh), ("Kettle", KBREC.high), ("Toaster", KBREC.low)]:
        g.add((KITCHEN[name], KBREC.frequencyOfOccurrence, freq))
    # Appliances stand at counter height: declared once on the parent, inherited by Kettle and Toaster.
    _annotated_subclass(g, KITCHEN.Appliance, KBREC.hasCentroidHeight, OWL.hasValue, Literal("1.0", datatype=XSD.decimal), KBREC.variability, KBREC.low)
    _annotated_subclass(g, KITCHEN.Kettle, KBREC.hasSize, OWL.hasValue, Literal("0.004", datatype=XSD.decimal), KBREC.variability, KBREC.medium)
    _annotated_subclass(g, KITCHEN.Counter, KBREC.hasCentroidHeight, OWL.hasValue, Literal("0.9", datatype=XSD.decimal), KBREC.variability, KBREC.veryLow)
    _annotated_subclass(g, KITCHEN.Kettle, KBREC.isOn, OWL.someValuesFrom, KITCHEN.Counter, KBREC.frequency, KBREC.veryHigh)
    if sizes:
        for name, (length, width, height) in {"Counter": (2.0, 0.6, 0.05), "Kettle": (0.2, 0.15, 0.25), "Toaster": (0.3, 0.2, 0.2)}.items():
            for prop, value in ((KBREC.hasLength, length), (KBREC.hasWidth, width), (KBREC.hasHeight, height)):
                _annotated_subclass(g, KITCHEN[name], prop, OWL.hasValue, Literal(str(value), datatype=XSD.decimal), KBREC.variability, KBREC.low)
    for name, comp in [("height", KBREC.centroidHeight), ("size", KBREC.volume)]:
        g.add((KITCHEN[name], RDF.type, KBREC.UnaryFeature))
        g.add((KITCHEN[name], KBREC.computedBy, comp))
        g.add((KITCHEN[name], KBREC.featureName, Literal(name)))
        g.add((KITCHEN[name], SKOS.notation, Literal(name[0])))
    g.add((KITCHEN.near, RDF.type, KBREC.PairwiseFeature))
    g.add((KITCHEN.near, KBREC.computedBy, KBREC.horizontalCentroidDistance))
    g.add((KITCHEN.near, KBREC.featureName, Literal("gap")))
    g.add((KITCHEN.basic, RDF.type, KBREC.FeatureSet))
    for f in ("height", "size", "near"):
        g.add((KITCHEN.basic, KBREC.includesFeature, KITCHEN[f]))
    g.add((KITCHEN.domain, RDF.type, KBREC.Domain))
    g.add((KITCHEN.domain, KBREC.primitiveKind, KBREC.orientedBox))
    g.add((KITCHEN.domain, KBREC.contextRange, Literal("0.5", datatype=XSD.decimal)))
    g.add((KITCHEN.domain, KBREC.sceneExtent, Literal("3.0", datatype=XSD.decimal)))
    g.add((KITCHEN.domain, KBREC.defaultFeatureSet, KITCHEN.basic))
    g.add((KITCHEN.domain, KBREC.rootClass, KITCHEN.Thing))
    path = folder / "kitchen.owl"
    g.serialize(path, format="xml")
    (folder / "catalog-v001.xml").write_text(
        '<?xml version="1.0"?>\n<catalog xmlns="urn:oasis:names:tc:entity:xmlns:xml:catalog">\n'
        f'  <uri name="{CORE_IRI}" uri="{(ONTOLOGIES / "core.owl").resolve().as_uri()}"/>\n</catalog>\n')
    return path


@pytest.fixture
def kitchen(tmp_path: Path):
    return load_domain(write_kitchen(tmp_path))


def test_user_domain_model(kitchen) -> None:
    assert kitchen.class_names == ("Counter", "Kettle", "Toaster")
    assert kitchen.name == "kitchen" and kitchen.context_range == 0.5
    kettle = kitchen.resolve_class("Kettle")
    assert kettle.occurrence_probability == 0.8
    values = kitchen.typical_values_of(kettle.iri)
    assert values[str(KBREC.hasCentroidHeight)].mean == 1.0  # inherited from Appliance
    assert values[str(KBREC.hasSize)].std == pytest.approx(0.35 * 0.004)  # medium, relative deviation
    toaster = kitchen.typical_values_of(kitchen.resolve_class("Toaster").iri)
    assert set(toaster) == {str(KBREC.hasCentroidHeight)}
    (relation,) = kitchen.relations
    assert (relation.property_name, relation.probability) == ("isOn", 0.9)
    assert [kitchen.feature(f).name for f in kitchen.feature_set().features] == ["height", "size", "gap"]


def test_user_domain_validates_clean(tmp_path: Path) -> None:
    from kbrec import validate

    report = validate(write_kitchen(tmp_path), reasoner="owlrl")
    assert report.conforms, report.format()
    assert report.domain is not None and report.domain.class_names == ("Counter", "Kettle", "Toaster")


def test_the_segmentation_scale_is_the_ontologys(tmp_path: Path) -> None:
    """A domain states the scale its clouds are segmented at on its kbrec:Domain; what it leaves out comes from its
    segmentation mode's defaults. A bad value is a clear error naming the property."""
    from kbrec.kb import KBREC
    from kbrec.perception import default_params

    (tmp_path / "plain").mkdir()
    (tmp_path / "fine").mkdir()
    plain = default_params(load_domain(write_kitchen(tmp_path / "plain")))
    path = write_kitchen(tmp_path / "fine")
    g = Graph().parse(path)
    g.add((KITCHEN.domain, KBREC.voxelSize, Literal("0.01", datatype=XSD.decimal)))
    g.add((KITCHEN.domain, KBREC.clusterDistance, Literal("0.03", datatype=XSD.decimal)))
    g.serialize(path, format="xml")
    fine = load_domain(path)
    assert dict(fine.segmentation_scale) == {"voxel_size": 0.01, "cluster_eps": 0.03}
    params = default_params(fine)
    assert (params.mode, params.voxel_size, params.cluster_eps) == ("objects", 0.01, 0.03)
    assert params.ransac_distance == plain.ransac_distance  # not stated: the mode's default
    g.set((KITCHEN.domain, KBREC.voxelSize, Literal("-0.01", datatype=XSD.decimal)))
    g.serialize(path, format="xml")
    with pytest.raises(Exception, match="kbrec:voxelSize must be a positive number of metres"):
        load_domain(path)
    from kbrec import validate

    report = validate(path, reasoner="none")
    assert not report.conforms and "kbrec:voxelSize must be one positive number of metres" in report.format()


def test_a_domain_turns_on_splitting_at_concave_creases(tmp_path: Path) -> None:
    """kbrec:splitConcaveParts true on the kbrec:Domain turns on the objects mode's split_concave; absent, it is off;
    a value that is not a boolean is a clear error, from the domain model and from validation."""
    from kbrec import OntologyLoadError, validate
    from kbrec.perception import default_params

    path = write_kitchen(tmp_path)
    assert not load_domain(path).split_concave_parts and not default_params(load_domain(path)).split_concave
    g = Graph().parse(path)
    g.add((KITCHEN.domain, KBREC.splitConcaveParts, Literal(True)))
    g.serialize(path, format="xml")
    assert load_domain(path).split_concave_parts and default_params(load_domain(path)).split_concave
    assert not default_params(load_domain(path), mode="tabletop").split_concave  # only the objects mode splits
    g.set((KITCHEN.domain, KBREC.splitConcaveParts, Literal("often")))
    g.serialize(path, format="xml")
    with pytest.raises(OntologyLoadError, match="kbrec:splitConcaveParts must be true or false"):
        load_domain(path)
    report = validate(path, reasoner="none")
    assert not report.conforms and "kbrec:splitConcaveParts must be one boolean" in report.format()
