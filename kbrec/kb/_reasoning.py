"""OWL reasoning over a loaded knowledge base: HermiT through owlready2 (Java), owlrl as the pure-Python fallback."""

from __future__ import annotations

import contextlib
import io
import shutil
import re
import time
import warnings
from dataclasses import dataclass, field
from typing import Any, Literal

from rdflib import Graph, Namespace, URIRef
from rdflib.namespace import OWL, RDF, RDFS

from kbrec._errors import OntologyLoadError, ReasonerUnavailableWarning
from kbrec.kb._knowledge_base import KnowledgeBase, quiet_ill_typed_literals

__all__ = ["ReasonerResult", "check_consistency", "java_available"]

_OWLRL_ERRORS = Namespace("http://www.daml.org/2002/03/agents/agent-ont#")


@dataclass(frozen=True, slots=True)
class ReasonerResult:
    """What a reasoner said about a knowledge base."""

    reasoner: Literal["HermiT", "owlrl"]
    consistent: bool
    unsatisfiable_classes: tuple[str, ...]
    messages: tuple[str, ...]
    seconds: float
    note: str = ""
    inferred_types: dict[str, tuple[str, ...]] = field(default_factory=dict)
    """Named classes of each individual of ``extra`` after reasoning, asserted and inferred, superclasses included."""
    inferred_relations: tuple[tuple[str, str, str], ...] = ()
    """Object property assertions between the named individuals of ``extra`` that the reasoner entails and
    ``extra`` does not assert (symmetric, inverse and super-properties), as (subject, property, object) IRIs;
    only when asked for with ``relations=True``."""

    @property
    def ok(self) -> bool:
        return self.consistent and not self.unsatisfiable_classes


def java_available() -> bool:
    """True when a ``java`` executable is on the PATH (HermiT needs it)."""
    import owlready2

    return shutil.which(owlready2.JAVA_EXE) is not None


def check_consistency(kb: KnowledgeBase, *, reasoner: Literal["auto", "hermit", "owlrl"] = "auto",
                      extra: Graph | None = None, relations: bool = False) -> ReasonerResult:
    """Classify the knowledge base (plus optional ``extra`` triples) and report consistency and unsatisfiable classes.

    ``auto`` uses HermiT when Java is available and otherwise owlrl, with a ``ReasonerUnavailableWarning``.
    ``relations`` also collects the object property assertions the reasoner entails among ``extra``'s named
    individuals (``ReasonerResult.inferred_relations``; with HermiT, owlready2 needs 2.5-3.5 s per 1,000 anchors for them).
    """
    if reasoner not in ("auto", "hermit", "owlrl"):
        raise ValueError(f"reasoner not supported: {reasoner!r}; use 'auto', 'hermit' or 'owlrl'")
    if reasoner == "hermit" or (reasoner == "auto" and java_available()):
        return _hermit(kb, extra, relations)
    note = "Java not found on PATH: used owlrl (OWL 2 RL rules, weaker than HermiT's full OWL 2 DL reasoning)"
    if reasoner == "auto":
        warnings.warn(ReasonerUnavailableWarning(note + "; install Java 17+ for HermiT"), stacklevel=2)
    else:
        note = "owlrl (OWL 2 RL rules) as asked"
    return _owlrl(kb, extra, note, relations)


def _named_individuals(extra: Graph | None) -> set[str]:
    return set() if extra is None else {str(s) for s in extra.subjects(RDF.type, OWL.NamedIndividual)}


def _new_relations(entailed: set[tuple[str, str, str]], extra: Graph) -> tuple[tuple[str, str, str], ...]:
    return tuple(sorted(t for t in entailed if (URIRef(t[0]), URIRef(t[1]), URIRef(t[2])) not in extra))


def _relating_properties(world: Any, extra: Graph, named: set[str]) -> list[Any]:
    """The object properties that can relate two of ``extra``'s named individuals: those asserted between them,
    their super-properties and inverses (and theirs). The ontology knows none of these individuals, so no other
    property can get a value among them; asking owlready2 only for these saves a third of its time."""
    declared = set(world.object_properties())
    used = {str(p) for s, p, o in extra if str(s) in named and str(o) in named}
    todo = [p for p in declared if p.iri in used]
    found: set[Any] = set()
    while todo:
        prop = todo.pop()
        if prop in found or prop not in declared:  # ancestors end at owlready2's own base classes
            continue
        found.add(prop)
        todo += list(prop.ancestors())
        if getattr(prop, "inverse", None) is not None:
            todo.append(prop.inverse)
    return sorted(found, key=lambda p: p.iri)


