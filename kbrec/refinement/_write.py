"""Write a refinement as an ontology a person reviews in Protégé: the original's axioms with new values.

The output is the original document (same IRIs, the same imports) in RDF/XML, where only the refined axioms' values
differ. Each changed axiom carries, as axiom annotations, how many labelled samples it rests on
(``kbrec:sampleCount``) and its value before (``kbrec:previousValue``); an exact deviation or probability is written
beside the qualitative value where that scale is too coarse; typical values that vary together get a
``kbrec:valueCorrelation`` on their class, and pairs of classes that are neighbours more or less often than chance a
``kbrec:neighbourAffinity`` on the first of the two (by name). The header gets a new version IRI and PROV-O
provenance (derived from the original's version IRI and the data file, generated at). A ``catalog-v001.xml`` beside
the output resolves the imports offline, for kbrec and for Protégé.
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from datetime import datetime, timezone
from pathlib import Path

import numpy as np
from rdflib import BNode, Graph, Literal, URIRef
from rdflib.namespace import OWL, PROV, RDF, RDFS, XSD

from kbrec._atomic import atomic_write
from kbrec._errors import KbrecError
from kbrec.domain import local_name
from kbrec.kb import CATALOG_NAME, KBREC, KBREC_NS, load_ontology, read_catalog
from kbrec.refinement._affinities import AffinityChange
from kbrec.refinement._correlations import CorrelationChange
from kbrec.refinement._estimate import OccurrenceChange, Refinement, RelationChange, ValueChange

__all__ = ["write_refined", "refined_graph"]

K = KBREC
_CATALOG_NS = "urn:oasis:names:tc:entity:xmlns:xml:catalog"


def decimal_literal(x: float, digits: int = 4) -> Literal:
    """``x`` to ``digits`` significant digits as an xsd:decimal (never in exponent notation, which xsd:decimal
    does not allow)."""
    text = np.format_float_positional(float(x), precision=digits, unique=False, fractional=False, trim="-")
    return Literal(text.rstrip(".") if "." in text else text, datatype=XSD.decimal)


def _significant(x: float, digits: int = 4) -> str:
    return np.format_float_positional(float(x), precision=digits, unique=False, fractional=False, trim="-").rstrip(".")


def _annotate(g: Graph, axiom: BNode | URIRef, samples: int, previous: str, weight: float | None = None) -> None:
    """The provenance of a changed axiom: its samples, its previous value and the weight it carries forward."""
    for p in (K.sampleCount, K.previousValue, K.weight):
        g.remove((axiom, p, None))
    g.add((axiom, K.sampleCount, Literal(samples, datatype=XSD.nonNegativeInteger)))
    g.add((axiom, K.previousValue, Literal(previous)))
    if weight is not None:
        g.add((axiom, K.weight, decimal_literal(weight)))


def _set_exact(g: Graph, axiom: BNode | URIRef, prop: URIRef, value: float | None) -> None:
    g.remove((axiom, prop, None))
    if value is not None:
        g.add((axiom, prop, decimal_literal(value)))


def _axioms_about(g: Graph, source: URIRef, prop: URIRef) -> list[BNode | URIRef]:
    return [a for a in g.subjects(OWL.annotatedSource, source)
            if (a, RDF.type, OWL.Axiom) in g and (a, OWL.annotatedProperty, prop) in g]


def _apply_value(g: Graph, c: ValueChange) -> None:
    cls, prop = URIRef(c.class_iri), URIRef(c.property_iri)
    new = decimal_literal(c.mean)
    old_std = f"{c.old.std:.4g}" + (f", geometric {np.exp(c.old.log_std):.4g}" if c.old.log_std is not None else "")
    previous = f"{c.old.mean:g} (kbrec:{local_name(c.old.variability)}, sd {old_std})"
    # the restriction itself, and the axiom annotation's copy of it (OWL's reification of the annotated axiom)
    for r in list(g.objects(cls, RDFS.subClassOf)):
        if (r, OWL.onProperty, prop) in g and any(float(v) == c.old.mean for v in g.objects(r, OWL.hasValue)):
            g.set((r, OWL.hasValue, new))
    for a in _axioms_about(g, cls, RDFS.subClassOf):
        target = g.value(a, OWL.annotatedTarget)
        if target is None or (target, OWL.onProperty, prop) not in g:
            continue
        g.set((target, OWL.hasValue, new))
        g.set((a, K.variability, URIRef(c.variability)))
        _set_exact(g, a, K.standardDeviation, c.exact_std)
        _set_exact(g, a, K.geometricStandardDeviation, c.exact_gsd)
        g.remove((a, K.quantiles, None))
        if c.quantiles is not None:
            g.add((a, K.quantiles, Literal(" ".join(f"{p:g}:{_significant(v)}" for p, v in c.quantiles))))
        _annotate(g, a, c.samples, previous, c.weight)


def _apply_relation(g: Graph, c: RelationChange) -> None:
    subject, prop, obj = URIRef(c.subject_iri), URIRef(c.property_iri), URIRef(c.object_iri)
    previous = f"kbrec:{local_name(c.old_frequency)} (p {c.old_probability:.4g})"
    for a in _axioms_about(g, subject, RDFS.subClassOf):
        target = g.value(a, OWL.annotatedTarget)
        if target is None or (target, OWL.onProperty, prop) not in g or (target, OWL.someValuesFrom, obj) not in g:
            continue
        g.set((a, K.frequency, URIRef(c.frequency)))
        _set_exact(g, a, K.probabilityOfRelation, c.exact)
        _annotate(g, a, c.samples, previous, c.weight)


def _assertion_axiom(g: Graph, cls: URIRef, prop: URIRef, value: URIRef | Literal) -> BNode:
    """Add the annotation assertion ``cls prop value`` and the owl:Axiom that annotates it (its provenance goes there)."""
    g.add((cls, prop, value))
    axiom = BNode()
    g.add((axiom, RDF.type, OWL.Axiom))
    g.add((axiom, OWL.annotatedSource, cls))
    g.add((axiom, OWL.annotatedProperty, prop))
    g.add((axiom, OWL.annotatedTarget, value))
    return axiom


def _class_annotation(g: Graph, cls: URIRef, prop: URIRef, value: URIRef | Literal, samples: int, previous: str,
                      weight: float | None = None) -> None:
    """Set a class annotation and annotate that annotation assertion with its provenance."""
    for a in _axioms_about(g, cls, prop):
        g.remove((a, None, None))
    g.remove((cls, prop, None))
    _annotate(g, _assertion_axiom(g, cls, prop, value), samples, previous, weight)


def _apply_occurrence(g: Graph, c: OccurrenceChange) -> None:
    cls = URIRef(c.class_iri)
    old = f"kbrec:{local_name(c.old_occurrence)}" if c.old_occurrence else "none"
    _class_annotation(g, cls, K.frequencyOfOccurrence, URIRef(c.occurrence), c.occurrence_samples,
                      f"{old} (p {c.old_occurrence_probability:.4g})", c.occurrence_weight)
    g.remove((cls, K.probabilityOfOccurrence, None))
    if c.exact_occurrence is not None:
        g.add((cls, K.probabilityOfOccurrence, decimal_literal(c.exact_occurrence)))
    if c.max_instances != c.old_max_instances:
        _class_annotation(g, cls, K.maxInstances, Literal(c.max_instances, datatype=XSD.integer), c.occurrence_samples,
                          str(c.old_max_instances))
    if c.max_instances > 1:
        _class_annotation(g, cls, K.frequencyOfRepetition, URIRef(c.repetition), c.repetition_samples,
                          f"p {c.old_repetition_probability:.4g}", c.repetition_weight)
        g.remove((cls, K.probabilityOfRepetition, None))
        if c.exact_repetition is not None:
            g.add((cls, K.probabilityOfRepetition, decimal_literal(c.exact_repetition)))


def _drop_statements(g: Graph, cls: URIRef, prop: URIRef, names: set[str]) -> None:
    """Remove the class's ``prop`` annotations whose leading words are ``names`` (in any order), with their axiom
    annotations."""
    for old in list(g.objects(cls, prop)):
        if set(str(old).split()[:len(names)]) == names:
            for a in _axioms_about(g, cls, prop):
                if str(g.value(a, OWL.annotatedTarget)) == str(old):
                    g.remove((a, None, None))
            g.remove((cls, prop, old))


def _apply_correlation(g: Graph, c: CorrelationChange) -> None:
    """Replace the class's statement of this pair (in either order) by the pooled one, with its provenance."""
    cls = URIRef(c.class_iri)
    _drop_statements(g, cls, K.valueCorrelation, {local_name(c.first_iri), local_name(c.second_iri)})
    value = Literal(f"{local_name(c.first_iri)} {local_name(c.second_iri)} {c.coefficient:.3f}")
    _annotate(g, _assertion_axiom(g, cls, K.valueCorrelation, value), c.samples, f"{c.old:.3f}" if c.old else "none (drawn independently)", c.weight)


