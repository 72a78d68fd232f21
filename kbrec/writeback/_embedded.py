"""The embedded world store (``WorldStore``): Oxigraph in memory, no server; with a folder, durable through a
journal (``_journal``) and locked against a second process (``lock_folder``).

A graph it wrote itself is replaced by the difference when that is smaller; a large one is loaded into a fresh
store swapped in at once, and the store is rebuilt when dead terms pile up. Validation, binding and the ontology
graph come from ``StoreBackend`` (``_store``), shared with the SPARQL-server store.
"""

from __future__ import annotations

import re
import threading
from functools import lru_cache
from pathlib import Path
from typing import Any

from pyoxigraph import Literal, NamedNode, Quad, RdfFormat, Store
from rdflib import Graph

from kbrec._errors import KbrecError
from kbrec.writeback._journal import Journal
from kbrec.writeback._store import StoreBackend, _to_rdflib

__all__ = ["WorldStore", "lock_folder"]

REBUILD_CHURN = 200_000
"""The in-memory store is rebuilt once this many statements, and at least 4 times its size, were written (added or
removed) since the last rebuild: the dead terms stay within a few times the live store, and a robot that replaces
its whole world every time pays for one rebuild every second write at the most."""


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
