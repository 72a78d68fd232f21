"""``kbrec validate``: SHACL shapes, the OWL reasoner and the domain-model derivation over one ontology file."""

from __future__ import annotations

import functools
from pathlib import Path
from typing import Literal

import pyshacl
from oxrdflib import OxigraphStore
from rdflib import Graph, URIRef
from rdflib.namespace import SH

from kbrec._errors import OntologyLoadError
from kbrec._resources import shapes_dir, shipped_ontology
from kbrec.domain import build_domain_model, local_name
from kbrec.kb import KnowledgeBase, check_consistency, load_ontology, quiet_ill_typed_literals
from kbrec.validation._report import Problem, ValidationReport

__all__ = ["validate", "validate_with_shapes"]


@functools.lru_cache(maxsize=4)
def _shapes(path: Path) -> Graph:
    return Graph().parse(path, format="turtle")


def _label(kb: KnowledgeBase, node: object) -> str:
    if isinstance(node, URIRef):
        return local_name(str(node))
    return str(node)


def _where(kb: KnowledgeBase, focus: object) -> tuple[str, str]:
    """(file name, subject) for a SHACL focus node."""
    if isinstance(focus, URIRef):
        doc = kb.document_of(str(focus))
        return (doc.path.name if doc else kb.root.path.name), local_name(str(focus))
    return kb.root.path.name, ""


def validate_with_shapes(kb: KnowledgeBase, shapes: Path | None = None) -> list[Problem]:
    """Run the SHACL shapes (default ``shapes/ontology.ttl``) over an ontology and its imports."""
    shapes_graph = _shapes(shapes or shapes_dir() / "ontology.ttl")
    # pySHACL's SPARQL constraints run on Oxigraph's engine when the data graph lives in an Oxigraph store.
    data = Graph(store=OxigraphStore())
    with quiet_ill_typed_literals():
        for s, p, o, _ in kb.dataset.quads((None, None, None, None)):
            data.add((s, p, o))
        _, results, _ = pyshacl.validate(data, shacl_graph=shapes_graph, advanced=True, allow_warnings=True, inplace=True)
    problems = []
    for result in results.subjects(SH.resultSeverity, None):
        focus = results.value(result, SH.focusNode)
        message = results.value(result, SH.resultMessage)
        path = results.value(result, SH.resultPath)
        value = results.value(result, SH.value)
        severity = str(results.value(result, SH.resultSeverity)).rsplit("#", 1)[-1].lower()
        text = str(message) if message else f"constraint {local_name(str(results.value(result, SH.sourceConstraintComponent)))} failed"
        for term in (path, value):
            if isinstance(term, URIRef):
                for form in (f"<{term}>", str(term)):
                    text = text.replace(form, local_name(str(term)))
        if isinstance(path, URIRef) and local_name(str(path)) not in text:
            text = f"{local_name(str(path))}: {text}"
        if value is not None and _label(kb, value) not in text:
            text = f"{text} (got {_label(kb, value)!r})"
        file, subject = _where(kb, focus)
        label = kb.label(str(focus)) if isinstance(focus, URIRef) else None
        if label and str(label) != subject:
            subject = f"{subject} ({label})"
        problems.append(Problem(file, subject, text, "shapes", {"violation": "violation", "warning": "warning"}.get(severity, "info")))
    return sorted(set(problems), key=lambda p: (p.file, p.subject, p.message))


def validate(path: str | Path, *, reasoner: Literal["auto", "hermit", "owlrl", "none"] = "auto",
             shapes: Path | None = None) -> ValidationReport:
    """Validate one ontology: SHACL shapes, then OWL consistency, then the domain model kbrec derives from it.

    Parameters
    ----------
    path : str or Path
        Ontology file (RDF/XML), or a shipped domain name.
    reasoner : {'auto', 'hermit', 'owlrl', 'none'}, default='auto'
        ``auto`` uses HermiT when Java is available, otherwise owlrl (and says so).

    Raises
    ------
    OntologyLoadError
        The file, or one of its imports, cannot be read at all (missing, malformed RDF/XML, unresolved import).
    """
    if reasoner not in ("auto", "hermit", "owlrl", "none"):
        raise ValueError(f"reasoner not supported: {reasoner!r}; use 'auto', 'hermit', 'owlrl' or 'none'")
    file = shipped_ontology(path)
    kb = load_ontology(file)
    problems = validate_with_shapes(kb, shapes)
    checks = ["shapes"]
    result = None
    if reasoner != "none":
        try:
            result = check_consistency(kb, reasoner=reasoner)
        except OntologyLoadError as exc:
            problems += [Problem(kb.root.path.name, "", text, "reasoner") for text in exc.problems]
    if result is not None:
        checks.append(result.reasoner)
        if not result.consistent:
            detail = "; ".join(result.messages)
            problems.append(Problem(kb.root.path.name, "", f"{result.reasoner} finds the ontology inconsistent: no world can satisfy all its axioms"
                                    + (f" ({detail})" if detail else "")
                                    + ". Typical causes: an individual in two disjoint classes, a value outside a property's range. "
                                    "In Protégé: Reasoner > HermiT > Start reasoner, then 'Explain' on the inconsistency", "reasoner"))
        for iri in result.unsatisfiable_classes:
            doc = kb.document_of(iri)
            problems.append(Problem(doc.path.name if doc else kb.root.path.name, local_name(iri),
                                    f"class is unsatisfiable under {result.reasoner} (equivalent to owl:Nothing): no object can belong to it; "
                                    "check its disjointness and restriction axioms", "reasoner"))
    model = None
    if not kb.query("domains"):
        problems.append(Problem(kb.root.path.name, "", "declares no kbrec:Domain individual, so it is read as a vocabulary: "
                                "no domain model derived", "domain model", "info"))
    elif not any(p.severity == "violation" for p in problems):
        checks.append("domain model")
        try:
            model = build_domain_model(kb)
        except OntologyLoadError as exc:
            problems += [Problem(kb.root.path.name, "", text, "domain model") for text in exc.problems]
    return ValidationReport(str(file), tuple(problems), result, model, tuple(checks))