def _apply_affinity(g: Graph, c: AffinityChange) -> None:
    """Replace the pair's statement (on either class) by the pooled one on the first class, with its provenance."""
    for cls, other in ((c.first_iri, c.second_name), (c.second_iri, c.first_name)):
        _drop_statements(g, URIRef(cls), K.neighbourAffinity, {other})
    value = Literal(f"{c.second_name} {c.affinity:.3f}")
    previous = f"{c.old:.3f}" if c.old is not None else "none (chance)"
    _annotate(g, _assertion_axiom(g, URIRef(c.first_iri), K.neighbourAffinity, value), c.samples, previous, c.weight)


def refined_graph(refinement: Refinement, *, data_file: str | Path | None = None, when: datetime | None = None) -> Graph:
    """The original ontology document of ``refinement.domain`` with the refined values and provenance."""
    domain = refinement.domain
    g = Graph()
    g.parse(domain.source, format="xml")
    for c in refinement.values:
        _apply_value(g, c)
    for c in refinement.relations:
        _apply_relation(g, c)
    for c in refinement.occurrences:
        _apply_occurrence(g, c)
    for c in refinement.correlations:
        _apply_correlation(g, c)
    for c in refinement.affinities:
        _apply_affinity(g, c)
    ontology = next(iter(g.subjects(RDF.type, OWL.Ontology)), None)
    if ontology is None:
        raise KbrecError(f"{domain.source}: no owl:Ontology header to refine")
    when = when or datetime.now(timezone.utc).replace(microsecond=0)
    stamp = when.strftime("%Y%m%dT%H%M%SZ")
    original = domain.version_iri or domain.ontology_iri or Path(domain.source).resolve().as_uri()
    g.set((ontology, OWL.versionIRI, URIRef(f"{original.rstrip('/')}/refined-{stamp}")))
    g.add((ontology, PROV.wasDerivedFrom, URIRef(original)))
    if data_file is not None:
        g.add((ontology, PROV.wasDerivedFrom, URIRef(Path(data_file).resolve().as_uri())))
    g.set((ontology, PROV.generatedAtTime, Literal(when.isoformat().replace("+00:00", "Z"), datatype=XSD.dateTime)))
    g.set((ontology, K.refinementPriorWeight, decimal_literal(refinement.prior_weight)))
    g.set((ontology, OWL.versionInfo, Literal(
        f"refined by kbrec refine on {when.date().isoformat()} from {refinement.n_objects} labelled objects in "
        f"{refinement.n_scenes} scenes" + (f" ({Path(data_file).name})" if data_file else "")
        + f"; {len(refinement.values)} typical values, {len(refinement.relations)} relations, "
        f"{len(refinement.occurrences)} occurrences, {len(refinement.correlations)} value correlations and "
        f"{len(refinement.affinities)} neighbour affinities re-estimated", lang="en")))
    return g


