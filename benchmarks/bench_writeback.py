"""Benchmark: write-back and queries (issue 8).

1. Writing 10,000 anchors into the embedded store (one atomic replacement of the robot's graph), median of 5;
   target <= 1 s.
2. A typical scene query (objects of a class on a given support, with their probabilities) over a store of about
   1,000,000 triples, Oxigraph against rdflib's default in-memory store on the same data (median of 20); target
   <= 50 ms and >= 50x faster.
3. HermiT and owlrl over the tabletop ontology plus 1,000 written-back anchors; target <= 10 s.

    .venv/bin/python benchmarks/bench_writeback.py
"""

from __future__ import annotations

import time

import numpy as np
from _common import median_seconds
from rdflib import Graph

from kbrec import load_domain
from kbrec._resources import shipped_ontology
from kbrec.anchoring import Anchor
from kbrec.kb import check_consistency, load_ontology
from kbrec.writeback import WorldStore, WriteContext
from kbrec.writeback._store import _to_rdflib

QUERY = """PREFIX kbrec: <https://w3id.org/kbrec/ontologies/core#>
PREFIX rdfs: <http://www.w3.org/2000/01/rdf-schema#>
SELECT ?a ?p WHERE {
  ?a kbrec:isOn ?support ; a ?type ; kbrec:recognitionProbability ?p .
  ?type rdfs:subClassOf* ?cls .
}"""


def anchors(domain, n: int, rng: np.random.Generator, tables: int) -> list[Anchor]:
    """Anchors on ``tables`` tables 3 m apart: a plate per ten anchors, the others near or on them."""
    names = domain.class_names
    out = []
    for i in range(n):
        t = i % tables
        p = rng.dirichlet(np.full(len(names), 0.15))
        k = int(p.argmax())
        on_plate = i % 10 == 1
        centre = (3.0 * t + rng.uniform(-0.6, 0.6), rng.uniform(-0.4, 0.4), 0.76)
        ext = (0.26, 0.26, 0.025) if i % 10 == 0 else (0.1, 0.05, 0.04)
        out.append(Anchor(f"anchor-{i:06d}", names[k], float(p[k]), dict(zip(names, map(float, p))), centre, ext,
                          ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)), None, "", 0.0, 10.0, 3, 0))
        if on_plate:
            prev = out[-2]
            out[-1] = Anchor(out[-1].id, out[-1].class_name, out[-1].probability, out[-1].distribution,
                             (prev.centroid[0], prev.centroid[1], 0.76 + 0.0125 + 0.02), ext, out[-1].axes, None, "",
                             0.0, 10.0, 3, 0)
    return out


def server_write(ten_k: list[Anchor], domain) -> float:
    """Median of 3 writes of the 10,000 anchors into an oxigraph server process started on a free loopback port."""
    import socket
    import subprocess

    from kbrec.writeback import SparqlStore, StoreUnavailableError, oxigraph_executable

    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    proc = subprocess.Popen([oxigraph_executable(), "serve", "--bind", f"127.0.0.1:{port}", "--union-default-graph"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        store = SparqlStore(f"http://127.0.0.1:{port}", retries=0)
        for _ in range(200):
            try:
                store.query("ASK {}")
                break
            except StoreUnavailableError:
                time.sleep(0.05)
        return median_seconds(lambda: store.write(ten_k, domain, WriteContext(robot="r1")), 3, warmup=0)
    finally:
        proc.terminate()
        proc.wait(timeout=10)


def main() -> None:
    domain = load_domain("tabletop")
    rng = np.random.default_rng(0)
    ten_k = anchors(domain, 10_000, rng, tables=667)  # 15 objects per table, as in the synthetic scenes
    store = WorldStore()
    seconds = median_seconds(lambda: store.write(ten_k, domain, WriteContext(robot="r1")), 5)
    from kbrec.writeback import anchor_ntriples

    build = median_seconds(lambda: anchor_ntriples(ten_k, domain, WriteContext(robot="r1")), 3)
    print(f"1. write 10,000 anchors ({len(store):,} quads) into the embedded store, median of 5: {seconds:.2f} s "
          f"(target <= 1 s); of which building the statements (relations included) {build:.2f} s")

    print(f"   into a local oxigraph server (one update request over loopback): {server_write(ten_k, domain):.2f} s "
          "(target <= 5 s)")

    big = WorldStore()
    n, robot = 0, 0
    while len(big) < 1_000_000:
        big.write(anchors(domain, 5000, rng, tables=250), domain, WriteContext(robot=f"r{robot}"))
        robot += 1
    big.add_ontology(domain)
    print(f"2. objects of a class (subclasses included) on a given support, with probabilities, over {len(big):,} "
          f"triples ({robot} robots' graphs and the tabletop ontology):")
    plate = "https://w3id.org/kbrec/ontologies/tabletop#Tableware"
    support = big.query("PREFIX kbrec: <https://w3id.org/kbrec/ontologies/core#> SELECT ?s WHERE { ?x kbrec:isOn ?s } LIMIT 1")[0]["s"]
    rows = big.query(QUERY.replace("?support", f"<{support}>"), cls=plate)
    ox = median_seconds(lambda: big.query(QUERY.replace("?support", f"<{support}>"), cls=plate), 20)
    start = time.perf_counter()
    g = _to_rdflib(list(big.store.quads_for_pattern(None, None, None)))
    load_s = time.perf_counter() - start
    rq = QUERY.replace("?support", f"<{support}>").replace("?cls", f"<{plate}>")
    rd_rows = list(g.query(rq))
    rd = median_seconds(lambda: list(g.query(rq)), 3)
    print(f"   on one given support: Oxigraph {1000 * ox:.2f} ms ({len(rows)} rows) vs rdflib's memory store "
          f"{1000 * rd:.1f} ms ({len(rd_rows)} rows; loading it took {load_s:.0f} s): {rd / ox:.1f}x "
          "(target <= 50 ms, >= 50x)")
    by_class = QUERY.replace("?a kbrec:isOn ?support ;", "?support a ?supportClass . ?a kbrec:isOn ?support ;")
    on_plates = dict(cls=plate, supportClass="https://w3id.org/kbrec/ontologies/tabletop#Plate")
    n_rows = len(big.query(by_class, **on_plates))
    ox = median_seconds(lambda: big.query(by_class, **on_plates), 10)
    print(f"   on every support of a class (tableware on plates): Oxigraph {1000 * ox:.1f} ms ({n_rows} rows); rdflib is "
          "not run on it (it had not finished after 14 minutes when tried)")

    kb = load_ontology(shipped_ontology("tabletop"))
    small = WorldStore()
    small.write(anchors(domain, 1000, rng, tables=50), domain)
    extra = _to_rdflib(small.graph_quads(WriteContext().graph.value))
    for reasoner in ("hermit", "owlrl"):
        result = check_consistency(kb, reasoner=reasoner, extra=extra)
        print(f"3. {result.reasoner} over tabletop + 1,000 anchors ({len(extra)} triples): "
              f"{'consistent' if result.consistent else 'INCONSISTENT'} in {result.seconds:.1f} s (target <= 10 s)")


if __name__ == "__main__":
    main()
