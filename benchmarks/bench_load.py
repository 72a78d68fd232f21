"""Benchmark: several robots writing into one shared SPARQL server while planners read, for a bounded time (issue 9).

A real ``oxigraph serve`` process on a free loopback port; W writer processes, each a robot rewriting its world
(N anchors, a new ``lastSeen`` each time) as fast as it can; R reader processes asking, over and over, how many
anchors each robot's graph holds and how many versions (distinct ``lastSeen``) they come from. Every answer must
show each graph whole: exactly N anchors of one version. At the end every robot's graph must hold its last write.

    .venv/bin/python benchmarks/bench_load.py [--writers 4] [--readers 4] [--anchors 1000] [--seconds 60]
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import multiprocessing
import socket
import statistics
import subprocess
import time
from collections.abc import Iterator
from datetime import timedelta

COUNTS = """PREFIX kbrec: <https://w3id.org/kbrec/ontologies/core#>
SELECT ?g (COUNT(?a) AS ?n) (COUNT(DISTINCT ?t) AS ?versions) (MAX(?t) AS ?last) WHERE {
  GRAPH ?g { ?a a kbrec:Anchor ; kbrec:lastSeen ?t }
} GROUP BY ?g"""


@contextlib.contextmanager
def oxigraph_server() -> Iterator[str]:
    """An ``oxigraph serve`` process (in memory, union default graph) on a free loopback port; yields its URL."""
    from kbrec.writeback import SparqlStore, StoreUnavailableError, oxigraph_executable

    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    proc = subprocess.Popen([oxigraph_executable(), "serve", "--bind", f"127.0.0.1:{port}", "--union-default-graph"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    url = f"http://127.0.0.1:{port}"
    try:
        for _ in range(200):
            try:
                SparqlStore(url, retries=0).query("ASK {}")
                break
            except StoreUnavailableError:
                time.sleep(0.05)
        yield url
    finally:
        proc.terminate()
        proc.wait(timeout=10)


def _world(robot: str, n: int) -> list:
    from kbrec import load_domain
    from kbrec.anchoring import Anchor

    names = load_domain("tabletop").class_names
    dist = {c: 1.0 / len(names) for c in names}
    return [Anchor(id=f"{robot}-{i:05d}", class_name=names[i % len(names)], probability=dist[names[i % len(names)]],
                   distribution=dist, centroid=(0.4 * (i % 50), 0.4 * (i // 50), 0.76), extents=(0.1, 0.05, 0.04))
            for i in range(n)]


def _writer(url: str, robot: str, n: int, seconds: float, out: multiprocessing.Queue) -> None:
    from kbrec import load_domain
    from kbrec.writeback import SparqlStore, WriteContext

    domain = load_domain("tabletop")
    store, ctx, base = SparqlStore(url), WriteContext(world="load", robot=robot), _world(robot, n)
    latencies, version = [], 0
    stop = time.perf_counter() + seconds
    while time.perf_counter() < stop:
        world = [dataclasses.replace(a, last_seen=float(version + 1)) for a in base]
        start = time.perf_counter()
        store.write(world, domain, ctx, shacl=False)
        latencies.append(time.perf_counter() - start)
        version += 1
    out.put(("writer", robot, version, latencies, []))


def _reader(url: str, robots: list[str], n: int, seconds: float, out: multiprocessing.Queue) -> None:
    from kbrec.writeback import SparqlStore

    store = SparqlStore(url)
    latencies, problems = [], []
    stop = time.perf_counter() + seconds
    while time.perf_counter() < stop:
        start = time.perf_counter()
        rows = store.query(COUNTS)
        latencies.append(time.perf_counter() - start)
        for r in rows:
            if r["n"] != n or r["versions"] != 1:
                problems.append(f"{r['g']}: {r['n']} anchors from {r['versions']} versions")
    out.put(("reader", "", len(latencies), latencies, problems[:10]))


def run_load(url: str, *, writers: int, readers: int, anchors: int, seconds: float) -> dict:
    """Run the writers and readers against ``url``; returns rates, latencies, problems and the final check."""
    from kbrec.writeback import SparqlStore, WriteContext

    ctx = multiprocessing.get_context("spawn")
    out = ctx.Queue()
    robots = [f"r{k}" for k in range(writers)]
    procs = [ctx.Process(target=_writer, args=(url, r, anchors, seconds, out)) for r in robots]
    procs += [ctx.Process(target=_reader, args=(url, robots, anchors, seconds, out)) for _ in range(readers)]
    for p in procs:
        p.start()
    results = [out.get(timeout=seconds + 300) for _ in procs]
    for p in procs:
        p.join(timeout=60)
    final = {r["g"].rsplit("/", 1)[1]: (r["n"], r["versions"], r["last"]) for r in SparqlStore(url).query(COUNTS)}
    written = {robot: count for kind, robot, count, _, _ in results if kind == "writer"}
    epoch = WriteContext().epoch  # lastSeen is written as epoch + seconds; version k has last_seen k
    expect = {robot: (anchors, 1, (epoch + timedelta(seconds=count)).isoformat().replace("+00:00", "Z"))
              for robot, count in written.items()}
    lost = [f"{robot}: {final.get(robot)} after {count} writes" for robot, count in written.items()
            if final.get(robot) != expect[robot]]
    w_lat = [x for kind, _, _, lat, _ in results if kind == "writer" for x in lat]
    r_lat = [x for kind, _, _, lat, _ in results if kind == "reader" for x in lat]
    return {"writers": writers, "readers": readers, "anchors": anchors, "seconds": seconds,
            "writes": sum(written.values()), "reads": len(r_lat),
            "writes_per_s": sum(written.values()) / seconds, "reads_per_s": len(r_lat) / seconds,
            "write_p50_s": statistics.median(w_lat) if w_lat else None,
            "write_p95_s": sorted(w_lat)[int(0.95 * (len(w_lat) - 1))] if w_lat else None,
            "read_p50_s": statistics.median(r_lat) if r_lat else None,
            "read_p95_s": sorted(r_lat)[int(0.95 * (len(r_lat) - 1))] if r_lat else None,
            "problems": [p for *_, problems in results for p in problems], "lost": lost}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--writers", type=int, default=4)
    parser.add_argument("--readers", type=int, default=4)
    parser.add_argument("--anchors", type=int, default=1000)
    parser.add_argument("--seconds", type=float, default=60.0)
    args = parser.parse_args()
    with oxigraph_server() as url:
        r = run_load(url, writers=args.writers, readers=args.readers, anchors=args.anchors, seconds=args.seconds)
    print(f"{r['writers']} robots writing {r['anchors']} anchors each and {r['readers']} readers for {r['seconds']:.0f} s "
          f"against one oxigraph server:\n"
          f"  {r['writes']} writes ({r['writes_per_s']:.1f}/s; {r['writes_per_s'] * r['anchors']:.0f} anchors/s), "
          f"p50 {r['write_p50_s']:.2f} s, p95 {r['write_p95_s']:.2f} s\n"
          f"  {r['reads']} reads ({r['reads_per_s']:.1f}/s), p50 {1000 * r['read_p50_s']:.0f} ms, "
          f"p95 {1000 * r['read_p95_s']:.0f} ms\n"
          f"  answers showing a graph half-written or mixed: {len(r['problems'])}; robots whose last write is not "
          f"what the server holds: {len(r['lost'])}")
    for line in r["problems"][:5] + r["lost"]:
        print("   ", line)


if __name__ == "__main__":
    main()