def _write_catalog(folder: Path, source: Path) -> Path | None:
    """A catalog beside the output that maps every import of the source (as kbrec resolved it) to its file; an
    existing catalog gains the entries it lacks. Its path when it was written, None when it had them all."""
    kb = load_ontology(source)
    wanted: dict[str, Path] = {}
    for doc in kb.documents[1:]:
        for iri in (doc.iri, doc.version_iri):
            if iri:
                wanted[iri] = doc.path
    present = read_catalog(folder)
    missing = {iri: path for iri, path in wanted.items() if iri not in present}
    if not missing:
        return None
    path = folder / CATALOG_NAME
    ET.register_namespace("", _CATALOG_NS)
    if path.is_file():
        tree = ET.parse(path)
        root = tree.getroot()
    else:
        root = ET.Element(f"{{{_CATALOG_NS}}}catalog", {"prefer": "public"})
        tree = ET.ElementTree(root)
    for iri, target in sorted(missing.items()):
        try:
            uri = os.path.relpath(target, folder)
        except ValueError:  # another drive
            uri = target.as_uri()
        ET.SubElement(root, f"{{{_CATALOG_NS}}}uri", {"id": f"kbrec refine: {local_name(iri)}", "name": iri, "uri": uri})
    with atomic_write(path, "wb") as fh:
        tree.write(fh, encoding="UTF-8", xml_declaration=True)
    return path


def write_refined(refinement: Refinement, output: str | Path, *, data_file: str | Path | None = None,
                  when: datetime | None = None) -> Path:
    """Write the refined ontology to ``output`` (RDF/XML, atomically) and, where the folder's catalog lacks them, the
    catalog entries that resolve its imports offline; the output path."""
    output = Path(output)
    source = Path(refinement.domain.source).resolve()
    if output.resolve() == source:
        raise KbrecError(f"{output}: refusing to overwrite the ontology being refined; a refined ontology is a "
                         "separate file (-o refined.owl)")
    if not output.parent.is_dir():
        raise KbrecError(f"{output}: the folder {output.parent} does not exist")
    g = refined_graph(refinement, data_file=data_file, when=when)
    for prefix, ns in (("kbrec", KBREC_NS), ("prov", str(PROV)), ("owl", str(OWL))):
        g.bind(prefix, ns)
    data = g.serialize(format="xml", encoding="utf-8")  # pretty-xml drops triples on list nodes
    with atomic_write(output, "wb") as fh:
        fh.write(data)
    _write_catalog(output.parent.resolve(), source)
    return output
