"""Scene-graph edges: pairs of objects of a scene whose box gap is within the domain's context range, each object
linked to at most its ``max_neighbours`` nearest (so that a dense scene costs linearly in its objects)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from kbrec.geometry import Primitives, box_gap, pair_radius_cutoff

__all__ = ["context_edges"]

_SMALL_SCENE = 64  # up to this many objects, all pairs are tested directly; larger scenes prefilter with a KD-tree
_CANDIDATES = 2  # a large scene's candidates per object: this many times max_neighbours nearest centroids
_LARGE_REACH = 4.0  # an object reaching this many times the scene's median farther is tested against every object


def _pairs_within(tree: cKDTree, centroid: NDArray[np.float64], radius: float, k: int | None) -> NDArray[np.int64]:
    """Pairs (i, j), i < j, of points within ``radius``: all of them, or each point's ``k`` nearest."""
    if k is None or k + 1 >= len(centroid):
        return tree.query_pairs(radius, output_type="ndarray").astype(np.int64)
    dist, nearest = tree.query(centroid, k=k + 1, distance_upper_bound=radius)
    found = np.isfinite(dist)
    rows = np.broadcast_to(np.arange(len(centroid))[:, None], nearest.shape)
    a, b = rows[found], nearest[found]
    return _unique_pairs(np.minimum(a, b), np.maximum(a, b), len(centroid))


def _unique_pairs(i: NDArray[np.int64], j: NDArray[np.int64], n: int) -> NDArray[np.int64]:
    """The distinct pairs (i, j), i < j, sorted (a sort of one integer key, not of rows)."""
    key = np.unique(i.astype(np.int64) * n + j)
    key = key[key // n != key % n]
    return np.stack([key // n, key % n], axis=1)


def _large_scene_pairs(p: Primitives, lo: int, hi: int, context_range: float, k: int | None) -> NDArray[np.int64]:
    """Candidate pairs of one large scene: the nearest centroids of ordinary objects, plus every pair with one of
    the few objects that reach much farther than the rest (a wall, a table), which nearest centroids would miss."""
    reach = pair_radius_cutoff(p)[lo:hi]
    centroid = p.centroid[lo:hi]
    large = reach > _LARGE_REACH * max(float(np.median(reach)), 1e-9)
    small = np.flatnonzero(~large)
    parts = []
    if len(small) >= 2:
        radius = context_range + 2.0 * float(reach[small].max())
        local = _pairs_within(cKDTree(centroid[small]), centroid[small], radius,
                              None if k is None else _CANDIDATES * k)
        parts.append(small[local])
    for i in np.flatnonzero(large):
        others = np.delete(np.arange(hi - lo), i)
        near = others[np.linalg.norm(centroid[others] - centroid[i], axis=1) <= context_range + reach[i] + reach[others]]
        parts.append(np.stack([np.minimum(i, near), np.maximum(i, near)], axis=1))
    if not parts:
        return np.zeros((0, 2), dtype=np.int64)
    pairs = np.concatenate(parts)
    return _unique_pairs(pairs[:, 0], pairs[:, 1], hi - lo) + lo


def _candidate_pairs(node_ptr: NDArray[np.int64], p: Primitives, context_range: float,
                     k: int | None) -> NDArray[np.int64]:
    sizes = np.diff(node_ptr)
    parts = []
    for n in np.unique(sizes[(sizes >= 2) & (sizes <= _SMALL_SCENE)]):
        starts = node_ptr[:-1][sizes == n]
        a, b = np.triu_indices(int(n), k=1)
        parts.append(np.stack([(starts[:, None] + a).ravel(), (starts[:, None] + b).ravel()], axis=1))
    for s in np.flatnonzero(sizes > _SMALL_SCENE):
        parts.append(_large_scene_pairs(p, int(node_ptr[s]), int(node_ptr[s + 1]), context_range, k))
    if not parts:
        return np.zeros((0, 2), dtype=np.int64)
    return np.concatenate(parts).astype(np.int64)


def _nearest_per_node(pairs: NDArray[np.int64], gap: NDArray[np.float64], distance: NDArray[np.float64],
                      k: int) -> NDArray[np.bool_]:
    """Which pairs are among the ``k`` nearest of at least one of their two ends: by box gap, then (for touching or
    overlapping boxes, whose gaps are all 0) by centroid distance, then by index."""
    ends = np.concatenate([pairs[:, 0], pairs[:, 1]])
    order = np.lexsort((np.tile(np.arange(len(pairs)), 2), np.tile(distance, 2), np.tile(gap, 2), ends))
    sorted_ends = ends[order]
    first = np.searchsorted(sorted_ends, sorted_ends, side="left")
    rank = np.arange(len(order)) - first
    keep = np.zeros(len(pairs), dtype=bool)
    keep[order[rank < k] % len(pairs)] = True
    return keep


def context_edges(node_ptr: NDArray[np.int64], p: Primitives, context_range: float, *,
                  max_neighbours: int | None = None) -> NDArray[np.int64]:
    """Pairs (i, j), i < j, of nodes of the same scene with ``box_gap <= context_range``; shape (n_edges, 2).

    Parameters
    ----------
    node_ptr : ndarray of int, shape (n_scenes + 1,)
    p : Primitives
    context_range : float
        Largest box gap of an edge, metres.
    max_neighbours : int, optional
        Keep a pair only when it is among the ``max_neighbours`` smallest gaps of one of its ends (the domain's
        ``context_neighbours``): at most ``n_nodes * max_neighbours`` edges, however dense the scene. None keeps
        every pair within range.
    """
    if max_neighbours is not None and max_neighbours < 1:
        raise ValueError(f"max_neighbours must be >= 1, got {max_neighbours!r}")
    pairs = _candidate_pairs(np.asarray(node_ptr, dtype=np.int64), p, context_range, max_neighbours)
    if len(pairs) == 0:
        return pairs
    gap = box_gap(p, pairs[:, 0], pairs[:, 1])
    keep = gap <= context_range
    pairs, gap = pairs[keep], gap[keep]
    if max_neighbours is not None and len(pairs):
        distance = np.linalg.norm(p.centroid[pairs[:, 0]] - p.centroid[pairs[:, 1]], axis=1)
        keep = _nearest_per_node(pairs, gap, distance, max_neighbours)
        pairs = pairs[keep]
    return pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]
