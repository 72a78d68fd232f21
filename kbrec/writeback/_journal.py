"""Durability for the embedded store: an in-memory Oxigraph store, persisted in a folder as a snapshot plus an
append-only journal of every transaction since (each record length-prefixed and CRC-checked, fsync'ed).

Why not Oxigraph's own RocksDB store: on this machine it takes 8-10 s to replace a 100,000-statement graph in one
transaction, 25 times the in-memory store; the journal costs one sequential write of the transaction's text.

Crash safety: a transaction is durable once its record is complete on disk. A record cut short by a crash fails
its length or checksum and is dropped (with the torn tail) on the next open, so the world is the one before that
transaction. Compaction writes a new snapshot generation with a new, empty journal (temporary file + rename), and
only then deletes the old generation; an open takes the newest complete snapshot and the journal of its generation.
"""

from __future__ import annotations

import os
import re
import threading
import zlib
from dataclasses import dataclass
from pathlib import Path

from pyoxigraph import NamedNode, RdfFormat, Store

from kbrec._atomic import atomic_write
from kbrec._errors import KbrecError

__all__ = ["Journal"]


@dataclass
class _Pending:
    """A journal record being written: what it holds, where it starts, its length once written, how it went."""

    kind: str
    graph: str
    payload: str
    offset: int
    length: int = 0
    thread: threading.Thread | None = None
    error: BaseException | None = None

_HEADER = re.compile(rb"KBJ1 (load|update) (\d+) ([0-9a-f]{8}) (\S*)\n")
_SNAPSHOT = re.compile(r"snapshot-(\d{6})\.nq")


class Journal:
    """The snapshot and journal files of one store folder (the caller holds the folder's lock)."""

    def __init__(self, folder: Path, *, compact_bytes: int = 256 * 2**20) -> None:
        self.folder = folder
        self.compact_bytes = compact_bytes
        self.generation = 0
        self.notes: list[str] = []
        self._log = None
        self._size = 0
        self._broken = False  # a failed record could not be cut off again: no record may follow it

    def _snapshot(self, generation: int) -> Path:
        return self.folder / f"snapshot-{generation:06d}.nq"

    def _journal(self, generation: int) -> Path:
        return self.folder / f"journal-{generation:06d}.log"

    def open(self, store: Store) -> None:
        """Load the newest snapshot into ``store`` and replay its journal; drop a torn last record."""
        generations = sorted(int(m.group(1)) for p in self.folder.iterdir() if (m := _SNAPSHOT.fullmatch(p.name)))
        self.generation = generations[-1] if generations else 0
        snapshot = self._snapshot(self.generation)
        if snapshot.exists():
            try:
                store.load(path=str(snapshot), format=RdfFormat.N_QUADS)
            except (SyntaxError, OSError) as exc:
                raise KbrecError(f"{snapshot}: the store's snapshot is unreadable ({exc}); restore the folder from a "
                                 "backup or remove it to start empty") from None
        journal = self._journal(self.generation)
        good = 0
        if journal.exists():
            data = journal.read_bytes()
            while good < len(data):
                header = _HEADER.match(data, good)
                if header is None:
                    break
                start = header.end()
                end = start + int(header.group(2))
                payload = data[start:end]
                if end + 1 > len(data) or data[end:end + 1] != b"\n" or f"{zlib.crc32(payload):08x}".encode() != header.group(3):
                    break
                _apply(store, header.group(1).decode(), header.group(4).decode(), payload.decode("utf-8"))
                good = end + 1
            if good < len(data):
                self.notes.append(f"{journal}: dropped a torn last transaction ({len(data) - good} bytes) that a "
                                  "crash cut short; the world is as it was before it")
                with open(journal, "r+b") as f:
                    f.truncate(good)
                    os.fsync(f.fileno())
        for old in generations[:-1]:  # left behind by a compaction that crashed before its cleanup
            self._snapshot(old).unlink(missing_ok=True)
            self._journal(old).unlink(missing_ok=True)
        self._log = open(journal, "ab")
        self._size = good

    def append(self, kind: str, graph: str, payload: str) -> None:
        """Make one transaction durable: its record is written and fsync'ed before this returns."""
        self.finish(self.begin(kind, graph, payload, background=False))

    def begin(self, kind: str, graph: str, payload: str, *, background: bool = True) -> _Pending:
        """Start writing a transaction's record (in a thread: the caller applies the transaction meanwhile, as
        Oxigraph's loader releases the GIL); ``finish`` waits for it, ``abort`` takes it back."""
        if self._broken:
            raise KbrecError(f"{self.folder}: an earlier journal write failed and could not be undone; close the store "
                             "and open the folder again (the world is the one of the last complete write)")
        pending = _Pending(kind, graph, payload, self._size)
        if background:
            pending.thread = threading.Thread(target=self._write, args=(pending,), daemon=True)
            pending.thread.start()
        else:
            self._write(pending)
        return pending

    def _write(self, pending: _Pending) -> None:
        try:  # everything is caught: an error in the thread must reach finish, or the change would pass as durable
            body = pending.payload.encode("utf-8")  # here, not in begin: a whole graph's text is tens of MB
            header = f"KBJ1 {pending.kind} {len(body)} {zlib.crc32(body):08x} {pending.graph}\n".encode()
            self._log.write(header)
            self._log.write(body)
            self._log.write(b"\n")
            self._log.flush()
            os.fsync(self._log.fileno())
            pending.length = len(header) + len(body) + 1
        except BaseException as exc:
            pending.error = exc

    def finish(self, pending: _Pending) -> None:
        if pending.thread is not None:
            pending.thread.join()
        if pending.error is not None:
            try:  # a record cut short would hide every later one at the next open
                self._log.truncate(pending.offset)
                self._log.flush()
            except OSError:
                self._broken = True
            raise KbrecError(f"{self.folder}: could not write the store's journal ({type(pending.error).__name__}: "
                             f"{pending.error}); the change is in memory only and is lost when the process ends. Free "
                             "disk space (or memory) and write again")
        self._size = pending.offset + pending.length

    def abort(self, pending: _Pending) -> None:
        """The transaction failed in memory: cut its record off the journal again."""
        if pending.thread is not None:
            pending.thread.join()
        self._log.truncate(pending.offset)
        self._log.flush()
        os.fsync(self._log.fileno())

    def needs_compaction(self) -> bool:
        return self._size > self.compact_bytes

    def compact(self, store: Store) -> None:
        """Write the whole store as the next snapshot generation, with an empty journal, then drop the old one."""
        new = self.generation + 1
        with atomic_write(self._journal(new), "wb"):
            pass
        with atomic_write(self._snapshot(new), "wb") as f:
            store.dump(f, format=RdfFormat.N_QUADS)
        self._log.close()
        old, self.generation = self.generation, new
        self._snapshot(old).unlink(missing_ok=True)
        self._journal(old).unlink(missing_ok=True)
        self._log = open(self._journal(new), "ab")
        self._size = 0

    def close(self) -> None:
        if self._log is not None:
            self._log.close()
            self._log = None


def _apply(store: Store, kind: str, graph: str, payload: str) -> None:
    if kind == "load":  # the whole content of an (empty) graph
        target = NamedNode(graph)
        if store.contains_named_graph(target):
            store.clear_graph(target)
        store.load(payload, format=RdfFormat.N_TRIPLES, to_graph=target, lenient=True)
    else:
        store.update(payload)
