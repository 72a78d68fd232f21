"""Crash safety of the on-disk store: a writer killed with SIGKILL in the middle of a large write-back leaves the
robot's graph wholly as it was before or wholly as after, never half; the store reopens and answers queries."""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from kbrec.writeback import WorldStore, WriteContext

pytestmark = pytest.mark.slow  # seconds each: skipped by the contributors' loop, pytest -m 'not slow'

# The child writes three versions of 2000 anchors in turn, for ever: A, then B (every anchor moved: the store
# sends the difference), then C (every anchor renamed: the store drops and refills the graph).
CHILD = textwrap.dedent("""
    import dataclasses, sys
    import numpy as np
    sys.path.insert(0, {bench!r})
    from bench_writeback import anchors
    from kbrec import load_domain
    from kbrec.writeback import WorldStore, WriteContext

    domain = load_domain("tabletop")
    a = anchors(domain, 2000, np.random.default_rng(0), tables=130)
    versions = {{"A": a,
                "B": [dataclasses.replace(x, centroid=(x.centroid[0] + 0.01, *x.centroid[1:]), last_seen=20.0) for x in a],
                "C": [dataclasses.replace(x, id=x.id + "-c") for x in a]}}
    if sys.argv[1] == "versions":  # print nothing; the parent imports the versions through this module
        pass
    else:
        store = WorldStore(sys.argv[1])
        ctx = WriteContext(robot="r1")
        print("ready", flush=True)
        while True:
            for name in ("A", "B", "C"):
                store.write(versions[name], domain, ctx)
                print(name, flush=True)
""")


def _versions() -> dict[str, set[tuple[str, str, str]]]:
    """Each version's statements, as a fresh store holds them."""
    import dataclasses

    import numpy as np

    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
    from bench_writeback import anchors

    from kbrec import load_domain

    domain = load_domain("tabletop")
    a = anchors(domain, 2000, np.random.default_rng(0), tables=130)
    versions = {"A": a,
                "B": [dataclasses.replace(x, centroid=(x.centroid[0] + 0.01, *x.centroid[1:]), last_seen=20.0) for x in a],
                "C": [dataclasses.replace(x, id=x.id + "-c") for x in a]}
    out = {"empty": set()}
    for name, version in versions.items():
        store = WorldStore()
        store.write(version, domain, WriteContext(robot="r1"))
        out[name] = _statements(store)
    return out


def _statements(store: WorldStore) -> set[tuple[str, str, str]]:
    return {(str(s), str(p), str(o)) for s, p, o in store.graph(WriteContext(robot="r1").graph.value)}


@pytest.mark.skipif(not hasattr(signal, "SIGKILL"), reason="needs SIGKILL")
def test_a_writer_killed_mid_write_leaves_the_old_world_or_the_new_one(tmp_path) -> None:
    bench = str(Path(__file__).resolve().parents[2] / "benchmarks")
    script = tmp_path / "writer.py"
    script.write_text(CHILD.format(bench=bench))
    versions = _versions()
    rng = random.Random(9)
    seen, torn = set(), 0
    for kill in range(5):
        child = subprocess.Popen([sys.executable, str(script), str(tmp_path / "kb")], stdout=subprocess.PIPE,
                                 stderr=subprocess.PIPE, text=True)
        assert child.stdout.readline().strip() == "ready", child.stderr.read()
        for _ in range(kill % 3):  # let it finish 0, 1 or 2 writes first, so the kills fall into different writes
            child.stdout.readline()
        time.sleep(rng.uniform(0.0, 0.3))  # a write takes a few hundred ms: the kill lands somewhere in the next
        os.kill(child.pid, signal.SIGKILL)
        child.wait(timeout=30)
        store = WorldStore(tmp_path / "kb")  # reopens (RocksDB recovers its write-ahead log)
        now = _statements(store)
        match = [name for name, statements in versions.items() if now == statements]
        assert match, f"kill {kill}: the graph is none of the versions ({len(now)} statements): a half-written world"
        seen.add(match[0])
        torn += any("torn" in note for note in store.notes)
        assert store.query("ASK { ?s ?p ?o }") == [{"ask": bool(now)}]
        del store
    assert len(seen) >= 2, f"the kills all found the same version {seen}; the test did not interrupt writes"
    print(f"versions found after the kills: {sorted(seen)}; torn transactions dropped: {torn}")


def test_a_journal_record_cut_short_is_dropped_and_the_world_before_it_kept(tmp_path) -> None:
    """The same crash, made deterministic: the last journal record loses its tail (as a kill during its write)."""
    import dataclasses

    from kbrec import load_domain
    from kbrec.anchoring import Anchor

    domain = load_domain("tabletop")
    names = domain.class_names
    a = [Anchor.from_distribution(id=f"anchor-{i}", distribution={n: (0.9 if n == "Plate" else 0.1 / (len(names) - 1)) for n in names},
                                  centroid=(0.3 * i, 0.0, 0.76), extents=(0.26, 0.26, 0.025), last_seen=1.0, observations=2)
         for i in range(5)]
    ctx = WriteContext(robot="r1")
    store = WorldStore(tmp_path / "kb")
    store.write(a, domain, ctx)
    before = _statements(store)
    assert before
    store.write([dataclasses.replace(x, last_seen=5.0) for x in a], domain, ctx)  # a difference: one journal record
    store.close()
    journal = next((tmp_path / "kb").glob("journal-*.log"))
    data = journal.read_bytes()
    journal.write_bytes(data[: len(data) - 40])
    again = WorldStore(tmp_path / "kb")
    assert _statements(again) == before
    assert any("torn" in note for note in again.notes)
    again.write(a[:2], domain, ctx)  # and it takes new writes after the repair
    again.close()
    assert 0 < len(_statements(WorldStore(tmp_path / "kb"))) < len(before)


def test_a_second_process_cannot_open_the_same_store(tmp_path) -> None:
    first = WorldStore(tmp_path / "kb")
    code = ("import sys\nfrom kbrec.writeback import WorldStore\nfrom kbrec._errors import KbrecError\n"
            f"try:\n    WorldStore({str(tmp_path / 'kb')!r})\nexcept KbrecError as e:\n    print(e); sys.exit(3)\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert done.returncode == 3 and "another process has this store open" in done.stdout
    first.close()
    assert subprocess.run([sys.executable, "-c", code], capture_output=True, timeout=60).returncode == 0


def test_a_journal_write_that_fails_is_reported_and_leaves_no_record(tmp_path) -> None:
    """A record that cannot be written (here: text that cannot be encoded, raised in the writer thread) is an
    error, leaves the journal as it was, and later writes still replay."""
    from kbrec._errors import KbrecError

    store = WorldStore(tmp_path / "kb")
    store._update("INSERT DATA { GRAPH <urn:g> { <urn:a> <urn:p> 1 } }")
    journal = next((tmp_path / "kb").glob("journal-*.log"))
    size = journal.stat().st_size
    with pytest.raises(KbrecError, match="could not write the store's journal"):
        store._journal.finish(store._journal.begin("update", "", "INSERT DATA { <urn:a> <urn:p> '\ud800' }"))
    assert journal.stat().st_size == size
    store._update("INSERT DATA { GRAPH <urn:g> { <urn:a> <urn:p> 2 } }")
    store.close()
    again = WorldStore(tmp_path / "kb")
    assert not again.notes and len(again) == 2
