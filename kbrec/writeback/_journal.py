"""Durability for the embedded store: an in-memory Oxigraph store, persisted in a folder as a snapshot plus an
append-only journal of every transaction since (each record length-prefixed and CRC-checked, fsync'ed).

Why not Oxigraph's own RocksDB store: on this machine it takes 8-10 s to replace a 100,000-statement graph in one
transaction, 25 times the in-memory store; the journal costs one sequential write of the transaction's text.

What the files promise:

- *A crash* (a process killed, the power lost) can only cut the last record short, since records are appended and
  fsync'ed one after the other. Such a *torn tail* is recognised (the file ends inside the record, and no intact
  record follows) and ignored: the world is the one before that transaction. A writer opening the folder cuts the
  tail off (and says so); a reader leaves the file as it is.
- *A damaged byte* anywhere else (a record whose checksum fails although it is complete, an unreadable header, a
  snapshot whose checksum fails) is an error that names the file, the record and its offset. Nothing is changed
  or dropped: ``check_store`` says what is intact and ``recover_store`` copies the world as of the last intact
  record into a new folder.
- *Compaction* writes a new snapshot generation (its CRC-32 in its name) with a new, empty journal (temporary
  file + rename), and only then deletes the old generation; an open takes the newest snapshot and the journal of
  its generation.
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

__all__ = ["Journal", "JournalRecord", "JournalScan", "StoreDamagedError", "apply_record", "load_snapshot",
           "newest_generation", "scan_journal", "write_fresh"]


class StoreDamagedError(KbrecError):
    """A store folder's snapshot or journal holds a damaged record (not the torn tail a crash leaves); nothing was
    read into the store and no file was changed."""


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


@dataclass(frozen=True, kw_only=True, slots=True)
class JournalRecord:
    """One intact journal record: its number (from 1), where it lies in the file, what it does."""

    number: int
    offset: int
    end: int
    kind: str
    graph: str
    payload: bytes


@dataclass(frozen=True, kw_only=True)
class JournalScan:
    """What a journal file holds, read without changing it.

    ``records`` are the intact records before any damage; ``torn`` the bytes of a torn tail (a crash);
    ``damage`` says what is wrong with the record at ``damage_offset`` (None when the file is intact), and
    ``later`` counts the intact records found after the damaged one (not part of ``records``: a record may depend
    on the ones before it)."""

    path: Path
    size: int
    records: tuple[JournalRecord, ...]
    torn: int = 0
    damage: str | None = None
    damage_offset: int | None = None
    later: int = 0

    @property
    def intact(self) -> bool:
        return self.damage is None

    def damage_message(self) -> str:
        n = len(self.records) + 1
        before = ("There is no record before it" if n == 1 else "Record 1 before it is intact" if n == 2 else
                  f"Records 1-{n - 1} before it are intact")
        return (f"{self.path}: journal record {n} (at byte {self.damage_offset} of {self.size}) is damaged: "
                f"{self.damage}. {before}; {self.later} intact record(s) follow it. "
                "Nothing was read or changed. 'kbrec store check DIR' shows what the folder holds; 'kbrec store "
                "recover DIR --to NEW_DIR' copies the world as of the last intact record into a new folder")


_HEADER = re.compile(rb"KBJ1 (load|update) (\d+) ([0-9a-f]{8}) (\S*)\n")
_SNAPSHOT = re.compile(r"snapshot-(\d{6})(?:-([0-9a-f]{8}))?\.nq")


def _record_at(data: bytes, offset: int) -> tuple[re.Match | None, int | None]:
    """The header at ``offset`` and the record's end (after its newline) if the record there is intact."""
    header = _HEADER.match(data, offset)
    if header is None:
        return None, None
    start = header.end()
    end = start + int(header.group(2))
    intact = (end < len(data) and data[end:end + 1] == b"\n"
              and f"{zlib.crc32(data[start:end]):08x}".encode() == header.group(3))
    return header, (end + 1 if intact else None)


def _intact_after(data: bytes, offset: int) -> int:
    """How many intact records follow ``offset`` (found by their headers, each at the start of a line)."""
    count, at = 0, offset
    while (at := data.find(b"\nKBJ1 ", at)) >= 0:
        header, end = _record_at(data, at + 1)
        if end is not None:
            count += 1
            at = end - 1
        else:
            at += 1
    return count


