"""Scene-graph edges: every pair of objects of a scene whose box gap is within the domain's context range."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from kbrec.geometry import Primitives, box_gap, pair_radius_cutoff

__all__ = ["context_edges"]

_SMALL_SCENE = 64  # up to this many objects, all pairs are tested directly; larger scenes prefilter with a KD-tree


def _candidate_pairs(node_ptr: NDArray[np.int64], p: Primitives, context_range: float) -> NDArray[np.int64]:
    sizes = np.diff(node_ptr)
    parts = []
    for n in np.unique(sizes[(sizes >= 2) & (sizes <= _SMALL_SCENE)]):
        starts = node_ptr[:-1][sizes == n]
        a, b = np.triu_indices(int(n), k=1)
        parts.append(np.stack([(starts[:, None] + a).ravel(), (starts[:, None] + b).ravel()], axis=1))
    reach = pair_radius_cutoff(p)
    for s in np.flatnonzero(sizes > _SMALL_SCENE):
        lo, hi = int(node_ptr[s]), int(node_ptr[s + 1])
        radius = context_range + 2.0 * float(reach[lo:hi].max())
        pairs = cKDTree(p.centroid[lo:hi]).query_pairs(radius, output_type="ndarray")
        parts.append(pairs.astype(np.int64) + lo)
    if not parts:
        return np.zeros((0, 2), dtype=np.int64)
    return np.concatenate(parts).astype(np.int64)


def context_edges(node_ptr: NDArray[np.int64], p: Primitives, context_range: float) -> NDArray[np.int64]:
    """Pairs (i, j), i < j, of nodes of the same scene with ``box_gap <= context_range``; shape (n_edges, 2)."""
    pairs = _candidate_pairs(np.asarray(node_ptr, dtype=np.int64), p, context_range)
    if len(pairs) == 0:
        return pairs
    keep = box_gap(p, pairs[:, 0], pairs[:, 1]) <= context_range
    pairs = pairs[keep]
    return pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]
