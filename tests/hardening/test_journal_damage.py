"""A damaged byte in a store folder (issue 19, finding 1): reading never truncates or changes a file, a damaged
journal record or snapshot is an error naming the file and the record, ``kbrec store check`` tells what is intact
and ``kbrec store recover`` copies the world as of the last intact record. Only a torn tail (what a crash leaves)
is passed over, and said so."""

from __future__ import annotations

import dataclasses
import hashlib
import sys
from pathlib import Path

import numpy as np
import pytest

from kbrec import load_domain
from kbrec.cli import main
from kbrec.writeback import StoreDamagedError, WorldStore, WriteContext, check_store, recover_store

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
from bench_writeback import anchors  # noqa: E402  (the benchmark's realistic anchors)

pytestmark = pytest.mark.slow  # seconds each: skipped by the contributors' loop, pytest -m 'not slow'

CTX = WriteContext(robot="r1")
COUNT = ("PREFIX kbrec: <https://w3id.org/kbrec/ontologies/core#> "
         "SELECT (COUNT(?a) AS ?n) WHERE { ?a a kbrec:Anchor }")


@pytest.fixture(scope="module")
def domain():
    return load_domain("tabletop")


@pytest.fixture(scope="module")
def worlds(domain):
    """Two versions of 300 anchors: A (written whole), then B (every anchor seen later: written as a difference)."""
    a = anchors(domain, 300, np.random.default_rng(0), tables=20)
    return a, [dataclasses.replace(x, last_seen=9.0) for x in a]


def _statements(store: WorldStore) -> set[tuple[str, str, str]]:
    return {(str(s), str(p), str(o)) for s, p, o in store.graph(CTX.graph.value)}


def _folder_state(folder: Path) -> dict[str, str]:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.iterdir())}


def _two_records(folder: Path, domain, worlds) -> tuple[Path, set, set]:
    """A store folder whose journal holds two records (A whole, then B as a difference); A's and B's statements."""
    a, b = worlds
    store = WorldStore(folder)
    store.write(a, domain, CTX)
    first = _statements(store)
    store.write(b, domain, CTX)
    second = _statements(store)
    store.close()
    assert first != second
    return folder / "journal-000000.log", first, second


def _flip(path: Path, offset: int) -> None:
    data = bytearray(path.read_bytes())
    data[offset] ^= 0x01
    path.write_bytes(bytes(data))


