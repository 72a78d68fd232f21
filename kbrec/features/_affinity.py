"""Which classes are neighbours in labelled scene graphs, and how much more often than chance: the pointwise mutual
information of two classes over the graphs' context edges, which ``kbrec refine`` writes into an ontology
(``kbrec:neighbourAffinity``) and a CRF with ``cooccurrence='stated'`` takes as its co-occurrence bias.

Counts are of unordered edges: ``observed[l, m]`` (= ``observed[m, l]``) edges join a class-l and a class-m object
(``observed[l, l]`` two of class l). If the ends of the edges met at random, with each class's share of all edge
ends ``q_l``, ``E`` edges would join l and m ``2 E q_l q_m`` times (``E q_l^2`` for l = m): the expected count.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["neighbour_counts", "expected_counts", "pooled_affinity", "data_affinity", "UNSTATED_WEIGHT"]

UNSTATED_WEIGHT = 1.0
"""Expected edges a pair the ontology states no affinity for counts as (at ratio 1, chance): just enough that a pair
never seen in a few scenes gets a finite, modest log ratio rather than minus infinity."""


def neighbour_counts(edges: NDArray[np.int64], labels: NDArray[np.int64], n_classes: int) -> NDArray[np.float64]:
    """Unordered edges per pair of classes.

    Parameters
    ----------
    edges : ndarray of int, shape (n_edges, 2)
        Node pairs (scene-graph edges).
    labels : ndarray of int, shape (n_nodes,)
        Class index per node; -1 leaves a node's edges out.
    n_classes : int

    Returns
    -------
    ndarray of shape (n_classes, n_classes)
        Symmetric; ``[l, l]`` counts each same-class edge once.
    """
    edges = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    a, b = labels[edges[:, 0]], labels[edges[:, 1]]
    keep = (a >= 0) & (b >= 0)
    flat = np.bincount(a[keep] * n_classes + b[keep], minlength=n_classes * n_classes).astype(float)
    counts = flat.reshape(n_classes, n_classes)
    counts = counts + counts.T
    counts[np.diag_indices(n_classes)] /= 2.0
    return counts


def expected_counts(observed: NDArray[np.float64]) -> NDArray[np.float64]:
    """The edges per pair of classes if the same edge ends met at random (see the module docstring).

    Parameters
    ----------
    observed : ndarray of shape (n_classes, n_classes)
        ``neighbour_counts``.

    Returns
    -------
    ndarray of shape (n_classes, n_classes)
        Symmetric, summing (upper triangle) to the same number of edges; zeros without edges.
    """
    n_edges = np.triu(observed).sum()
    if n_edges == 0:
        return np.zeros_like(observed)
    ends = observed.sum(axis=1) + np.diag(observed)  # a same-class edge has two ends of its class
    share = ends / (2.0 * n_edges)
    expected = 2.0 * n_edges * np.outer(share, share)
    expected[np.diag_indices(len(share))] /= 2.0
    return expected


def pooled_affinity(observed: NDArray[np.float64], expected: NDArray[np.float64], prior: NDArray[np.float64],
                    prior_weight: NDArray[np.float64]) -> NDArray[np.float64]:
    """``log((observed + w r) / (expected + w))``: the data's log ratio of observed to expected edges, pooled with
    a prior log ratio ``log r`` (``prior``) that counts as ``w`` expected edges (``prior_weight``), elementwise.

    Counts add: the result carried forward as the next prior with weight ``expected + w`` and pooled with the same
    counts again equals pooling twice the counts once. ``prior_weight`` must be positive where ``observed`` is 0.

    Returns
    -------
    ndarray, the shape of the inputs
    """
    return np.log((observed + prior_weight * np.exp(prior)) / (expected + prior_weight))


def data_affinity(observed: NDArray[np.float64]) -> NDArray[np.float64]:
    """The affinities edge counts say with nothing stated before: ``pooled_affinity`` at chance, every pair
    counting :data:`UNSTATED_WEIGHT` expected edges (what ``kbrec refine`` writes for an ontology that states none,
    before its threshold and rounding)."""
    shape = observed.shape
    return pooled_affinity(observed, expected_counts(observed), np.zeros(shape), np.full(shape, UNSTATED_WEIGHT))
