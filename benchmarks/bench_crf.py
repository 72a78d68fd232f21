"""Benchmark: CRF training and inference (issue 4), with pgmpy as the peer for exact inference.

Targets: training 1500 office scenes (#2) <= 1.5 s; ICM <= 0.1 ms per 10-object scene, >= 100,000 scenes/s batched,
1000 nodes <= 5 ms, 10,000 nodes <= 50 ms; loopy BP marginals <= 1 ms per scene, >= 20,000 scenes/s batched,
1000 nodes <= 50 ms. Also the accuracy of ICM, BP and exact MAP on held-out synthetic scenes of each domain.

    .venv/bin/python benchmarks/bench_crf.py [--large]
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import time
import warnings

import numpy as np
from _common import median_seconds, run_child

from kbrec import load_domain
from kbrec._errors import InferenceError
from kbrec.features import FeatureExtractor, GraphFeatures
from kbrec.recognizers import CRFRecognizer, exact_map, exact_marginals
from kbrec.synth import SceneGenerator

warnings.simplefilter("ignore")

LARGE = """
import time, warnings
warnings.simplefilter("ignore")
from kbrec import load_domain
from kbrec.features import FeatureExtractor
from kbrec.recognizers import CRFRecognizer
from kbrec.synth import SceneGenerator
domain = load_domain("office")
start = time.perf_counter()
graphs = FeatureExtractor(domain).transform(SceneGenerator(domain, random_state=0).sample(100_000))
CRFRecognizer(random_state=0).fit(graphs)
print(time.perf_counter() - start)
"""


def graphs_for(domain_name: str, n: int, seed: int, feature_set: str | None = None) -> GraphFeatures:
    domain = load_domain(domain_name)
    return FeatureExtractor(domain, feature_set).transform(SceneGenerator(domain, random_state=seed).sample(n))


def one_scene(graphs: GraphFeatures, size: int) -> GraphFeatures:
    sizes = np.diff(graphs.node_ptr)
    s = int(np.flatnonzero(sizes == size)[0]) if np.any(sizes == size) else int(np.argmax(sizes))
    return graphs.select_scenes(np.arange(graphs.n_scenes) == s)


def big_graph(template: GraphFeatures, n: int, rng: np.random.Generator, degree: float = 5.0) -> GraphFeatures:
    """One graph of ``n`` nodes with features resampled from real ones and random local edges (mean degree ~5)."""
    pos = rng.uniform(0, np.sqrt(n), (n, 2))
    from scipy.spatial import cKDTree

    edges = cKDTree(pos).query_pairs(np.sqrt(degree / np.pi), output_type="ndarray").astype(np.int64)
    nodes = rng.integers(0, len(template.node_features), n)
    edge_rows = rng.integers(0, len(template.edge_features), len(edges))
    return dataclasses.replace(
        template, node_features=template.node_features[nodes], edges=edges, edge_features=template.edge_features[edge_rows],
        reverse_edge_features=None if template.reverse_edge_features is None else template.reverse_edge_features[edge_rows],
        node_ptr=np.array([0, n]), labels=template.labels[nodes], confidence=None,
        class_features=None if template.class_features is None else template.class_features[nodes])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--large", action="store_true", help="also train on 100,000 scenes (about a minute)")
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    if args.large:
        seconds, peak = run_child(LARGE)
        print(f"training on 100,000 office scenes (generation + features + fit): {seconds:.1f} s, peak {peak:.0f} MB "
              "(target <= 3 min, <= 4 GB)")

    train = graphs_for("office", 1500, 0)
    fit_time = median_seconds(lambda: CRFRecognizer(random_state=0).fit(train), 3, warmup=0)
    crf = CRFRecognizer(random_state=0).fit(train)
    print(f"training, 1500 office scenes, feature set #2, 7 classes: {fit_time:.2f} s median of 3 ({crf.n_iter_} L-BFGS "
          "iterations; target <= 1.5 s; published 39.6 s)")

    test = graphs_for("office", 10_000, 1)
    single = one_scene(test, 10)
    print(f"inference through the Python API, potentials included (one scene: {len(single.labels)} objects, "
          f"{len(single.edges)} edges; batch: {test.node_ptr.size - 1} scenes)")
    for label, fn, target in [
        ("ICM, one scene", lambda: crf.predict(single, inference="icm"), "<= 0.1 ms"),
        ("BP marginals, one scene", lambda: crf.predict_proba(single), "<= 1 ms"),
    ]:
        print(f"  {label:<28} {median_seconds(fn, 2000, warmup=200) * 1000:8.3f} ms   (target {target})")
    n_scenes = test.node_ptr.size - 1
    for label, fn, target in [
        ("ICM, batched", lambda: crf.predict(test, inference="icm"), ">= 100,000 scenes/s"),
        ("BP marginals, batched", lambda: crf.predict_proba(test), ">= 20,000 scenes/s"),
        ("BP max-product, batched", lambda: crf.predict(test, inference="bp"), ""),
    ]:
        seconds = median_seconds(fn, 7)
        print(f"  {label:<28} {n_scenes / seconds:10,.0f} scenes/s   (target {target})")
    for n, targets in ((1000, ("<= 5 ms", "<= 50 ms")), (10_000, ("<= 50 ms", ""))):
        g = big_graph(test, n, rng)
        icm_t = median_seconds(lambda: crf.predict(g, inference="icm"), 5)
        bp_t = median_seconds(lambda: crf.predict_proba(g), 3)
        print(f"  {n:>6}-node graph ({len(g.edges)} edges): ICM {icm_t * 1000:7.1f} ms (target {targets[0]}), "
              f"BP marginals {bp_t * 1000:7.1f} ms {('(target ' + targets[1] + ')') if targets[1] else ''}")

    print("accuracy on 500 held-out synthetic scenes per domain (CRF trained on 1500, default feature set)")
    for name in ("office", "home", "tabletop"):
        tr, te = graphs_for(name, 1500, 0), graphs_for(name, 500, 2)
        model = CRFRecognizer(random_state=0).fit(tr)
        preds = {m: model.predict(te, inference=m) for m in ("icm", "bp")}
        # Exact MAP where variable elimination is feasible (scenes whose graphs are not too densely connected).
        unary, pairwise = model.potentials(te)
        exact = np.full(len(te.labels), -1)
        feasible = np.zeros(len(te.labels), bool)
        scene_of_edge = np.searchsorted(te.node_ptr, te.edges[:, 0], side="right") - 1
        for s in range(len(te.node_ptr) - 1):
            lo, hi = int(te.node_ptr[s]), int(te.node_ptr[s + 1])
            sel = scene_of_edge == s
            try:
                exact[lo:hi] = exact_map(unary[lo:hi], pairwise[sel], te.edges[sel] - lo)
                feasible[lo:hi] = True
            except InferenceError:
                pass
        acc = {m: 100 * np.mean(p[feasible] == te.labels[feasible]) for m, p in preds.items()}
        acc["exact"] = 100 * np.mean(exact[feasible] == te.labels[feasible])
        agree = {m: 100 * np.mean(preds[m][feasible] == exact[feasible]) for m in preds}
        n_feasible = len(np.unique(np.repeat(np.arange(len(te.node_ptr) - 1), np.diff(te.node_ptr))[feasible]))
        print(f"  {name:<9} all 500 scenes: ICM {100 * np.mean(preds['icm'] == te.labels):5.1f} %, BP {100 * np.mean(preds['bp'] == te.labels):5.1f} %;"
              f"  on the {n_feasible} scenes exact MAP can handle: ICM {acc['icm']:5.1f} %, BP {acc['bp']:5.1f} %, exact {acc['exact']:5.1f} %"
              f" (ICM = exact on {agree['icm']:.1f} % of objects, BP on {agree['bp']:.1f} %)")

    print("exact inference against pgmpy (10 nodes, 7 classes, 10 edges, random potentials)")
    from pgmpy.factors.discrete import DiscreteFactor
    from pgmpy.inference import VariableElimination
    from pgmpy.models import DiscreteMarkovNetwork

    n, k = 10, 7
    pairs = list(itertools.combinations(range(n), 2))
    edges = np.array([pairs[i] for i in sorted(rng.choice(len(pairs), 10, replace=False))], dtype=np.int64)
    u, p = rng.normal(size=(n, k)), rng.normal(size=(len(edges), k, k))
    net = DiscreteMarkovNetwork()
    net.add_nodes_from([f"x{i}" for i in range(n)])
    net.add_edges_from([(f"x{a}", f"x{b}") for a, b in edges])
    net.add_factors(*[DiscreteFactor([f"x{i}"], [k], np.exp(u[i])) for i in range(n)],
                    *[DiscreteFactor([f"x{a}", f"x{b}"], [k, k], np.exp(p[t])) for t, (a, b) in enumerate(edges)])
    ve = VariableElimination(net)
    variables = [f"x{i}" for i in range(n)]
    start = time.perf_counter()
    theirs = ve.map_query(variables=variables, show_progress=False)
    pg_map = time.perf_counter() - start
    start = time.perf_counter()
    pg_marg = [ve.query(variables=[v], show_progress=False).values for v in variables]
    pg_marg_t = time.perf_counter() - start
    ours_map_t = median_seconds(lambda: exact_map(u, p, edges), 20)
    ours_marg_t = median_seconds(lambda: exact_marginals(u, p, edges), 10)
    same = [int(theirs[v]) for v in variables] == exact_map(u, p, edges).tolist()
    close = max(float(np.abs(m / m.sum() - o).max()) for m, o in zip(pg_marg, exact_marginals(u, p, edges)))
    print(f"  MAP: kbrec {ours_map_t * 1000:.2f} ms, pgmpy {pg_map * 1000:.1f} ms ({pg_map / ours_map_t:.0f}x); same MAP: {same}")
    print(f"  marginals: kbrec {ours_marg_t * 1000:.2f} ms, pgmpy {pg_marg_t * 1000:.1f} ms ({pg_marg_t / ours_marg_t:.0f}x); "
          f"largest difference {close:.1e}")


if __name__ == "__main__":
    main()