def _hermit(kb: KnowledgeBase, extra: Graph | None, relations: bool = False) -> ReasonerResult:
    import owlready2

    start = time.perf_counter()
    world = owlready2.World()
    # owlready2 gets the triples kbrec parsed (N-Triples, without owl:imports): it then never parses the RDF/XML
    # itself, and never resolves an import, which it would fetch from the network when the import names the
    # ontology by another IRI than its file's (a version IRI, an IRI the catalog maps). Imports first.
    # owlready2 prints parser tracebacks through sys.excepthook; kbrec reports the error itself.
    try:
        with contextlib.redirect_stderr(io.StringIO()):
            for doc in reversed(kb.documents):
                data = kb.document_ntriples(doc, without=(str(OWL.imports),))
                world.get_ontology(doc.iri or doc.path.as_uri()).load(fileobj=io.BytesIO(data), format="ntriples",
                                                                      only_local=True)
            if extra is not None and len(extra):
                data = extra.serialize(format="nt", encoding="utf-8")
                world.get_ontology("urn:kbrec:extra").load(fileobj=io.BytesIO(data), format="ntriples", only_local=True)
    except owlready2.OwlReadyOntologyParsingError as exc:
        world.close()
        detail = exc.args[-1] if exc.args else exc
        if isinstance(detail, tuple):
            detail = detail[-1][0] if detail and isinstance(detail[-1], tuple) else detail[-1]
        raise OntologyLoadError(str(kb.root.path), f"owlready2 (the bridge to HermiT) cannot read it: {detail}") from None
    consistent, messages = True, []
    unsatisfiable: tuple[str, ...] = ()
    inferred: dict[str, tuple[str, ...]] = {}
    entailed: set[tuple[str, str, str]] = set()
    try:
        with world.get_ontology("urn:kbrec:inferences"):
            owlready2.sync_reasoner_hermit(world, infer_property_values=relations, debug=0)
        unsatisfiable = tuple(sorted(c.iri for c in world.inconsistent_classes() if hasattr(c, "iri") and c.iri != str(OWL.Nothing)))
        if extra is not None:
            wanted = {str(x) for x in extra.subjects(RDF.type, None)}
            for individual in world.individuals():
                if individual.iri in wanted:
                    inferred[individual.iri] = tuple(sorted({c.iri for c in individual.INDIRECT_is_a
                                                             if hasattr(c, "iri")}))
        if relations and extra is not None:  # indirect values follow symmetry, inverses and sub-properties
            named = _named_individuals(extra)
            properties = _relating_properties(world, extra, named)
            for individual in world.individuals():
                if individual.iri in named:
                    for prop in properties:
                        # by the property itself: INDIRECT_<name> would take the last property of that short name
                        entailed.update((individual.iri, prop.iri, v.iri)
                                        for v in prop._get_indirect_values_for_individual(individual)
                                        if getattr(v, "iri", None) in named)
    except owlready2.OwlReadyInconsistentOntologyError as exc:
        consistent = False
        messages.append(str(exc).strip().splitlines()[0] if str(exc).strip() else "HermiT: inconsistent ontology")
    except owlready2.OwlReadyJavaError as exc:  # HermiT itself failed, e.g. on a datatype OWL 2 does not define
        raise OntologyLoadError(str(kb.root.path), f"HermiT cannot reason over it: {_java_reason(str(exc))}") from None
    finally:
        world.close()
    new = _new_relations(entailed, extra) if relations and extra is not None and consistent else ()
    return ReasonerResult("HermiT", consistent, unsatisfiable, tuple(messages), time.perf_counter() - start, "", inferred,
                          new)


def _java_reason(text: str) -> str:
    """The line of a Java error output that says what went wrong (its first exception message)."""
    lines = [line.strip() for line in text.splitlines() if line.strip()]
    for line in lines:
        if "Exception" in line and ":" in line and not line.startswith("at "):
            return line.split(": ", 1)[-1][:300] if line.split(": ", 1)[0].endswith("Exception") else line[:300]
    return lines[-1][:300] if lines else "no message"


_ZERO = re.compile(r"Lexical value of the literal '([-+]?0*\.?0*(?:[eE][-+]?\d+)?)' does not match its datatype \(http://www.w3.org/2001/XMLSchema#(?:double|float|decimal)\)")


def _zero_false_alarm(message: str) -> bool:
    """owlrl (7.x) calls every zero of xsd:double/float/decimal ill-typed (it tests the value's truth); they are not."""
    m = _ZERO.fullmatch(message)
    return bool(m) and any(ch == "0" for ch in m.group(1))


def _owlrl(kb: KnowledgeBase, extra: Graph | None, note: str, relations: bool = False) -> ReasonerResult:
    import owlrl

    start = time.perf_counter()
    graph = Graph(store="SimpleMemory")  # rdflib's store without contexts: owlrl runs 20-25 % faster on it
    for source in (kb.union_graph(), extra if extra is not None else Graph()):
        for triple in source:
            graph.add(triple)
    try:
        with quiet_ill_typed_literals():
            owlrl.DeductiveClosure(owlrl.OWLRL_Semantics, axiomatic_triples=False, datatype_axioms=False).expand(graph)
    except (ValueError, ArithmeticError) as exc:  # owlrl stops at the first ill-typed literal
        raise OntologyLoadError(str(kb.root.path), f"owlrl cannot reason over it: {exc or type(exc).__name__} "
                                "(usually a literal whose text does not fit its datatype)") from None
    messages = tuple(sorted(str(m) for m in graph.objects(None, _OWLRL_ERRORS.error) if not _zero_false_alarm(str(m))))
    unsatisfiable = tuple(sorted(str(c) for c in graph.subjects(RDFS.subClassOf, OWL.Nothing)
                                 if c != OWL.Nothing and (c, RDF.type, OWL.Class) in graph))
    inferred = {}
    if extra is not None:
        for subject in {x for x in extra.subjects(RDF.type, None) if isinstance(x, URIRef)}:
            inferred[str(subject)] = tuple(sorted({str(c) for c in graph.objects(subject, RDF.type) if isinstance(c, URIRef)}))
    new: tuple[tuple[str, str, str], ...] = ()
    if relations and extra is not None and not messages:
        named = _named_individuals(extra)
        properties = {p for p in graph.subjects(RDF.type, OWL.ObjectProperty) if not str(p).startswith(str(OWL))}
        new = _new_relations({(str(s), str(p), str(o)) for s, p, o in graph if p in properties and str(s) in named
                              and isinstance(o, URIRef) and str(o) in named}, extra)
    return ReasonerResult("owlrl", not messages, unsatisfiable, messages, time.perf_counter() - start, note, inferred,
                          new)