def scan_journal(path: Path) -> JournalScan:
    """Read a journal file's records without changing it; tell a torn tail (a crash) from damage.

    The tail is torn when the file ends inside its last record, before its declared length (or inside its header),
    and no intact record follows: that is what a crash during an append leaves. Anything else that fails its
    header, length or checksum is damage."""
    data = path.read_bytes() if path.exists() else b""
    records: list[JournalRecord] = []
    pos = 0
    while pos < len(data):
        header, end = _record_at(data, pos)
        if end is not None:
            records.append(JournalRecord(number=len(records) + 1, offset=pos, end=end, kind=header.group(1).decode(),
                                         graph=header.group(4).decode(), payload=data[header.end():end - 1]))
            pos = end
            continue
        later = _intact_after(data, pos)
        if header is None:
            cut_short = b"\n" not in data[pos:] and later == 0
            what = "its header is unreadable"
        else:
            start, declared = header.end(), int(header.group(2))
            crc = header.group(3)
            # a damaged length digit makes an intact record look cut short: its checksum still fits the rest
            length_damaged = data.endswith(b"\n") and f"{zlib.crc32(data[start:-1]):08x}".encode() == crc
            cut_short = start + declared + 1 > len(data) and later == 0 and not length_damaged
            what = ("its length field is damaged" if length_damaged else
                    f"it declares {declared} bytes but {len(data) - start} follow its header"
                    if start + declared + 1 > len(data) else
                    "its checksum fails" if data[start + declared:start + declared + 1] == b"\n" else
                    "it does not end where its length says")
            what += f" ({header.group(1).decode()} of graph <{header.group(4).decode() or 'several'}>)"
        if cut_short:
            return JournalScan(path=path, size=len(data), records=tuple(records), torn=len(data) - pos)
        return JournalScan(path=path, size=len(data), records=tuple(records), damage=what, damage_offset=pos,
                           later=later)
    return JournalScan(path=path, size=len(data), records=tuple(records))


def newest_generation(folder: Path) -> tuple[int, Path | None, list[int]]:
    """The newest snapshot generation in ``folder``, its snapshot file (None for generation 0 without one), and the
    older generations a crashed compaction left behind."""
    found: dict[int, Path] = {}
    for p in folder.iterdir():
        if m := _SNAPSHOT.fullmatch(p.name):
            found[int(m.group(1))] = p
    if not found:
        return 0, None, []
    generations = sorted(found)
    return generations[-1], found[generations[-1]], generations[:-1]


def load_snapshot(store: Store, snapshot: Path) -> None:
    """Load a snapshot file into ``store``, after checking the CRC-32 its name carries (older snapshots carry none)."""
    expected = _SNAPSHOT.fullmatch(snapshot.name).group(2)
    try:
        data = snapshot.read_bytes()
    except OSError as exc:
        raise StoreDamagedError(f"{snapshot}: the store's snapshot cannot be read ({exc})") from None
    if expected is not None and f"{zlib.crc32(data):08x}" != expected:
        raise StoreDamagedError(f"{snapshot}: the store's snapshot is damaged (its checksum is {zlib.crc32(data):08x}, "
                                f"its name says {expected}); nothing was read or changed. Restore the folder from a "
                                "backup; 'kbrec store check DIR' shows what the folder holds")
    try:
        store.load(data, format=RdfFormat.N_QUADS)
    except SyntaxError as exc:
        raise StoreDamagedError(f"{snapshot}: the store's snapshot is unreadable ({exc}); nothing was changed. "
                                "Restore the folder from a backup") from None


