"""The world stores: the embedded one (Oxigraph in memory, durable in a folder through a journal) and the base that
the SPARQL-server store shares. Each robot's anchors live in their own named graph, and a write replaces that
graph at once, so a reader (or a store reopened after a crash) sees the old world or the new one, never half."""

from __future__ import annotations

import re
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np
import pyshacl
from pyoxigraph import BlankNode, Literal, NamedNode, Quad, RdfFormat, Store
from rdflib import BNode, Graph, Literal as RdfLiteral, URIRef

from kbrec._errors import KbrecError
from kbrec._resources import shapes_dir
from kbrec.anchoring import Anchor
from kbrec.domain import DomainModel
from kbrec.kb import KBREC
from kbrec.scenes import COORDINATE_LIMIT
from kbrec.writeback._journal import Journal
from kbrec.writeback._triples import WORLD_BASE, WriteContext, anchor_ntriples

__all__ = ["StoreBackend", "WorldStore", "WriteBackError", "WriteReport", "check_anchors", "SHACL_LIMIT",
           "where_group_start"]

_SAFE_ID = re.compile(r"[A-Za-z0-9._-]+")
_SOURCE_DIGEST = f"{KBREC}sourceDigest"  # the store's own bookkeeping, not a term of core
_ANCHOR = str(KBREC.Anchor)
SHACL_LIMIT = 500
"""Writes of up to this many anchors are also validated with pySHACL against ``shapes/writeback.ttl``; larger
ones by the vectorised checks alone, which test the same constraints (pySHACL needs seconds per 1,000 anchors)."""
REBUILD_CHURN = 200_000
"""The in-memory store is rebuilt once this many statements, and at least 4 times its size, were written (added or
removed) since the last rebuild: the dead terms stay within a few times the live store, and a robot that replaces
its whole world every time pays for one rebuild every second write at the most."""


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


def check_anchors(anchors: Sequence[Anchor]) -> list[str]:
    """The write-back constraints, vectorised: finite geometry within ``COORDINATE_LIMIT``, extents >= 0,
    probabilities in [0, 1] summing to 1,
    at least one observation, first seen <= last seen. Returns one line per problem."""
    problems: list[str] = []
    if not anchors:
        return problems
    ids = [a.id for a in anchors]
    problems += [f"anchor id {i!r} may only hold letters, digits, '.', '_' and '-' (it becomes part of an IRI)"
                 for i in ids if not _SAFE_ID.fullmatch(str(i))]
    if len(set(ids)) != len(ids):
        from collections import Counter

        repeated = [i for i, n in Counter(ids).items() if n > 1]
        problems.append(f"anchor ids are not unique: {', '.join(map(repr, repeated[:5]))}"
                        + (f" and {len(repeated) - 5} more" if len(repeated) > 5 else ""))
    c = np.array([a.centroid for a in anchors], float)
    e = np.array([a.extents for a in anchors], float)
    p = np.array([a.probability for a in anchors], float)
    sizes = np.array([len(a.distribution) for a in anchors])
    values = np.fromiter((v for a in anchors for v in a.distribution.values()), float, count=int(sizes.sum()))
    owner = np.repeat(np.arange(len(anchors)), sizes)
    bad_values = np.bincount(owner, weights=~(np.isfinite(values) & (values >= -1e-9)), minlength=len(anchors))
    sums = np.bincount(owner, weights=np.where(np.isfinite(values), values, 0.0), minlength=len(anchors))
    first = np.array([a.first_seen for a in anchors], float)
    last = np.array([a.last_seen for a in anchors], float)
    obs = np.array([a.observations for a in anchors])
    with np.errstate(invalid="ignore"):
        far = np.isfinite(c).all(axis=1) & (np.abs(c) > COORDINATE_LIMIT).any(axis=1)
        huge = np.isfinite(e).all(axis=1) & (e > COORDINATE_LIMIT).any(axis=1)
    checks = [(~np.isfinite(c).all(axis=1), "centroid is not finite"),
              (far, f"centroid is more than {COORDINATE_LIMIT:g} m from the origin (not metres?)"),
              (~np.isfinite(e).all(axis=1) | (e < 0).any(axis=1), "extents are not finite numbers >= 0"),
              (huge, f"extents are larger than {COORDINATE_LIMIT:g} m (not metres?)"),
              (~((p >= 0) & (p <= 1)), "recognition probability is not in [0, 1]"),
              ((bad_values > 0) | ~(np.abs(sums - 1) < 1e-3), "class distribution is not probabilities summing to 1"),
              (obs < 1, "has no observation"), (~(first <= last), "is last seen before it was first seen")]
    for bad, what in checks:
        problems += [f"anchor {ids[i]}: {what}" for i in np.flatnonzero(bad)]
    return problems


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


