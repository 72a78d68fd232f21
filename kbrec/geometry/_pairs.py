"""Quantities of pairs of primitives, vectorised over index arrays ``i`` and ``j``."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from kbrec.geometry._primitives import Array, Primitives, bottom, radius_along, top

__all__ = ["box_gap", "footprint_contains", "gap_axes", "gap_from_axes", "is_on", "is_under", "pair_radius_cutoff"]

Index = NDArray[np.intp]
_EPS = 1e-9  # metres: slack for floating-point error in the tolerance comparisons


def gap_axes(p: Primitives, i: Index, j: Index) -> tuple[Array, Array]:
    """The six candidate separating axes of each pair (rows of shape (n, 6, 3)) and the summed half-widths of the
    two boxes along them (n, 6). With these, ``gap_from_axes`` gives the box gap for any centre offset."""
    ai, aj = p.axes[i], p.axes[j]
    cross = np.abs(np.matmul(ai.transpose(0, 2, 1), aj))  # |a_k . b_l|
    ei, ej = 0.5 * p.extents[i], 0.5 * p.extents[j]
    along_i = ei + np.matmul(cross, ej[:, :, None])[:, :, 0]                   # both boxes along i's axes
    along_j = ej + np.matmul(cross.transpose(0, 2, 1), ei[:, :, None])[:, :, 0]  # both boxes along j's axes
    axes = np.concatenate([ai, aj], axis=2).transpose(0, 2, 1)
    return axes, np.concatenate([along_i, along_j], axis=1)


def gap_from_axes(axes: Array, radii: Array, delta: Array) -> Array:
    """Box gap for centre offsets ``delta`` (n, 3), given ``gap_axes``' output."""
    sep = np.abs(np.matmul(axes, delta[:, :, None])[:, :, 0]) - radii
    return np.maximum(sep.max(axis=1), 0.0) if len(delta) else np.zeros(0)


def box_gap(p: Primitives, i: Index, j: Index) -> Array:
    """Gap between primitives ``i`` and ``j``: the largest separation along the six face normals of the two boxes.

    0 when the boxes overlap along all of them. This is the separating-axis bound of their Euclidean distance:
    exact when the closest features are faces (stacked patches, side-by-side boxes), a slight under-estimate for
    edge-to-edge configurations. Shape (len(i),).
    """
    axes, radii = gap_axes(p, i, j)
    return gap_from_axes(axes, radii, p.centroid[j] - p.centroid[i])


def pair_radius_cutoff(p: Primitives) -> Array:
    """Half diagonal of each primitive: two primitives whose centroids are further apart than the sum of these
    plus a gap g have a box gap of at least g (used to prefilter candidate pairs with a KD-tree)."""
    return 0.5 * np.linalg.norm(p.extents, axis=1)


def footprint_contains(p: Primitives, outer: Index, inner: Index, margin: float = 0.0) -> NDArray[np.bool_]:
    """True where the centroid of ``inner`` projects inside the horizontal footprint of ``outer`` (plus ``margin``).

    The footprint is tested along ``outer``'s two most horizontal axes, flattened onto the floor plane, against the
    box's full half-width in each of these directions (so a slightly tilted table top still has its footprint).
    """
    n = len(outer)
    rows = np.arange(n)
    delta = p.centroid[inner, :2] - p.centroid[outer, :2]
    order = np.argsort(np.abs(p.axes[outer, 2, :]), axis=1)[:, :2]
    inside = np.ones(n, bool)
    sub = p.take(outer)
    for col in range(2):
        axis = p.axes[outer, :, :][rows, :, order[:, col]].copy()
        axis[:, 2] = 0.0
        axis /= np.maximum(np.linalg.norm(axis, axis=1, keepdims=True), 1e-12)
        reach = np.abs(np.einsum("nj,nj->n", delta, axis[:, :2]))
        inside &= reach <= radius_along(sub, axis) + margin + _EPS
    return inside


def is_on(p: Primitives, i: Index, j: Index, tolerance: float) -> NDArray[np.bool_]:
    """``i`` rests on ``j``: its bottom lies at ``j``'s top (within ``tolerance``) and its centre over ``j``'s footprint."""
    gap = bottom(p.take(i)) - top(p.take(j))
    return (gap >= -tolerance - _EPS) & (gap <= tolerance + _EPS) & footprint_contains(p, j, i, margin=tolerance)


def is_under(p: Primitives, i: Index, j: Index, tolerance: float) -> NDArray[np.bool_]:
    """``i`` is right below ``j``: its top at ``j``'s bottom (within ``tolerance``), its centre under ``j``'s footprint."""
    gap = bottom(p.take(j)) - top(p.take(i))
    return (gap >= -tolerance - _EPS) & (gap <= tolerance + _EPS) & footprint_contains(p, j, i, margin=tolerance)