class Journal:
    """The snapshot and journal files of one store folder (the caller holds the folder's lock).

    ``read_only`` opens for reading: no file is created, cut or deleted, and appending is refused."""

    def __init__(self, folder: Path, *, compact_bytes: int = 256 * 2**20, read_only: bool = False) -> None:
        self.folder = folder
        self.compact_bytes = compact_bytes
        self.read_only = read_only
        self.generation = 0
        self.notes: list[str] = []
        self._log = None
        self._size = 0
        self._broken = False  # a failed record could not be cut off again: no record may follow it

    def _snapshot(self, generation: int, crc: str) -> Path:
        return self.folder / f"snapshot-{generation:06d}-{crc}.nq"

    def _journal(self, generation: int) -> Path:
        return self.folder / f"journal-{generation:06d}.log"

    def open(self, store: Store) -> None:
        """Load the newest snapshot into ``store`` and replay its journal.

        Raises
        ------
        StoreDamagedError
            The snapshot or a journal record (other than a torn tail) is damaged; ``store`` may hold part of the
            world, no file was changed.
        """
        self.generation, snapshot, older = newest_generation(self.folder)
        journal = self._journal(self.generation)
        scan = scan_journal(journal)  # first: damage is reported before anything is loaded
        if not scan.intact:
            raise StoreDamagedError(scan.damage_message())
        if snapshot is not None:
            load_snapshot(store, snapshot)
        for record in scan.records:
            try:
                apply_record(store, record)
            except (SyntaxError, ValueError, OSError) as exc:
                raise StoreDamagedError(f"{journal}: journal record {record.number} (at byte {record.offset}) is intact "
                                        f"but cannot be applied ({exc}); nothing was changed. 'kbrec store recover DIR "
                                        "--to NEW_DIR' copies the world as of the record before it") from None
        good = scan.size - scan.torn
        if scan.torn:
            if self.read_only:
                self.notes.append(f"{journal}: ignored a torn last transaction ({scan.torn} bytes) that a crash cut "
                                  "short; the world is as it was before it (the file is left as it is; the next "
                                  "write cuts it off)")
            else:
                self.notes.append(f"{journal}: dropped a torn last transaction ({scan.torn} bytes) that a crash cut "
                                  "short; the world is as it was before it")
                with open(journal, "r+b") as f:
                    f.truncate(good)
                    os.fsync(f.fileno())
        self._size = good
        if self.read_only:
            return
        for old in older:  # left behind by a compaction that crashed before its cleanup
            self._remove_generation(old)
        self._log = open(journal, "ab")

    def _remove_generation(self, generation: int) -> None:
        for p in self.folder.glob(f"snapshot-{generation:06d}*.nq"):
            p.unlink(missing_ok=True)
        self._journal(generation).unlink(missing_ok=True)

    def append(self, kind: str, graph: str, payload: str) -> None:
        """Make one transaction durable: its record is written and fsync'ed before this returns."""
        self.finish(self.begin(kind, graph, payload, background=False))

    def begin(self, kind: str, graph: str, payload: str, *, background: bool = True) -> _Pending:
        """Start writing a transaction's record (in a thread: the caller applies the transaction meanwhile, as
        Oxigraph's loader releases the GIL); ``finish`` waits for it, ``abort`` takes it back."""
        if self.read_only:
            raise KbrecError(f"{self.folder}: the store was opened read-only (for queries); open it for writing")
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
        data = store.dump(format=RdfFormat.N_QUADS)
        with atomic_write(self._snapshot(new, f"{zlib.crc32(data):08x}"), "wb") as f:
            f.write(data)
        del data
        self._log.close()
        old, self.generation = self.generation, new
        self._remove_generation(old)
        self._log = open(self._journal(new), "ab")
        self._size = 0

    def close(self) -> None:
        if self._log is not None:
            self._log.close()
            self._log = None


def write_fresh(folder: Path, store: Store) -> None:
    """A new store folder holding ``store`` as its generation-0 snapshot with an empty journal."""
    folder.mkdir(parents=True)
    data = store.dump(format=RdfFormat.N_QUADS)
    with atomic_write(folder / f"journal-{0:06d}.log", "wb"):
        pass
    with atomic_write(folder / f"snapshot-{0:06d}-{zlib.crc32(data):08x}.nq", "wb") as f:
        f.write(data)


def apply_record(store: Store, record: JournalRecord) -> None:
    """Apply one journal record to ``store``."""
    payload = record.payload.decode("utf-8")
    if record.kind == "load":  # the whole content of an (empty) graph
        target = NamedNode(record.graph)
        if store.contains_named_graph(target):
            store.clear_graph(target)
        store.load(payload, format=RdfFormat.N_TRIPLES, to_graph=target, lenient=True)
    else:
        store.update(payload)
