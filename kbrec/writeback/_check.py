"""``kbrec store check`` and ``kbrec store recover``: what a store folder holds, read without changing it, and a
copy of its world as of the last intact record when a record is damaged."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from pyoxigraph import Store

from kbrec._errors import KbrecError
from kbrec.kb import KBREC
from kbrec.writeback._journal import (JournalScan, StoreDamagedError, apply_record, load_snapshot, newest_generation,
                                      scan_journal, write_fresh)
from kbrec.writeback._embedded import lock_folder

__all__ = ["RecoveryReport", "StoreCheck", "check_store", "recover_store"]

_ANCHOR = str(KBREC.Anchor)


@dataclass(frozen=True, kw_only=True)
class StoreCheck:
    """The state of one store folder.

    ``problems`` are damage (a snapshot or journal record that fails its checksum); ``notes`` what a crash left
    (a torn tail, which an open ignores) and what older generations remain; ``graphs`` maps each named graph of
    the world as of the last intact record to its (statements, anchors)."""

    folder: Path
    generation: int
    snapshot: Path | None
    journal: JournalScan
    graphs: dict[str, tuple[int, int]] = field(default_factory=dict)
    problems: tuple[str, ...] = ()
    notes: tuple[str, ...] = ()

    @property
    def ok(self) -> bool:
        return not self.problems

    def summary(self) -> str:
        lines = [f"{self.folder}: {'OK' if self.ok else f'{len(self.problems)} problem(s)'}",
                 f"  generation {self.generation}: snapshot {self.snapshot.name if self.snapshot else '(none)'}, "
                 f"journal {self.journal.path.name} ({self.journal.size:,} bytes, {len(self.journal.records)} intact "
                 "record(s))"]
        lines += [f"  damaged: {p}" for p in self.problems]
        lines += [f"  note: {n}" for n in self.notes]
        what = "the world as of the last intact record" if not self.ok else "the world"
        if self.graphs:
            lines.append(f"  {what}: {len(self.graphs)} named graph(s)")
            lines += [f"    <{g}>: {n:,} statements, {a:,} anchors" for g, (n, a) in sorted(self.graphs.items())]
        return "\n".join(lines)


@dataclass(frozen=True, kw_only=True)
class RecoveryReport:
    """What ``recover_store`` copied: the records applied, the ones left out (the damaged one and every later
    one, which may depend on it), and the graphs of the copy."""

    source: Path
    target: Path
    applied: int
    left_out: int
    graphs: dict[str, tuple[int, int]]

    def summary(self) -> str:
        lines = [f"recovered {self.source} into {self.target}: the snapshot and {self.applied} journal record(s); "
                 f"{self.left_out} record(s) left out (the damaged one and those after it)"]
        lines += [f"  <{g}>: {n:,} statements, {a:,} anchors" for g, (n, a) in sorted(self.graphs.items())]
        return "\n".join(lines)


def _graphs(store: Store) -> dict[str, tuple[int, int]]:
    rows = store.query(f"SELECT ?g (COUNT(*) AS ?n) (SUM(IF(?p = rdf:type && ?o = <{_ANCHOR}>, 1, 0)) AS ?a) "
                       "WHERE { GRAPH ?g { ?s ?p ?o } } GROUP BY ?g",
                       prefixes={"rdf": "http://www.w3.org/1999/02/22-rdf-syntax-ns#"})
    return {row[0].value: (int(row[1].value), int(row[2].value)) for row in rows}


def _read(folder: Path) -> tuple[int, Path | None, list[int], JournalScan, Store, str | None]:
    """The folder's newest generation read into a fresh store, as far as it is intact; the snapshot's problem."""
    if not folder.is_dir():
        raise KbrecError(f"{folder}: no store folder there")
    generation, snapshot, older = newest_generation(folder)
    journal = folder / f"journal-{generation:06d}.log"
    if snapshot is None and not journal.exists():
        raise KbrecError(f"{folder}: is not a kbrec store folder (it has no snapshot-*.nq or journal-*.log)")
    scan = scan_journal(journal)
    store = Store()
    if snapshot is not None:
        try:
            load_snapshot(store, snapshot)
        except StoreDamagedError as exc:
            return generation, snapshot, older, scan, Store(), str(exc)
    for record in scan.records:
        apply_record(store, record)
    return generation, snapshot, older, scan, store, None


def _read_shared(folder: Path) -> tuple[int, Path | None, list[int], JournalScan, Store, str | None]:
    """``_read`` under a shared lock of the folder: no writer changes it meanwhile."""
    lock = lock_folder(folder, shared=True) if folder.is_dir() else None
    try:
        return _read(folder)
    finally:
        if lock is not None:
            lock.close()


def check_store(folder: str | Path) -> StoreCheck:
    """Read a store folder without changing it (a shared lock, no file created or cut) and say what it holds.

    Raises
    ------
    KbrecError
        There is no store folder, or a writer holds it.
    """
    folder = Path(folder)
    generation, snapshot, older, scan, store, snapshot_problem = _read_shared(folder)
    problems = [snapshot_problem] if snapshot_problem else []
    if not scan.intact:
        problems.append(scan.damage_message())
    notes = []
    if scan.torn:
        notes.append(f"{scan.path.name}: a torn last transaction ({scan.torn} bytes), as a crash leaves it; ignored "
                     "on open (the world is the one before it), cut off by the next write")
    if older:
        notes.append(f"generation(s) {', '.join(map(str, older))} left by an interrupted compaction; the next write "
                     "removes them")
    return StoreCheck(folder=folder, generation=generation, snapshot=snapshot, journal=scan,
                      graphs={} if snapshot_problem else _graphs(store), problems=tuple(problems), notes=tuple(notes))


def recover_store(folder: str | Path, to: str | Path) -> RecoveryReport:
    """Copy the world of a store folder as of its last intact journal record into a new folder ``to``.

    The source is only read. The copy holds the snapshot and every journal record before the first damaged one;
    the damaged record and all later ones are left out (a record may be a difference to the ones before it).

    Raises
    ------
    KbrecError
        ``to`` exists, the source is missing or held by a writer, or its snapshot itself is damaged (then only a
        backup helps).
    """
    folder, to = Path(folder), Path(to)
    if to.exists():
        raise KbrecError(f"{to}: exists; recover into a new folder (nothing was written)")
    if to.resolve() == folder.resolve():
        raise KbrecError(f"{to}: is the damaged folder itself; recover into a new folder")
    _, _, _, scan, store, snapshot_problem = _read_shared(folder)
    if snapshot_problem:
        raise KbrecError(f"{snapshot_problem.split(';')[0]}; it cannot be recovered from the folder itself, restore "
                         "it from a backup (nothing was written)")
    total = len(scan.records) + (scan.later + 1 if not scan.intact else 0)
    write_fresh(to, store)
    return RecoveryReport(source=folder, target=to, applied=len(scan.records), left_out=total - len(scan.records),
                          graphs=_graphs(store))