def test_a_flipped_byte_in_a_middle_record_is_an_error_and_no_file_changes(tmp_path, domain, worlds, capsys) -> None:
    journal, _, _ = _two_records(tmp_path / "kb", domain, worlds)
    _flip(journal, journal.stat().st_size // 4)  # inside the first record (the whole world A)
    before = _folder_state(tmp_path / "kb")
    for read_only in (True, False):
        with pytest.raises(StoreDamagedError, match=r"journal-000000\.log: journal record 1 \(at byte 0 of \d+\) is "
                                                    r"damaged: its checksum fails .*1 intact record\(s\) follow it"):
            WorldStore(tmp_path / "kb", read_only=read_only)
    assert main(["query", "--store", str(tmp_path / "kb"), COUNT]) == 2  # not "(0 rows)", exit 0
    err = capsys.readouterr().err
    assert "journal record 1" in err and "kbrec store recover" in err
    assert _folder_state(tmp_path / "kb") == before  # nothing truncated, nothing created


def test_a_flip_in_the_only_record_is_an_error_not_an_empty_world(tmp_path, domain, worlds) -> None:
    store = WorldStore(tmp_path / "kb")
    store.write(worlds[0], domain, CTX)
    store.close()
    journal = tmp_path / "kb" / "journal-000000.log"
    _flip(journal, journal.stat().st_size // 2)
    with pytest.raises(StoreDamagedError, match="journal record 1 .* is damaged: its checksum fails"):
        WorldStore(tmp_path / "kb", read_only=True)


def test_check_and_recover_give_the_world_as_of_the_last_intact_record(tmp_path, domain, worlds, capsys) -> None:
    journal, first, _ = _two_records(tmp_path / "kb", domain, worlds)
    second_record = journal.read_bytes().index(b"\nKBJ1 ") + 1
    _flip(journal, second_record + (journal.stat().st_size - second_record) // 2)  # inside the difference B
    before = _folder_state(tmp_path / "kb")

    report = check_store(tmp_path / "kb")
    assert not report.ok and len(report.journal.records) == 1
    assert "journal record 2" in report.problems[0] and report.graphs[CTX.graph.value][1] == 300
    assert main(["store", "check", str(tmp_path / "kb")]) == 1
    out = capsys.readouterr().out
    assert "1 problem(s)" in out and "300 anchors" in out

    recovered = recover_store(tmp_path / "kb", tmp_path / "recovered")
    assert (recovered.applied, recovered.left_out) == (1, 1)
    assert _statements(WorldStore(tmp_path / "recovered", read_only=True)) == first  # the world A, whole
    assert main(["store", "check", str(tmp_path / "recovered")]) == 0
    assert main(["store", "recover", str(tmp_path / "kb"), "--to", str(tmp_path / "recovered")]) == 2  # exists
    assert "exists; recover into a new folder" in capsys.readouterr().err
    assert _folder_state(tmp_path / "kb") == before
    again = WorldStore(tmp_path / "recovered")  # the recovered folder is a working store
    again.write(worlds[1], domain, CTX)
    again.close()
    assert WorldStore(tmp_path / "recovered", read_only=True).query(COUNT) == [{"n": 300}]


def test_a_torn_tail_is_ignored_by_a_reader_and_cut_off_by_a_writer(tmp_path, domain, worlds, capsys) -> None:
    journal, first, _ = _two_records(tmp_path / "kb", domain, worlds)
    data = journal.read_bytes()
    journal.write_bytes(data[:-40])  # a kill during the second record's write
    reader = WorldStore(tmp_path / "kb", read_only=True)
    assert _statements(reader) == first
    assert any("ignored a torn last transaction" in n for n in reader.notes)
    reader.close()
    assert journal.stat().st_size == len(data) - 40  # a reader leaves it
    assert main(["query", "--store", str(tmp_path / "kb"), COUNT]) == 0
    assert "note:" in capsys.readouterr().err and journal.stat().st_size == len(data) - 40
    assert check_store(tmp_path / "kb").ok
    writer = WorldStore(tmp_path / "kb")
    assert any("dropped a torn last transaction" in n for n in writer.notes)
    writer.close()
    assert journal.stat().st_size < len(data) - 40  # the writer cut it off


def test_a_length_digit_flipped_in_the_last_record_is_damage_not_a_torn_tail(tmp_path, domain, worlds) -> None:
    journal, _, _ = _two_records(tmp_path / "kb", domain, worlds)
    data = journal.read_bytes()
    start = data.index(b"\nKBJ1 ") + 1
    header_end = data.index(b"\n", start)
    length = data[start:header_end].split(b" ")[2]
    bigger = str(int(length) + 5).encode().rjust(len(length), b"0")[-len(length):]
    journal.write_bytes(data[:start] + data[start:header_end].replace(length, bigger, 1) + data[header_end:])
    with pytest.raises(StoreDamagedError, match="its length field is damaged"):
        WorldStore(tmp_path / "kb", read_only=True)


def test_a_damaged_snapshot_is_an_error_naming_it(tmp_path, domain, worlds) -> None:
    store = WorldStore(tmp_path / "kb")
    store.write(worlds[0], domain, CTX)
    store._journal.compact(store.store)  # the world goes into a checksummed snapshot
    store.close()
    (snapshot,) = (tmp_path / "kb").glob("snapshot-*.nq")
    _flip(snapshot, snapshot.stat().st_size // 2)
    with pytest.raises(StoreDamagedError, match=r"snapshot-000001-[0-9a-f]{8}\.nq: the store's snapshot is damaged"):
        WorldStore(tmp_path / "kb", read_only=True)
    with pytest.raises(Exception, match="restore it from a backup"):
        recover_store(tmp_path / "kb", tmp_path / "recovered")
    assert not (tmp_path / "recovered").exists()


def test_a_reader_creates_nothing_and_refuses_writes(tmp_path, domain, worlds) -> None:
    store = WorldStore(tmp_path / "kb")
    store.write(worlds[0], domain, CTX)
    store.close()
    (tmp_path / "kb" / ".lock").unlink()  # a folder copied without its lock file, or on a read-only mount
    before = _folder_state(tmp_path / "kb")
    reader = WorldStore(tmp_path / "kb", read_only=True)
    second = WorldStore(tmp_path / "kb", read_only=True)  # readers do not exclude each other
    assert reader.query(COUNT) == second.query(COUNT) == [{"n": 300}]
    with pytest.raises(Exception, match="opened read-only"):
        reader.write(worlds[1], domain, CTX)
    reader.close(), second.close()
    assert _folder_state(tmp_path / "kb") == before
    with pytest.raises(Exception, match="no store there"):
        WorldStore(tmp_path / "missing", read_only=True)
    assert not (tmp_path / "missing").exists()