class WorldStore(StoreBackend):
    """The embedded store: Oxigraph in memory, no server; with a folder, it is durable and survives restarts.

    Parameters
    ----------
    path : str or Path, optional
        A folder that keeps the store: a snapshot and a journal of every write since (see ``_journal``), locked
        against a second process. None keeps it in memory only (tests).
    read_only : bool, default=False
        Open an existing folder for queries only: no file is created, cut or deleted (a torn tail a crash left is
        ignored, not cut off), several readers may hold the folder at once, and it works on a read-only mount.
        Writes raise ``KbrecError``.

    Attributes
    ----------
    notes : tuple of str
        What opening the folder found and did (a transaction torn by a crash, dropped or ignored).

    Raises
    ------
    StoreDamagedError
        The folder's snapshot or journal is damaged (not just torn by a crash); no file was changed.
    """

    def __init__(self, path: str | Path | None = None, *, read_only: bool = False) -> None:
        self.path = None if path is None else Path(path)
        self.read_only = read_only
        self.store = Store()
        self._written: dict[str, set[str]] = {}  # graph -> the statements this store last wrote
        self._lock = threading.RLock()  # writes, and the reads that must not see a write half-done
        self._churn = 0  # statements removed or added since the store was last rebuilt
        self._unprojected: dict[str, set[str]] = {}  # query -> the variables pyoxigraph would not substitute in it
        self._versions: dict[str, int] = {}  # graph -> how many times this store replaced it
        self._journal: Journal | None = None
        self._lockfile = None
        self.notes: tuple[str, ...] = ()
        if self.path is not None:
            self._open_folder(self.path)

    def _open_folder(self, folder: Path) -> None:
        if folder.exists() and not folder.is_dir():
            raise KbrecError(f"{folder}: is a file, not a store folder; give a folder (it is created if missing)")
        if (folder / "CURRENT").exists():
            raise KbrecError(f"{folder}: holds an Oxigraph RocksDB store, not a kbrec store folder; give a new folder")
        if self.read_only and not folder.is_dir():
            raise KbrecError(f"{folder}: no store there; write one first (kbrec simulate --store DIR)")
        self._lockfile = lock_folder(folder, shared=self.read_only)
        self._journal = Journal(folder, read_only=self.read_only)
        try:
            self._journal.open(self.store)
        except BaseException:
            self.close()
            raise
        self.notes = tuple(self._journal.notes)

    def _update(self, sparql: str) -> None:
        if self.read_only:
            raise KbrecError(f"{self.path}: the store was opened read-only (for queries); open it for writing")
        self.store.update(sparql)
        self._durable("update", "", sparql)

    def _durable(self, kind: str, graph: str, payload: str) -> None:
        """Journal a transaction that has just been applied in memory; compact the journal when it has grown."""
        if self._journal is None:
            return
        self._journal.append(kind, graph, payload)
        if self._journal.needs_compaction():
            self._journal.compact(self.store)

    def close(self) -> None:
        """Release the folder (also done when the store is garbage-collected or the process ends)."""
        if self._journal is not None:
            self._journal.close()
            self._journal = None
        if self._lockfile is not None:
            self._lockfile.close()
            self._lockfile = None

    def __del__(self) -> None:
        self.close()

    def _replace(self, graph: NamedNode, lines: list[str], text: str, stale: NamedNode | None = None) -> int:
        """Two ways to replace a graph. A graph this store wrote itself gets only the difference (``DELETE DATA`` +
        ``INSERT DATA`` in one update, one Oxigraph transaction) when that is smaller than the whole. Otherwise the
        graph is loaded whole with the N-Triples parser, several times faster than parsing the statements as SPARQL
        (see ``_load_whole``). The store holds its folder's lock, so no other process can have changed a graph it
        wrote. The graph ``stale`` is dropped first, in a transaction of its own: a crash between the two leaves
        the old world without its inferences, never the new world with the old ones."""
        if self.read_only:
            raise KbrecError(f"{self.path}: the store was opened read-only (for queries); open it for writing")
        with self._lock:
            self._versions[graph.value] = self._versions.get(graph.value, 0) + 1
            if stale is not None and self.store.contains_named_graph(stale):
                dropped = self._written.pop(stale.value, ())  # first: a failed journal write must not leave it
                self._update(f"DROP SILENT GRAPH {stale}")
                self._churn += len(dropped)
            old = self._written.pop(graph.value, None)
            new = set(lines)
            changed = None
            if old is not None and _difference_may_pay(lines, old):
                removed, added = old - new, new - old
                if len(removed) + len(added) < len(new):
                    self._update(f"DELETE DATA {{ GRAPH {graph} {{\n{chr(10).join(removed)}\n}} }} ;\n"
                                 f"INSERT DATA {{ GRAPH {graph} {{\n{chr(10).join(added)}\n}} }}")
                    changed = len(removed) + len(added)
            if changed is None:
                old_size = len(old) if old is not None else self._graph_size(graph)
                changed = len(lines) + old_size
                self._load_whole(graph, text, old_size, len(lines))
            else:
                self._churn += changed
                if self._churn > REBUILD_CHURN and self._churn > 4 * len(self.store):
                    self._rebuild()
            if "_:" not in text:  # blank nodes cannot be deleted by DATA, nor matched by label; replace those whole
                self._written[graph.value] = new
            return changed

    def _graph_version(self, graph: str) -> int | None:
        with self._lock:
            return self._versions.get(graph, 0)

    def _replace_unless_changed(self, graph: NamedNode, lines: list[str], watched: str, version: int | None) -> bool:
        with self._lock:
            if self._versions.get(watched, 0) != version:
                return False
            self._replace(graph, lines, "\n".join(lines))
            return True

    def _graph_size(self, graph: NamedNode) -> int:
        rows = self.store.query(f"SELECT (COUNT(*) AS ?n) WHERE {{ GRAPH {graph} {{ ?s ?p ?o }} }}")
        return int(next(iter(rows))[0].value)

    def _load_whole(self, graph: NamedNode, text: str, old_size: int, new_size: int) -> None:
        """Make ``text`` the whole of ``graph``, while the journal record for it is written alongside.

        When the graph is most of the store (a robot's own world), a fresh store is filled with the other graphs
        and ``text`` and swapped in at once: readers see the old world or the new one, and the replaced statements
        leave no dead terms behind (Oxigraph's in-memory store keeps those until the store is dropped). Otherwise
        the graph is cleared and loaded in place, two Oxigraph transactions made one by the store's lock, which
        every read through this store takes. Either way the journal has one record for it, replayed whole or not
        at all."""
        pending = self._journal.begin("load", graph.value, text) if self._journal is not None else None
        size = len(self.store)
        churn = self._churn + old_size + new_size
        try:  # copying the other graphs costs less than the dead statements an in-place load leaves, or is due
            if size - old_size < old_size + new_size or (churn > REBUILD_CHURN and churn > 4 * size):
                self._swap_in(graph, text)
            else:
                if old_size:
                    self.store.clear_graph(graph)
                # lenient: the IRIs were validated when the anchors were checked
                self.store.load(text, format=RdfFormat.N_TRIPLES, to_graph=graph, lenient=True)
                self._churn = churn
        except BaseException:
            if pending is not None:
                self._journal.abort(pending)
            raise
        if pending is not None:
            self._journal.finish(pending)
            if self._journal.needs_compaction():
                self._journal.compact(self.store)

    def _swap_in(self, graph: NamedNode, text: str) -> None:
        """A fresh store with every graph but ``graph`` copied and ``graph`` loaded from ``text``, made current."""
        fresh = self._copy(leave_out=graph)
        fresh.load(text, format=RdfFormat.N_TRIPLES, to_graph=graph, lenient=True)
        self.store, self._churn = fresh, 0

    def _copy(self, leave_out: NamedNode | None = None) -> Store:
        """A fresh in-memory store with the live statements of every graph (but ``leave_out``), loaded in one go so
        that a blank node shared by two graphs stays one node."""
        from pyoxigraph import DefaultGraph

        fresh = Store()
        if leave_out is None:
            fresh.load(self.store.dump(format=RdfFormat.N_QUADS), format=RdfFormat.N_QUADS)
            return fresh
        quads = self.store.dump(format=RdfFormat.N_TRIPLES, from_graph=DefaultGraph()).splitlines()
        for g in self.store.named_graphs():
            if g != leave_out:
                fresh.add_graph(g)  # kept when empty
                suffix = f" {g} .".encode()
                triples = self.store.dump(format=RdfFormat.N_TRIPLES, from_graph=g).splitlines()
                quads += [line[:-1].rstrip() + suffix for line in triples if line.endswith(b".")]
        fresh.load(b"\n".join(quads), format=RdfFormat.N_QUADS)
        return fresh

    def _rebuild(self) -> None:
        """Copy the live statements into a fresh in-memory store. Oxigraph's in-memory store keeps every term and
        statement it has ever held (each write brings new timestamps and probabilities): about 30 bytes per written
        statement that a long-running robot would never get back. The copy costs one dump and load of the live
        store."""
        self.store, self._churn = self._copy(), 0

    def _select_bound(self, sparql: str, terms: dict[str, NamedNode | Literal]) -> list[dict[str, Any]]:
        """Bound variables are substituted before evaluation (SEP-0007), so Oxigraph plans with them as constants:
        a property path such as ``rdfs:subClassOf* ?cls`` then starts from the bound class, not from every node.
        pyoxigraph substitutes only projected variables; each one it refuses goes into VALUES instead."""
        from pyoxigraph import Variable

        refused = self._unprojected.get(sparql, set())
        values = {n: t for n, t in terms.items() if n in refused}
        substituted = {n: t for n, t in terms.items() if n not in refused}
        while substituted:
            try:
                prepared = self._bind_values(sparql, values) if values else sparql
                return self._select(prepared, {Variable(n): t for n, t in substituted.items()})
            except _NotProjected as refusal:
                values[refusal.variable] = substituted.pop(refusal.variable)
                if len(self._unprojected) >= 256:  # remembered so that a repeated query is parsed once, not twice
                    self._unprojected.clear()
                self._unprojected.setdefault(sparql, set()).add(refusal.variable)
        return super()._select_bound(sparql, values)

    def _select(self, sparql: str, substitutions: dict | None = None) -> list[dict[str, Any]]:
        with self._lock:
            return self._select_unlocked(sparql, substitutions)

    def _select_unlocked(self, sparql: str, substitutions: dict | None) -> list[dict[str, Any]]:
        from pyoxigraph import QueryBoolean, QuerySolutions

        try:
            result = self.store.query(sparql, use_default_graph_as_union=True, substitutions=substitutions)
        except SyntaxError as exc:
            raise KbrecError(f"the query is not valid SPARQL: {exc}") from None
        except RuntimeError as exc:
            refused = re.search(r"variable \?(\w+) in its SELECT projection", str(exc))
            if refused and substitutions:
                raise _NotProjected(refused.group(1)) from None
            raise KbrecError(f"the query failed: {exc}") from None
        if isinstance(result, QueryBoolean):
            return [{"ask": bool(result)}]
        if not isinstance(result, QuerySolutions):
            raise KbrecError("only SELECT and ASK queries are answered here; use CONSTRUCT through the store itself")
        names = [v.value for v in result.variables]
        return [{n: None if t is None else _python(t) for n, t in zip(names, solution)} for solution in result]

    def rdflib(self) -> Any:
        """The store as an rdflib ``Dataset`` (through oxrdflib, no copy), for code that wants rdflib's API.

        Read from it only: a change made through rdflib bypasses the journal and the write-back checks, so it would
        not survive a restart. Write with :meth:`write`. The view follows the store when a write swaps in a fresh
        Oxigraph store (see ``_load_whole``). Its reads do not take the store's lock, so one made while a graph is
        cleared and loaded in place can see it empty; read through :meth:`query` for isolated reads.
        """
        from rdflib import Dataset

        return Dataset(store=_following_store_class()(self))

    def graph_quads(self, graph: str) -> list[Quad]:
        with self._lock:
            return list(self.store.quads_for_pattern(None, None, None, NamedNode(graph)))

    def graph(self, graph: str) -> Graph:
        return _to_rdflib(self.graph_quads(graph))

    def __len__(self) -> int:
        return len(self.store)


