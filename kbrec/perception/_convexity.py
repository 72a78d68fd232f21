"""Splitting a cluster into its convex parts, where two objects that the cluster distance joined meet at a concave
crease: a laptop lying beside a box, a bottle against a cabinet.

Euclidean clustering joins whatever lies closer than the domain's cluster distance, and the points of a down-sampled
cloud are a voxel apart however far apart the objects are, so two objects a few centimetres apart come out as one
box. Where no colour tells them apart, their shape does: where two objects meet, the surfaces form a concave edge
(a valley, seen from the sensor), while a single convex object's surfaces meet at convex edges (ridges). This is
the Locally Convex Connected Patches method of Stein, Schoeler, Papon and Wörgötter ("Object partitioning using
local convexity", CVPR 2014), on a voxel grid of patches instead of their supervoxels:

1. The cluster's points are grouped into cubic patches of side ``L``, each with a centroid and a normal (the
   principal axis of least spread, turned towards the sensor); a patch that is no piece of surface (too few
   points, a sliver) has no normal and joins the part of its nearest points. ``L`` is the smallest patch whose normal the sensor's
   depth noise cannot tilt past the tolerance: two neighbouring patches' normals differ by noise alone by less than
   the tolerance at three standard deviations (see :func:`patch_size`), and never smaller than the cluster
   distance, so that every patch touches its neighbours.
2. Two neighbouring patches (26-neighbours on the patch grid) are joined when their connection is convex,
   (n_i - n_j) . (c_i - c_j) > 0, or nearly flat (normals within the tolerance, 10 degrees in the paper), and the
   paper's sanity criterion does not flag it as a singular connection (surfaces meeting in a point, not along an
   edge: the direction between the centroids nearly along the edge n_i x n_j, with the paper's sigmoid bound of
   60 degrees at 25 degrees and slope 0.25).
3. The joined patches' connected components are the parts. A part smaller than the domain's smallest object (or
   than two patches, or ``min_points``), or narrower than a patch (a strip of patches along a crease, a chair's
   leg), is no object: it is merged into the neighbouring part it shares the most patch links with (the paper
   merges small segments the same way).
4. Each remaining cut is tested once more on more points than two patches hold: a plane is fitted to each side's
   points within two patches of the other side, and the cut is kept only where these planes are concave to each
   other by more than the tolerance and by more than three standard errors of the angle between them. A crease
   made of noise, or a gently curved surface cut into patches, does not pass; two objects meeting at an angle do.

By design a single object made of concave parts (a chair's seat and back, an L-shaped couch) is split too, which is
why a domain turns this on (``kbrec:splitConcaveParts``) rather than kbrec for every domain.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.cluster.hierarchy import DisjointSet
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

__all__ = ["convex_parts", "patch_size"]

Array = NDArray[np.float64]

_SANITY = (60.0, 25.0, 0.25)  # Stein et al.: theta_max (deg), beta_offset (deg), slope (1/deg) of the sigmoid bound
_SIGMAS = 3.0  # standard deviations: the noise a patch normal may carry, and a cut's significance


def patch_size(noise_sigma: float, voxel_size: float, tolerance: float, cluster_eps: float) -> float:
    """Side (metres) of the patches whose normals the depth noise ``noise_sigma`` (metres) cannot tilt past
    ``tolerance`` (degrees).

    A patch of side L on a grid of ``voxel_size`` holds about (L / v)² points spread over L / sqrt(12) along each
    of its axes, so its normal's standard error is about sigma sqrt(12) v / L²; the angle between two neighbouring
    patches' normals carries sqrt(2) times that. At three standard errors within the tolerance (radians):
    L² = 3 sqrt(2) sqrt(12) sigma v / tolerance. Never smaller than the cluster distance (neighbouring patches
    touch) or two voxels (a patch holds points to fit a plane to).

    Returns
    -------
    float
        The patch side in metres: about 5.6 cm at 1 m from a Kinect on a 2 cm grid, 21 cm at 4 m.
    """
    side = np.sqrt(_SIGMAS * np.sqrt(24.0) * noise_sigma * voxel_size / np.radians(tolerance))
    return float(max(side, cluster_eps, 2 * voxel_size))


def _patch_normals(points: Array, patch: NDArray[np.intp], n_patches: int,
                   towards: Array) -> tuple[Array, Array, NDArray[np.int64], Array]:
    """Per patch: centroid (m, 3), unit normal (m, 3) facing ``towards`` (a point, per patch (m, 3)), point count,
    and eigenvalues of the covariance (m, 3), ascending."""
    count = np.bincount(patch, minlength=n_patches)
    safe = np.maximum(count, 1)[:, None]
    centroid = np.stack([np.bincount(patch, points[:, k], n_patches) for k in range(3)], axis=1) / safe
    centred = points - centroid[patch]
    cov = np.empty((n_patches, 3, 3))
    for a in range(3):
        for b in range(a, 3):
            cov[:, a, b] = cov[:, b, a] = np.bincount(patch, centred[:, a] * centred[:, b], n_patches) / safe[:, 0]
    values, vectors = np.linalg.eigh(cov)
    normal = vectors[:, :, 0]
    flip = np.einsum("ij,ij->i", normal, towards - centroid) < 0
    normal[flip] *= -1
    return centroid, normal, count, values


def _grid_links(cell: NDArray[np.int64]) -> NDArray[np.intp]:
    """Pairs (i, j), i < j, of occupied grid cells (rows of integer coordinates, unique) that are 26-neighbours."""
    lo = cell.min(axis=0)
    shape = cell.max(axis=0) - lo + 3
    key = ((cell[:, 0] - lo[0] + 1) * shape[1] + (cell[:, 1] - lo[1] + 1)) * shape[2] + (cell[:, 2] - lo[2] + 1)
    order = np.argsort(key)
    sorted_key = key[order]
    pairs = []
    offsets = [(a, b, c) for a in (-1, 0, 1) for b in (-1, 0, 1) for c in (-1, 0, 1) if (a, b, c) > (0, 0, 0)]
    for a, b, c in offsets:  # 13 half-neighbourhood offsets: each pair once
        other = key + (a * shape[1] + b) * shape[2] + c
        at = np.minimum(np.searchsorted(sorted_key, other), len(key) - 1)
        found = sorted_key[at] == other
        pairs.append(np.stack([np.flatnonzero(found), order[at[found]]], axis=1))
    links = np.concatenate(pairs)
    return np.sort(links, axis=1)


def _convex_links(centroid: Array, normal: Array, links: NDArray[np.intp], tolerance: float) -> NDArray[np.bool_]:
    """Which patch links are convex (or flat within ``tolerance`` degrees) and not singular (the sanity criterion)."""
    ni, nj = normal[links[:, 0]], normal[links[:, 1]]
    d = centroid[links[:, 0]] - centroid[links[:, 1]]
    d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)
    beta = np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", ni, nj), -1.0, 1.0)))
    # Flat: one surface, so also the step between the centroids lies in it (two parallel surfaces at different
    # heights, a box's top beside a lower lid, are not one surface).
    off_plane = np.maximum(np.abs(np.einsum("ij,ij->i", ni, d)), np.abs(np.einsum("ij,ij->i", nj, d)))
    flat = (beta < tolerance) & (off_plane < np.sin(np.radians(tolerance)))
    convex = (np.einsum("ij,ij->i", ni - nj, d) > 0) | flat
    edge = np.cross(ni, nj)
    edge_norm = np.linalg.norm(edge, axis=1)
    along = np.abs(np.einsum("ij,ij->i", edge, d)) / np.maximum(edge_norm, 1e-12)
    theta = np.degrees(np.arccos(np.clip(along, 0.0, 1.0)))  # angle between d and the edge's line
    theta_max, offset, slope = _SANITY
    bound = theta_max / (1.0 + np.exp(-slope * (beta - offset)))
    singular = (edge_norm > 1e-9) & (theta < bound)
    return convex & ~singular


def _extents(points: Array) -> Array:
    """Extents of points along their principal axes, largest first."""
    if len(points) < 2:
        return np.zeros(3)
    centred = points - points.mean(axis=0)
    _, _, vt = np.linalg.svd(centred, full_matrices=False)
    return np.sort(np.ptp(centred @ vt.T, axis=0))[::-1]


def _plane(points: Array, towards: Array) -> tuple[Array, Array, float]:
    """(centroid, unit normal facing ``towards``, standard error of the normal's direction in radians) of the
    plane fitted to points: sqrt(lambda_min / (n lambda_mid)) of their covariance's eigenvalues."""
    centroid = points.mean(axis=0)
    values, vectors = np.linalg.eigh(np.cov((points - centroid).T))
    normal = vectors[:, 0] if (towards - centroid) @ vectors[:, 0] >= 0 else -vectors[:, 0]
    error = float(np.sqrt(max(values[0], 0.0) / (len(points) * max(values[1], 1e-18))))
    return centroid, normal, error


def convex_parts(points: Array, sensor: Array, *, patch: float, voxel: float, tolerance: float,
                 min_size: float, min_points: int) -> NDArray[np.int64]:
    """Part label (0, 1, ...) of each of a cluster's ``points``: its convex parts, joined where a cut between them
    is not a significant concave crease (see the module's description).

    Parameters
    ----------
    points : ndarray of shape (n, 3)
        One cluster's (down-sampled) points.
    sensor : ndarray of shape (3,)
        Where the sensor is: the patch normals face it (what tells a valley from a ridge).
    patch : float
        Patch side, metres (:func:`patch_size`).
    voxel : float
        The points' grid (metres): a patch is a piece of surface when it spans more than this in two directions.
    tolerance : float
        Degrees: links whose normals differ by less are flat, and a cut's planes must be concave by more.
    min_size : float
        A part's least largest extent (metres, the domain's smallest object; at least two patches): smaller parts
        are merged.
    min_points : int
        A part's least number of points.

    Returns
    -------
    ndarray of int, shape (n,)
        Each point's part, numbered from 0; all 0 when the cluster is one part (or too small to hold two).
    """
    n = len(points)
    labels = np.zeros(n, np.int64)
    smallest = max(min_size, 2 * patch)  # a part's least largest extent
    if n < 2 * min_points or np.linalg.norm(np.ptp(points, axis=0)) < smallest:  # no room for two parts
        return labels
    cell = np.floor((points - points.min(axis=0)) / patch).astype(np.int64)
    span = cell.max(axis=0) + 1
    _, first, patch_of = np.unique((cell[:, 0] * span[1] + cell[:, 1]) * span[2] + cell[:, 2], return_index=True,
                                   return_inverse=True)
    cells = cell[first]
    m = len(cells)
    if m < 2:
        return labels
    towards = np.broadcast_to(sensor, (m, 3))
    centroid, normal, count, spread = _patch_normals(points, patch_of, m, towards)
    # A patch has a normal when it is a piece of surface: more points than a plane needs, spread over more than a
    # voxel in two directions. Others (a corner's few points, a sliver along an edge) take part in no link and join
    # the part of their nearest point of a patch that has one.
    surface = (count >= 4) & (np.sqrt(12.0 * np.maximum(spread[:, 1], 0.0)) >= voxel)
    touching = _grid_links(cells)
    links = touching[surface[touching].all(axis=1)]
    if not len(links):
        return labels
    kept = links[_convex_links(centroid, normal, links, tolerance)]
    graph = coo_matrix((np.ones(len(kept), np.int8), (kept[:, 0], kept[:, 1])), shape=(m, m))
    n_parts, part_of_patch = connected_components(graph, directed=False)
    part = part_of_patch[patch_of]
    on_surface = surface[patch_of]
    if not on_surface.any():
        return labels
    if not on_surface.all():
        _, nearest = cKDTree(points[on_surface]).query(points[~on_surface])
        part[~on_surface] = part[on_surface][nearest]
    if len(np.unique(part)) == 1:
        return labels
    part_of_patch[patch_of] = part  # the patches without a normal: the part their points joined
    parts = DisjointSet(range(n_parts))
    _merge_small(points, part, part_of_patch[touching], parts, n_parts, smallest, patch, min_points)
    _merge_insignificant(points, part, part_of_patch[touching], parts, n_parts, sensor, 2 * patch, tolerance,
                         min_points)
    _, labels = np.unique(_roots(parts, n_parts)[part], return_inverse=True)
    return labels.ravel().astype(np.int64)


def _roots(parts: DisjointSet, n_parts: int) -> NDArray[np.intp]:
    """Each part's representative after the merges so far."""
    return np.array([parts[i] for i in range(n_parts)])


def _merge_small(points: Array, part: NDArray[np.intp], part_links: NDArray[np.intp], parts: DisjointSet,
                 n_parts: int, min_size: float, min_width: float, min_points: int) -> None:
    """Merge parts smaller than ``min_size`` (largest extent), narrower than ``min_width`` (second extent: a strip
    along a crease, a leg) or of fewer than ``min_points``, smallest first, into the neighbouring part they share
    the most patch links with."""
    between = part_links[part_links[:, 0] != part_links[:, 1]]
    alone: set[int] = set()  # small parts that touch no other part: left as they are
    is_small: dict[int, bool] = {}  # by representative; a merge forgets the merged part's
    for _ in range(n_parts):
        roots = _roots(parts, n_parts)
        member = roots[part]
        ids, sizes = np.unique(member, return_counts=True)
        if len(ids) == 1:
            return
        small = []
        for r, size in zip(ids.tolist(), sizes.tolist()):
            if r not in is_small:
                extent = _extents(points[member == r])
                is_small[r] = size < min_points or extent[0] < min_size or extent[1] < min_width
            if is_small[r] and r not in alone:
                small.append((size, r))
        if not small:
            return
        _, r = min(small)
        a, b = roots[between[:, 0]], roots[between[:, 1]]
        touching = np.concatenate([b[(a == r) & (b != r)], a[(b == r) & (a != r)]])
        if not len(touching):
            alone.add(r)
            continue
        values, counts = np.unique(touching, return_counts=True)
        into = int(values[np.argmax(counts)])
        parts.merge(r, into)
        is_small.pop(r, None), is_small.pop(into, None)  # the merged part is one of the two


def _merge_insignificant(points: Array, part: NDArray[np.intp], part_links: NDArray[np.intp], parts: DisjointSet,
                         n_parts: int, sensor: Array, reach: float, tolerance: float, min_points: int) -> None:
    """Test each cut between two touching parts on the planes fitted to their points within ``reach`` of each other;
    merge the two where the planes are not concave by more than ``tolerance`` and three standard errors, or where
    either side has fewer than ``min_points`` points near the other. Each cut between the parts the small-part merge
    left is tested once, on those parts' own points; merges are transitive, so a significant cut between A and B
    is lost when A-C and C-B are both merged."""
    roots = _roots(parts, n_parts)
    a, b = roots[part_links[:, 0]], roots[part_links[:, 1]]
    pairs = np.unique(np.sort(np.stack([a, b], axis=1)[a != b], axis=1), axis=0)
    member = roots[part]
    for i, j in pairs:
        if parts.connected(i, j):
            continue
        side_i, side_j = points[member == i], points[member == j]
        near_i = side_i[np.isfinite(cKDTree(side_j).query(side_i, distance_upper_bound=reach)[0])]
        near_j = side_j[np.isfinite(cKDTree(side_i).query(side_j, distance_upper_bound=reach)[0])]
        if len(near_i) < max(min_points, 3) or len(near_j) < max(min_points, 3):  # a plane needs three
            parts.merge(i, j)
            continue
        ci, ni, ei = _plane(near_i, sensor)
        cj, nj, ej = _plane(near_j, sensor)
        angle = float(np.arccos(np.clip(ni @ nj, -1.0, 1.0)))
        concave = (ni - nj) @ (ci - cj) < 0
        if not (concave and angle > max(np.radians(tolerance), _SIGMAS * np.hypot(ei, ej))):
            parts.merge(i, j)
