"""Benchmark: write-back and queries (issue 8).

1. Writing 10,000 anchors into the embedded store, each write one transaction, median of 5; target <= 1 s:
   into an empty graph (a robot's first write), replacing every anchor, and the next write after 10 % of the
   anchors moved or were seen again (written as the difference). Then into a local oxigraph server.
2. A typical scene query (objects of a class on a given support, with their probabilities) over a store of about
   1,000,000 triples, Oxigraph against rdflib's default in-memory store on the same data and the same bound class
   (median of 20 and of 3); target <= 50 ms and >= 50x faster.
3. HermiT over the tabletop ontology plus 1,000 written-back anchors, target <= 10 s; owlrl on the same.

    .venv/bin/python benchmarks/bench_writeback.py [writes] [queries] [reasoning]
"""

from __future__ import annotations

import argparse
from dataclasses import replace
import dataclasses
import statistics
import tempfile
import time

import numpy as np
from _common import median_seconds, run_times
from rdflib import URIRef
from rdflib.plugins.sparql import prepareQuery

from kbrec import load_domain
from kbrec._resources import shipped_ontology
from kbrec.anchoring import Anchor
from kbrec.kb import check_consistency, load_ontology
from kbrec.geometry import Supports
from kbrec.writeback import WorldStore, WriteContext, anchor_ntriples, support_iri, write_inferences
from kbrec.writeback._store import _to_rdflib

QUERY = """PREFIX kbrec: <https://w3id.org/kbrec/ontologies/core#>
PREFIX rdfs: <http://www.w3.org/2000/01/rdf-schema#>
SELECT ?a ?type ?p ?cls WHERE {
  ?a kbrec:isOn ?support ; a ?type ; kbrec:recognitionProbability ?p .
  ?type rdfs:subClassOf* ?cls .
}"""


DIRICHLET = 0.06
"""Concentration of the anchors' class distributions: 2.7 classes with p >= 0.01 per anchor, as the CRF's
marginals over a synthetic table (measured: 2.7); 0.15 gives diffuse ones (4.4 classes)."""


def anchors(domain, n: int, rng: np.random.Generator, tables: int, alpha: float = DIRICHLET) -> list[Anchor]:
    """Anchors on ``tables`` tables 3 m apart (standing on them at 0.75 m): a plate per ten anchors, one object on
    each plate, the others near them."""
    names = domain.class_names
    out = []
    for i in range(n):
        t = i % tables
        p = rng.dirichlet(np.full(len(names), alpha))
        k = int(p.argmax())
        on_plate = i % 10 == 1
        centre = (3.0 * t + rng.uniform(-0.6, 0.6), rng.uniform(-0.4, 0.4), 0.76)
        ext = (0.26, 0.26, 0.025) if i % 10 == 0 else (0.1, 0.05, 0.04)
        out.append(Anchor(id=f"anchor-{i:06d}", class_name=names[k], probability=float(p[k]),
                          distribution=dict(zip(names, map(float, p))), centroid=centre, extents=ext, last_seen=10.0,
                          observations=3))
        if on_plate:
            prev = out[-2]
            out[-1] = replace(out[-1], centroid=(prev.centroid[0], prev.centroid[1], 0.76 + 0.0125 + 0.02))
    return out


def server_write(ten_k: list[Anchor], domain) -> float:
    """Median of 3 writes of the 10,000 anchors into an oxigraph server process started on a free loopback port."""
    from bench_load import oxigraph_server

    from kbrec.writeback import SparqlStore

    with oxigraph_server() as url:
        store = SparqlStore(url, retries=0)
        return median_seconds(lambda: store.write(ten_k, domain, WriteContext(robot="r1")), 3, warmup=0)


def rdflib_with_time_limit(graph, query: str, bindings: dict, limit: float) -> float | None:
    """rdflib's seconds for ``query`` in a forked child (which shares the loaded graph), or None past ``limit``."""
    import multiprocessing

    def run(conn) -> None:
        start = time.perf_counter()
        list(graph.query(query, initBindings=bindings))
        conn.send(time.perf_counter() - start)

    parent, child = multiprocessing.get_context("fork").Pipe()
    proc = multiprocessing.get_context("fork").Process(target=run, args=(child,))
    proc.start()
    proc.join(limit)
    if proc.is_alive():
        proc.kill()
        proc.join()
        return None
    return parent.recv()