def lock_folder(folder: Path, *, shared: bool) -> Any:
    """Lock a store folder against other processes: exclusively for a writer (creating the folder), shared for a
    reader. A reader on a read-only mount, or of a folder without a lock file, reads unlocked (no writer can be
    there, or none has ever been). Returns the open lock file, or None."""
    import fcntl

    try:
        if shared:
            try:
                handle = open(folder / ".lock", "rb")
            except OSError:  # FileNotFoundError, PermissionError, a read-only mount: nothing to share with
                return None
        else:
            folder.mkdir(parents=True, exist_ok=True)
            handle = open(folder / ".lock", "a+")
    except OSError as exc:
        raise KbrecError(f"{folder}: cannot open the store ({exc})") from None
    try:
        fcntl.flock(handle, (fcntl.LOCK_SH if shared else fcntl.LOCK_EX) | fcntl.LOCK_NB)
    except BlockingIOError:
        handle.close()
        raise KbrecError(f"{folder}: another process has this store open; use a SPARQL server (--store http://...) "
                         "for several processes, or wait for it to finish") from None
    except OSError as exc:
        handle.close()
        raise KbrecError(f"{folder}: cannot lock the store ({exc})") from None
    return handle


def _difference_may_pay(lines: list[str], old: set[str], every: int = 64) -> bool:
    """Whether the difference to ``old`` may be smaller than ``lines`` itself, judged from every 64th line: it is
    when more than half of ``old`` is kept (the estimate is taken with a margin, 40 %; a wrong guess only costs
    time). Saves computing the difference of a world that was replaced."""
    sample = lines[::every]
    kept = sum(line in old for line in sample) * len(lines) / max(len(sample), 1)
    return kept > 0.4 * len(old)


@lru_cache(maxsize=1)
def _following_store_class() -> type:
    """An oxrdflib store that always reads the world store's current Oxigraph store (oxrdflib reaches its store
    through the ``_inner`` property only)."""
    from oxrdflib import OxigraphStore

    class FollowingStore(OxigraphStore):
        def __init__(self, world: WorldStore) -> None:
            super().__init__()
            self._world = world

        @property
        def _inner(self) -> Store:
            return self._world.store

    return FollowingStore


class _NotProjected(Exception):
    """pyoxigraph refused to substitute ``variable``: the query does not project it."""

    def __init__(self, variable: str) -> None:
        super().__init__(variable)
        self.variable = variable


def _python(term: Any) -> Any:
    if isinstance(term, Literal):
        dt = term.datatype.value if term.datatype else ""
        if dt.endswith(("#double", "#float", "#decimal")):
            return float(term.value)
        if dt.endswith("#integer"):
            return int(term.value)
        if dt.endswith("#boolean"):
            return term.value == "true"
        return term.value
    return term.value
