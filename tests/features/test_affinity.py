"""Neighbour affinities: edges per pair of classes, what chance would give, and the pooled log ratio."""

from __future__ import annotations

import numpy as np

from kbrec.features import data_affinity, expected_counts, neighbour_counts, pooled_affinity


def test_counts_are_unordered_and_skip_unlabelled_ends() -> None:
    labels = np.array([0, 0, 1, 2, -1])
    edges = np.array([[0, 1], [1, 2], [2, 1], [0, 3], [3, 4], [2, 3]])
    n = neighbour_counts(edges, labels, 3)
    assert np.array_equal(n, n.T)
    assert n[0, 0] == 1          # one edge of two class-0 objects, counted once
    assert n[0, 1] == 2          # (1, 2) and (2, 1): two edges, whichever end comes first
    assert n[0, 2] == 1 and n[1, 2] == 1
    assert np.triu(n).sum() == 5  # the edge with an unlabelled end is left out


def test_expected_counts_share_the_edges_by_the_classes_ends() -> None:
    rng = np.random.default_rng(0)
    labels = rng.integers(0, 4, 400)
    edges = rng.integers(0, 400, (3000, 2))
    edges = edges[edges[:, 0] != edges[:, 1]]
    n = neighbour_counts(edges, labels, 4)
    e = expected_counts(n)
    assert np.isclose(np.triu(e).sum(), np.triu(n).sum())  # the same number of edges, only shared out by chance
    # ends placed at random: observed and expected agree to sampling noise, so every affinity is near 0
    a = pooled_affinity(n, e, np.zeros((4, 4)), np.ones((4, 4)))
    assert np.array_equal(data_affinity(n), a)  # the same, as one call
    assert np.abs(a).max() < 0.15
    # by hand: 2 edges whose ends are of class 0 three times and of class 1 once: 2 E q0 q1 = 0.75 expected 0-1
    # edges, E q0^2 = 1.125 of 0-0 and E q1^2 = 0.125 of 1-1
    hand = expected_counts(neighbour_counts(np.array([[0, 1], [0, 2]]), np.array([0, 0, 1]), 2))
    assert np.allclose(hand, [[1.125, 0.75], [0.75, 0.125]])


def test_pooling_adds_counts() -> None:
    """Pooling the same counts twice (the first result carried forward as ratio and weight) equals pooling them
    counted twice once."""
    n, e = np.array([[12.0, 3.0], [3.0, 0.0]]), np.array([[5.0, 8.0], [8.0, 1.0]])
    once = pooled_affinity(n, e, np.zeros((2, 2)), np.ones((2, 2)))
    twice = pooled_affinity(n, e, once, e + 1.0)
    both = pooled_affinity(2 * n, 2 * e, np.zeros((2, 2)), np.ones((2, 2)))
    assert np.allclose(twice, both)
    assert once[0, 0] > 0 > once[0, 1]  # more often than chance, less often
    assert np.allclose(pooled_affinity(np.zeros((2, 2)), np.zeros((2, 2)), once, np.full((2, 2), 7.0)), once)  # no data: the prior
