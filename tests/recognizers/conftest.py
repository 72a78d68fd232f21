"""Random scene graphs with known features, for recogniser tests that need no ontology."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from kbrec.features import GraphFeatures


def random_graphs(rng: np.random.Generator, n_scenes: int, n_nodes: int, n_edges: int, k: int, fu: int = 3, fp: int = 2,
                  labels: np.ndarray | None = None, confidence: np.ndarray | None = None,
                  reverse: bool = False) -> GraphFeatures:
    """Random graphs; ``reverse``: each edge's features read from its other end differ (else they are symmetric)."""
    pairs = list(itertools.combinations(range(n_nodes), 2))
    edges = []
    for s in range(n_scenes):
        chosen = rng.choice(len(pairs), size=min(n_edges, len(pairs)), replace=False)
        edges += [(s * n_nodes + pairs[c][0], s * n_nodes + pairs[c][1]) for c in sorted(chosen)]
    n = n_scenes * n_nodes
    return GraphFeatures(rng.normal(size=(n, fu)), np.array(edges, dtype=np.int64).reshape(-1, 2),
                         rng.normal(size=(len(edges), fp)), np.arange(0, n + 1, n_nodes, dtype=np.int64),
                         np.zeros(n, dtype=np.int64) if labels is None else labels, confidence,
                         tuple(f"u{i}" for i in range(fu)), tuple(f"p{i}" for i in range(fp)), tuple(f"C{i}" for i in range(k)),
                         reverse_edge_features=rng.normal(size=(len(edges), fp)) if reverse else None)


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(1234)
