"""The interface every world store shares (``StoreBackend``), and its write, query and ontology methods.

A write is checked (``_constraints``, and pySHACL for small writes) and then replaces the robot's named graph at
once, so a reader (or a store reopened after a crash) sees the old world or the new one, never half. Queries bind
values in a VALUES block at the start of the WHERE group. The embedded store is ``_embedded.WorldStore``, the
SPARQL-server client ``_sparql.SparqlStore``; both build on this module, which imports neither.
"""

from __future__ import annotations

import re
import time
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import pyshacl
from pyoxigraph import BlankNode, Literal, NamedNode, Quad
from rdflib import BNode, Graph, Literal as RdfLiteral, URIRef

from kbrec._errors import KbrecError
from kbrec._resources import shapes_dir
from kbrec.anchoring import Anchor
from kbrec.domain import DomainModel
from kbrec.kb import KBREC
from kbrec.writeback._constraints import check_anchors
from kbrec.writeback._triples import WORLD_BASE, WriteContext, anchor_ntriples

__all__ = ["StoreBackend", "WriteBackError", "WriteReport", "SHACL_LIMIT", "where_group_start"]

_SOURCE_DIGEST = f"{KBREC}sourceDigest"  # the store's own bookkeeping, not a term of core
_ANCHOR = str(KBREC.Anchor)
SHACL_LIMIT = 500
"""Writes of up to this many anchors are also validated with pySHACL against ``shapes/writeback.ttl``; larger
ones by the vectorised checks alone, which test the same constraints (pySHACL needs seconds per 1,000 anchors)."""


class WriteBackError(KbrecError, ValueError):
    """Anchors could not be written (a SHACL violation or invalid values); nothing was written."""


@dataclass(frozen=True)
class WriteReport:
    graph: str
    anchors: int
    quads: int
    seconds: float
    shacl: bool
    changed: int
    """Statements removed plus added: all of them for a full replacement, the difference for an incremental one."""


@lru_cache(maxsize=1)
def _shapes() -> Graph:
    return Graph().parse(shapes_dir() / "writeback.ttl", format="turtle")


def _to_rdflib(quads: Sequence[Quad]) -> Graph:
    g = Graph()

    def term(t: Any) -> Any:
        if isinstance(t, NamedNode):
            return URIRef(t.value)
        if isinstance(t, BlankNode):
            return BNode(t.value)
        if t.language:
            return RdfLiteral(t.value, lang=t.language)
        return RdfLiteral(t.value, datatype=URIRef(t.datatype.value) if t.datatype else None)

    for q in quads:
        g.add((term(q.subject), URIRef(q.predicate.value), term(q.object)))
    return g


