"""Benchmark: load a domain model from a shipped ontology (parse with imports + every SPARQL query).

Target (issue 2): <= 0.5 s median per domain. Peer in the same run: the same parse and queries with rdflib's own
in-memory store and SPARQL engine instead of Oxigraph.

    .venv/bin/python benchmarks/bench_domain_load.py [--repeats 15]
"""

from __future__ import annotations

import argparse

from _common import median_seconds
from rdflib import Graph

from kbrec._resources import SHIPPED_DOMAINS, ontologies_dir
from kbrec.domain import load_domain
from kbrec.kb import query_text

QUERIES = ("qualitative_values", "properties", "domains", "typical_values", "relations", "features", "feature_sets",
           "computations", "ontologies", "relation_properties")


def rdflib_peer(domain: str) -> None:
    """The same work on rdflib's default store: parse both files, run the same queries."""
    g = Graph()
    g.parse(ontologies_dir() / f"{domain}.owl", format="xml")
    g.parse(ontologies_dir() / "core.owl", format="xml")
    for name in QUERIES:
        list(g.query(query_text(name)))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=15)
    args = parser.parse_args()
    print(f"domain model load, median of {args.repeats} runs (target <= 0.5 s)")
    print(f"{'domain':<10} {'kbrec (Oxigraph)':>18} {'rdflib store':>14} {'ratio':>7}")
    for domain in SHIPPED_DOMAINS:
        ours = median_seconds(lambda: load_domain(domain), args.repeats)
        peer = median_seconds(lambda: rdflib_peer(domain), max(3, args.repeats // 3))
        print(f"{domain:<10} {ours * 1000:15.1f} ms {peer * 1000:11.1f} ms {peer / ours:6.1f}x")


if __name__ == "__main__":
    main()