def writes(domain, rng: np.random.Generator) -> list[Anchor]:
    """Part 1: 10,000 anchors into the embedded store, in memory and in a folder, then into an oxigraph server."""
    ten_k = anchors(domain, 10_000, rng, tables=667)  # 15 objects per table, as in the synthetic scenes
    ctx = WriteContext(robot="r1")
    renamed = [dataclasses.replace(a, id=f"{a.id}-b") for a in ten_k]
    step = [dataclasses.replace(a, centroid=(a.centroid[0] + 0.005, *a.centroid[1:]), last_seen=11.0, observations=4)
            if i % 10 == 0 else a for i, a in enumerate(ten_k)]
    build = median_seconds(lambda: anchor_ntriples(ten_k, domain, ctx), 3)
    print(f"1. write 10,000 anchors into the embedded store, median (mean) of 5 (target <= 1 s); building the "
          f"statements (relations included) takes {build:.2f} s of each write:")
    with tempfile.TemporaryDirectory() as tmp:
        folders = iter(range(100))
        for where, make in (("in memory", WorldStore), ("in a folder (journal + fsync)",
                                                        lambda: WorldStore(f"{tmp}/{next(folders)}"))):
            first = timings(lambda: make().write(ten_k, domain, ctx), 5)
            store = make()
            store.write(ten_k, domain, ctx)
            worlds = iter([renamed, ten_k] * 5)
            full = timings(lambda: store.write(next(worlds), domain, ctx), 5, warmup=0)
            store.write(ten_k, domain, ctx)
            worlds, reports = iter([step, ten_k] * 5), []
            incremental = timings(lambda: reports.append(store.write(next(worlds), domain, ctx)), 5, warmup=0)
            print(f"   {where}: into an empty graph {first}; replacing every anchor {full}; after 10 % of them moved "
                  f"{incremental} ({reports[0].changed:,} of {reports[0].quads:,} statements changed)")
            store.close()
    diffuse = anchors(domain, 10_000, np.random.default_rng(0), tables=667, alpha=0.15)
    first_diffuse = median_seconds(lambda: WorldStore().write(diffuse, domain, ctx), 5)
    print(f"   with diffuse class distributions (4.4 classes per anchor instead of 2.7), in memory, into an empty "
          f"graph: {first_diffuse:.2f} s")
    print(f"   into a local oxigraph server (one update request over loopback): {server_write(ten_k, domain):.2f} s "
          "(target <= 5 s)")
    return ten_k


def timings(fn, repeats: int, warmup: int = 1) -> str:
    """``median (mean) s`` of ``repeats`` calls: the mean shows what an occasional slower write costs."""
    times = run_times(fn, repeats, warmup)
    return f"{statistics.median(times):.2f} ({statistics.mean(times):.2f}) s"