class StoreBackend:
    """What kbrec needs from a store: run a SPARQL update, answer a SELECT/ASK, give a named graph's triples.
    ``write`` and ``query`` are built on those three, so every backend validates and binds the same way."""

    supports_named_graphs = True

    def _update(self, sparql: str) -> None:  # pragma: no cover - interface
        raise NotImplementedError

    def _select(self, sparql: str) -> list[dict[str, Any]]:  # pragma: no cover - interface
        raise NotImplementedError

    def graph(self, graph: str) -> Graph:  # pragma: no cover - interface
        """The triples of one named graph as an rdflib Graph."""
        raise NotImplementedError

    def write(self, anchors: Sequence[Anchor], domain: DomainModel, context: WriteContext | None = None, *,
              support: Any = None, shacl: bool | None = None, verify: bool = False) -> WriteReport:
        """Replace ``context.robot``'s world with ``anchors``, atomically, after validating the new statements.

        ``verify`` reads the graph's anchors back and counts them: for a server that may answer success without
        storing (a proxy's login page with status 200, a read-only endpoint that ignores updates).

        Raises
        ------
        WriteBackError
            An anchor breaks the write-back constraints or shapes; the store is left as it was. With ``verify``,
            also when the store does not hold what was written.
        """
        start = time.perf_counter()
        context = context or WriteContext()
        problems = check_anchors(anchors)
        if problems:
            raise WriteBackError(f"{len(problems)} problem(s); nothing was written:\n  " + "\n  ".join(problems[:20]))
        try:
            lines = anchor_ntriples(anchors, domain, context, support=support)
        except ValueError as exc:  # an anchor of a class the domain lacks, an ontology IRI that is not valid
            raise WriteBackError(f"{exc}; nothing was written") from None
        text = "\n".join(lines)
        use_shacl = len(anchors) <= SHACL_LIMIT if shacl is None else shacl
        if use_shacl:
            conforms, _, report = pyshacl.validate(Graph().parse(data=text, format="nt"), shacl_graph=_shapes())
            if not conforms:
                raise WriteBackError(f"the anchors violate shapes/writeback.ttl; nothing was written:\n{report}")
        changed = self._replace(context.graph, lines, text, stale=context.inferred_graph)
        if verify:
            rows = self._select(f"SELECT (COUNT(DISTINCT ?a) AS ?n) WHERE {{ GRAPH {context.graph} {{ ?a a <{_ANCHOR}> }} }}")
            held = rows[0]["n"] if rows else 0
            if held != len(anchors):
                raise WriteBackError(f"{context.graph.value}: the store answered the write as a success but holds "
                                     f"{held} anchors there, not the {len(anchors)} written; is the URL the server's "
                                     "SPARQL endpoint, and may this user write?")
        return WriteReport(context.graph.value, len(anchors), len(lines), time.perf_counter() - start, use_shacl,
                           changed)

    def _replace(self, graph: NamedNode, lines: list[str], text: str, stale: NamedNode | None = None) -> int:
        """Make ``lines`` (N-Triples) the whole content of ``graph`` in one transaction, and drop the graph
        ``stale`` (the inferences about the old content); returns the statements removed plus added. One update is
        one transaction: readers see the previous world or this one."""
        drop = f"DROP SILENT GRAPH {stale} ;\n" if stale is not None else ""
        self._update(f"{drop}DROP SILENT GRAPH {graph} ;\nINSERT DATA {{ GRAPH {graph} {{\n{text}\n}} }}")
        return len(lines)

    def _graph_version(self, graph: str) -> int | None:
        """How many times this store has replaced ``graph``; None where others write too (a server)."""
        return None

    def _replace_unless_changed(self, graph: NamedNode, lines: list[str], watched: str, version: int | None) -> bool:
        """``_replace`` ``graph`` unless ``watched`` was replaced since it was at ``version``; True if written."""
        self._replace(graph, lines, "\n".join(lines))
        return True

    def add_ontology(self, domain: DomainModel) -> str:
        """Put the domain ontology (with its imports) into its own named graph, replacing an earlier copy, so that
        queries can follow the class hierarchy (``?a a/rdfs:subClassOf* ?cls``). Returns the graph IRI.

        The graph records a digest of the ontology files: the same ontology again changes nothing, and a changed
        one also drops every robot's entailments (``write_inferences``), which an older ontology gave."""
        import hashlib

        from kbrec.kb import load_ontology

        kb = load_ontology(domain.source)
        graph = NamedNode(f"https://w3id.org/kbrec/world/ontology/{domain.name}")
        digest = hashlib.sha256(b"".join(doc.path.read_bytes() for doc in kb.documents)).hexdigest()
        stamp = f'{graph} <{_SOURCE_DIGEST}> "{digest}" .'
        if self.query(f"ASK {{ GRAPH {graph} {{ {stamp[:-2]} }} }}") == [{"ask": True}]:
            return graph.value
        text = kb.union_graph().serialize(format="nt") + stamp + "\n"
        self._replace(graph, text.splitlines(), text)
        rows = self.query(f"SELECT DISTINCT ?g WHERE {{ GRAPH ?g {{ ?s ?p ?o }} FILTER(STRSTARTS(STR(?g), "
                          f"'{WORLD_BASE}') && STRENDS(STR(?g), '/inferred')) }}")
        for row in rows:
            self._replace(NamedNode(row["g"]), [], "")
        return graph.value

    def query(self, sparql: str, **bindings: str) -> list[dict[str, Any]]:
        """Run a SELECT (or ASK) over every graph as one (the union). ``bindings`` are IRIs or plain values, bound in
        a VALUES block at the start of the WHERE group, never pasted into the query text as text of their own: there
        they constrain the pattern before it is evaluated (a trailing VALUES is joined last, after the whole pattern
        has been matched, and after any grouping). Rows are dicts of Python values."""
        if not bindings:
            return self._select(sparql)
        terms: dict[str, NamedNode | Literal] = {}
        for name, value in bindings.items():
            if not name.isidentifier():
                raise KbrecError(f"binding name {name!r} is not a SPARQL variable name")
            v = str(value)
            try:  # pyoxigraph's terms validate and escape: a value can never become query text
                terms[name] = NamedNode(v) if v.startswith(("http://", "https://", "urn:")) else Literal(v)
            except ValueError as exc:
                raise KbrecError(f"binding {name}={v!r} is not a valid IRI ({exc})") from None
        return self._select_bound(sparql, terms)

    def _select_bound(self, sparql: str, terms: dict[str, NamedNode | Literal]) -> list[dict[str, Any]]:
        """``_select`` with variables bound to validated terms: a VALUES block opening the WHERE group."""
        return self._select(self._bind_values(sparql, terms))

    @staticmethod
    def _bind_values(sparql: str, terms: dict[str, NamedNode | Literal]) -> str:
        at = where_group_start(sparql)
        values = f" VALUES ({' '.join('?' + n for n in terms)}) {{ ({' '.join(map(str, terms.values()))}) }} "
        return sparql[:at] + values + sparql[at:]


_TOKEN = re.compile("|".join([
    r'"""(?:[^"\\]|\\.|"(?!""))*"""', r"'''(?:[^'\\]|\\.|'(?!''))*'''",  # long strings
    r'"(?:[^"\\\n]|\\.)*"', r"'(?:[^'\\\n]|\\.)*'",                     # strings
    r'<[^<>"{}|^`\\\x00-\x20]*>', r"#[^\n]*", r"\{"]))                  # IRIs, comments, the brace


def where_group_start(sparql: str) -> int:
    """Index just after the opening brace of the query's WHERE group: the first ``{`` that is not inside a string,
    an IRI or a comment (before it, a SELECT or ASK query has only its prologue, projection and dataset)."""
    for match in _TOKEN.finditer(sparql):
        if match.group() == "{":
            return match.end()
    raise KbrecError("the query has no WHERE group ({ ... }) to bind values in")
