"""A reasoner's entailments about a written-back world, written next to it so that SPARQL sees them: the inferred
classes of each anchor (a complete place setting) and the relations that follow from the ontology's property
axioms (isNearTo both ways, isUnder from isOn, every relation as kbrec:spatialRelation)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from rdflib import RDF

from kbrec._errors import KbrecError
from kbrec.domain import DomainModel
from kbrec.kb import KBREC, ReasonerResult, check_consistency, load_ontology
from kbrec.writeback._store import StoreBackend
from kbrec.writeback._triples import WORLD_BASE, WriteContext, _iri

__all__ = ["InferenceReport", "write_inferences"]

_TYPE = "<http://www.w3.org/1999/02/22-rdf-syntax-ns#type>"
_BUILT_IN = ("http://www.w3.org/2002/07/owl#", "http://www.w3.org/2000/01/rdf-schema#",
             "http://www.w3.org/1999/02/22-rdf-syntax-ns#")


@dataclass(frozen=True)
class InferenceReport:
    """What ``write_inferences`` found and wrote."""

    graph: str
    """The named graph that holds the entailments (``WriteContext.inferred_graph``)."""
    types: int
    relations: int
    result: ReasonerResult
    overtaken: bool = False
    """The world was written again while the reasoner ran, so nothing was written: reason again."""

    def summary(self) -> str:
        r = self.result
        if self.overtaken:
            return (f"{r.reasoner}: the world was written again while reasoning ({r.seconds:.1f} s); nothing written, "
                    "reason again")
        if not r.consistent:
            return f"{r.reasoner}: INCONSISTENT ({r.seconds:.1f} s); nothing written: " + "; ".join(r.messages[:3])
        return (f"{r.reasoner}: consistent ({r.seconds:.1f} s); wrote {self.types:,} inferred types and "
                f"{self.relations:,} inferred relations into <{self.graph}>")


def write_inferences(store: StoreBackend, domain: DomainModel, context: WriteContext | None = None, *,
                     reasoner: Literal["auto", "hermit", "owlrl"] = "auto") -> InferenceReport:
    """Reason over the domain ontology and ``context.robot``'s written world, and replace the robot's inference
    graph with the named classes and object property assertions entailed for its individuals but not asserted.

    Queries over the store then see them (``?a a tabletop:CompletePlaceSetting``). The next write of the world
    drops the graph, so it never describes an older world; call this again after it. A write that lands while the
    reasoner runs wins: nothing is written (``InferenceReport.overtaken``). On a SPARQL server, other clients'
    writes in that time are not seen; there, reason where the robot writes. An inconsistent world gets no
    inference graph (an inconsistent ontology entails everything): the report says so.
    """
    context = context or WriteContext()
    version = store._graph_version(context.graph.value)
    world = store.graph(context.graph.value)
    if not len(world):
        rows = store.query(f"SELECT DISTINCT ?g WHERE {{ GRAPH ?g {{ ?s a <{KBREC.Robot}> }} }}")
        worlds = sorted(r["g"].removeprefix(WORLD_BASE).partition("/graph/")[::2] for r in rows)
        there = ", ".join(f"{robot} (world {name})" for name, robot in worlds[:10]) or "none"
        raise KbrecError(f"the store holds no world of robot {context.robot!r} in world {context.world!r} (graph "
                         f"<{context.graph.value}>); the robots' worlds there: {there}. Give the names it was "
                         "written under, or write one first")
    result = check_consistency(load_ontology(domain.source), reasoner=reasoner, extra=world, relations=True)
    graph = context.inferred_graph
    lines: list[str] = []
    types = 0
    if result.consistent:
        asserted = {(str(s), str(o)) for s, o in world.subject_objects(RDF.type)}
        for individual, classes in sorted(result.inferred_types.items()):
            for cls in classes:
                if (individual, cls) not in asserted and not cls.startswith(_BUILT_IN):
                    lines.append(f"{_iri(individual, 'individual')} {_TYPE} {_iri(cls, 'inferred class')} .")
        types = len(lines)
        lines += [f"{_iri(s, 'individual')} {_iri(p, 'property')} {_iri(o, 'individual')} ."
                  for s, p, o in result.inferred_relations]
    if not store._replace_unless_changed(graph, lines, context.graph.value, version):
        return InferenceReport(graph.value, 0, 0, result, overtaken=True)
    return InferenceReport(graph.value, types, len(lines) - types, result)