def queries(domain, rng: np.random.Generator) -> None:
    """Part 2: the scene query over a million triples, Oxigraph against rdflib's memory store."""
    big, k = WorldStore(), 0
    while len(big) < 1_000_000:  # one world per table, as a waiter robot keeps them: 15 objects on a table
        table = anchors(domain, 15, rng, tables=1)
        support = Supports(np.array([[0.0, 0.0, 0.75]]), np.array([[[-0.8, -0.5], [0.8, -0.5], [0.8, 0.5], [-0.8, 0.5]]]))
        big.write(table, domain, WriteContext(world="cafe", robot=f"table{k}"), support=support, shacl=False)
        k += 1
    big.add_ontology(domain)
    print(f"2. objects of a class (subclasses included) on a given support, with probabilities, over {len(big):,} "
          f"triples ({k} tables' graphs and the tabletop ontology):")
    tableware = "https://w3id.org/kbrec/ontologies/tabletop#Tableware"
    for middle in range(k // 2, k):  # a table in the middle of the store with at least three pieces of tableware
        on_support = dict(cls=tableware, support=support_iri(WriteContext(world="cafe", robot=f"table{middle}")).value)
        rows = big.query(QUERY, **on_support)
        if len(rows) >= 3:
            break
    ox = median_seconds(lambda: big.query(QUERY, **on_support), 50)
    start = time.perf_counter()
    g = _to_rdflib(list(big.store.quads_for_pattern(None, None, None)))
    load_s = time.perf_counter() - start
    bound = {name: URIRef(v) for name, v in on_support.items()}
    rd_rows = list(g.query(QUERY, initBindings=bound))
    rd = median_seconds(lambda: list(g.query(QUERY, initBindings=bound)), 5)
    prepared = prepareQuery(QUERY)
    rd_prepared = median_seconds(lambda: list(g.query(prepared, initBindings=bound)), 5)
    print(f"   on one given table: Oxigraph {1000 * ox:.2f} ms ({len(rows)} rows, median of 50) vs rdflib's memory "
          f"store {1000 * rd:.1f} ms ({len(rd_rows)} rows, median of 5; loading it took {load_s:.0f} s): "
          f"{rd / ox:.0f}x (target <= 50 ms, >= 50x); rdflib with the query prepared once (parsed and "
          f"translated): {1000 * rd_prepared:.1f} ms, {rd_prepared / ox:.0f}x")
    by_class = QUERY.replace("?a kbrec:isOn ?support ;", "?support a ?supportClass . ?a kbrec:isOn ?support ;")
    on_tables = dict(cls=tableware, supportClass="https://w3id.org/kbrec/ontologies/tabletop#Table")
    n_rows = len(big.query(by_class, **on_tables))
    ox = median_seconds(lambda: big.query(by_class, **on_tables), 10)
    rd = rdflib_with_time_limit(g, by_class, {name: URIRef(v) for name, v in on_tables.items()}, limit=120.0)
    rd_text = f"{rd:.1f} s, {rd / ox:.0f}x" if rd is not None else f"not finished after 120 s: > {120 / ox:,.0f}x"
    print(f"   on every table: Oxigraph {1000 * ox:.1f} ms ({n_rows} rows); rdflib {rd_text}")


def reasoning(domain, rng: np.random.Generator) -> None:
    """Part 3: HermiT and owlrl over the tabletop ontology and 1,000 written-back anchors."""
    kb = load_ontology(shipped_ontology("tabletop"))
    small = WorldStore()
    small.write(anchors(domain, 1000, rng, tables=50), domain)
    extra = _to_rdflib(small.graph_quads(WriteContext().graph.value))
    for reasoner in ("hermit", "owlrl"):
        result = check_consistency(kb, reasoner=reasoner, extra=extra)
        print(f"3. {result.reasoner} over tabletop + 1,000 anchors ({len(extra)} triples): "
              f"{'consistent' if result.consistent else 'INCONSISTENT'} in {result.seconds:.1f} s"
              + (" (target <= 10 s)" if reasoner == "hermit" else " (the pure-Python fallback, measured alongside)"))
        start = time.perf_counter()
        report = write_inferences(small, domain, reasoner=reasoner)
        print(f"   and with the entailed types and relations collected and written into the store "
              f"(write_inferences): {time.perf_counter() - start:.1f} s ({report.types:,} types, "
              f"{report.relations:,} relations)")


PARTS = {"writes": writes, "queries": queries, "reasoning": reasoning}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("parts", nargs="*", metavar="PART",
                        help=f"which parts to run: {', '.join(PARTS)} (default: all, about 9 minutes)")
    args = parser.parse_args()
    unknown = sorted(set(args.parts) - set(PARTS))
    if unknown:
        parser.error(f"unknown part(s) {', '.join(unknown)}; choose from {', '.join(PARTS)}")
    domain = load_domain("tabletop")
    for name in args.parts or PARTS:
        PARTS[name](domain, np.random.default_rng({"writes": 0, "queries": 1, "reasoning": 2}[name]))


if __name__ == "__main__":
    main()
