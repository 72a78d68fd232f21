"""Euclidean clustering of an organised cloud (one point per pixel of a depth camera) along its image grid.

An unorganised cloud has to find each point's neighbours within the cluster distance in space (a k-d tree's pair
search: tens of pairs per point when the distance is a few grid cells, the bulk of a frame's segmentation). A depth
camera's image already says which points are neighbours: the four pixels around each. Clusters are the connected
components of the points whose image neighbours are closer than the cluster distance in space (and of similar hue,
with colours), as in the organised connected-component segmentation of depth images (Trevor et al., "Efficient
organized point cloud segmentation with connected components", 2013). To keep the unorganised clustering's meaning,
points at the border of their image component (fewer than four joined image neighbours: at a hole, a depth jump, a
change of hue or the edge of the mask) are also joined to every other such point within the cluster distance in
space, so that an object seen through a hole, or two objects closer than the distance, come out as the unorganised
clustering would have them (a gap is crossed from border to border).

Then each cluster's points are down-sampled on the segmentation's voxel grid, cluster by cluster, so that what is
measured of a segment is what the unorganised path measures: voxel-averaged points.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from kbrec.perception._cloud import Cloud
from kbrec.perception._measure import hue_or_grey, similar_hue

__all__ = ["image_clusters", "voxel_by_label"]

Array = NDArray[np.float64]


def _image_edges(pixel: NDArray[np.intp], width: int) -> NDArray[np.intp]:
    """Pairs (i, j) of points that are right or lower neighbours in the image; ``pixel`` is each point's row-major
    pixel index."""
    rows, cols = np.divmod(pixel, width)
    r0, c0 = rows.min(), cols.min()
    h, w = rows.max() - r0 + 1, cols.max() - c0 + 1
    image = np.full((h, w), -1, dtype=np.intp)  # only the bounding box of the points: a table's objects are small
    image[rows - r0, cols - c0] = np.arange(len(pixel))
    pairs = []
    for a, b in ((image[:, :-1], image[:, 1:]), (image[:-1, :], image[1:, :])):
        both = (a >= 0) & (b >= 0)
        pairs.append(np.stack([a[both], b[both]], axis=1))
    return np.concatenate(pairs)


def image_clusters(points: Array, pixel: NDArray[np.intp], width: int, *, eps: float,
                   colors: Array | None = None, color_threshold: float = 0.0) -> NDArray[np.int64]:
    """Cluster label (0, 1, ...) of each point of an organised cloud.

    Parameters
    ----------
    points : ndarray of shape (n, 3)
    pixel : ndarray of int, shape (n,)
        Each point's pixel in the image, row-major (row * width + column); a point per pixel at most.
    width : int
        The image's width.
    eps : float
        Points closer than this join (image neighbours, and border points to other border points).
    colors : ndarray of shape (n, 3), optional
        RGB in [0, 1].
    color_threshold : float, default=0.0
        With colours and a threshold above 0, joined points must also have hues closer than this (or be grey).

    Returns
    -------
    ndarray of int, shape (n,)
        Each point's cluster, numbered from 0 in the order of each cluster's first point.
    """
    n = len(points)
    if n == 0:
        return np.zeros(0, np.int64)
    pairs = _image_edges(np.asarray(pixel, np.intp), width)
    gap = np.take(points, pairs[:, 0], axis=0) - np.take(points, pairs[:, 1], axis=0)
    keep = np.einsum("ij,ij->i", gap, gap) < eps * eps
    hues = hue_or_grey(colors) if colors is not None and color_threshold > 0 else None
    if hues is not None:
        keep &= similar_hue(hues, pairs[:, 0], pairs[:, 1], color_threshold)
    pairs = np.compress(keep, pairs, axis=0)
    image = _components(pairs, n)  # the image's components
    border = np.flatnonzero(np.bincount(pairs.ravel(), minlength=n) < 4)  # fewer than four joined neighbours
    if len(border) < 2:
        return image
    tree = cKDTree(np.take(points, border, axis=0), balanced_tree=False, compact_nodes=False)  # quicker to build
    near = border[tree.query_pairs(eps, output_type="ndarray")]
    near = np.compress(image[near[:, 0]] != image[near[:, 1]], near, axis=0)  # pairs within a component add nothing
    if hues is not None and len(near):
        near = np.compress(similar_hue(hues, near[:, 0], near[:, 1], color_threshold), near, axis=0)
    return _components(image[near], int(image.max()) + 1)[image]  # the image's components joined across gaps


def _components(pairs: NDArray[np.intp], n: int) -> NDArray[np.int64]:
    """Each of n nodes' connected component under the edges ``pairs``, numbered in the order of each component's
    first node (scipy's numbering)."""
    graph = coo_matrix((np.ones(len(pairs), np.int8), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    return connected_components(graph, directed=False)[1].astype(np.int64)


def voxel_by_label(cloud: Cloud, labels: NDArray[np.int64], voxel_size: float) -> tuple[Cloud, NDArray[np.int64]]:
    """Down-sample each label's points on a grid of ``voxel_size`` (points and colours averaged per voxel, the
    ground truth of the voxel's first point), never averaging two labels' points together.

    Returns
    -------
    (Cloud, ndarray of int)
        The down-sampled cloud and each of its points' label.
    """
    if len(cloud) == 0:
        return cloud.take(np.zeros(0, np.intp)), np.zeros(0, np.int64)
    cell = np.floor(cloud.points / voxel_size).astype(np.int64)
    cell -= cell.min(axis=0)
    span = cell.max(axis=0) + 1
    key = ((labels * span[0] + cell[:, 0]) * span[1] + cell[:, 1]) * span[2] + cell[:, 2]
    _, first, inverse, counts = np.unique(key, return_index=True, return_inverse=True, return_counts=True)

    def mean(values: Array) -> Array:
        return np.stack([np.bincount(inverse, values[:, k], len(counts)) for k in range(3)], axis=1) / counts[:, None]

    colors = None if cloud.colors is None else mean(cloud.colors)
    truth = None if cloud.truth is None else cloud.truth[first]
    return Cloud(mean(cloud.points), colors, truth, cloud.source), labels[first]
