"""Segmentation: a levelled cloud becomes primitives in the scene format.

- ``patches``: iterative RANSAC planes (open3d), each plane's inliers split into connected patches on a grid in
  the plane; each patch has a centre, normal, minimum-area rectangle, convex-hull polygon and area.
- ``objects``: large planes (floor, walls) become thin boxes; horizontal surfaces above the floor are found (not
  horizontal slices through vertical ones), and the points standing on them are clustered (Euclidean clustering,
  with a hue condition when the cloud has colours) apart from the rest, so a bottle on a table is its own box; with
  ``split_concave`` each cluster is split where its convex parts meet at a concave crease (:mod:`._convexity`).
- ``tabletop``: the table top is the largest horizontal plane above the floor; what stands on it is clustered into
  upright boxes, and the top's polygon and centre become the scene's support.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import ConvexHull, QhullError, cKDTree

from kbrec._random import RandomState, check_random_state
from kbrec.geometry import Primitives, Supports, rotation_z
from kbrec.perception._cloud import Cloud, CloudError
from kbrec.perception._convexity import convex_parts, patch_size
from kbrec.perception._measure import MEASUREMENTS, hue_or_grey, similar_hue
from kbrec.perception._noise import depth_sigma
from kbrec.perception._organised import image_clusters, voxel_by_label
from kbrec.perception._params import SegmentationParams
from kbrec.perception._prepare import (PreparedCloud, ReferencePlane, apply_transform, fit_plane, prepare, ransac_plane,
                                      refit_plane, voxel_down_sample)
from kbrec.scenes import SceneBatch, scene_dicts

__all__ = ["Segmentation", "segment", "segment_prepared", "min_area_rectangle"]

Array = NDArray[np.float64]
_UP = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class Segmentation:
    """The primitives found in one cloud, and which points made each.

    Attributes
    ----------
    scene : SceneBatch
        One unlabelled scene: ``seg-0``, ``seg-1``, ... with geometry, measured attributes and the support.
    cloud : Cloud
        The prepared points (down-sampled, levelled), with ground truth when the input had it.
    segment_of : ndarray of int, shape (n_points,)
        Segment of each prepared point, -1 for points in none (support, noise).
    transform : ndarray of shape (4, 4)
        Input-to-world transform that was applied.
    notes : tuple of str
        Corrections made to the input.
    seconds : float
        Wall time of preparation and segmentation.
    polygons : tuple of ndarray or None
        Convex-hull polygon (k, 3) of each planar patch in world coordinates; None for boxes.
    truncated : ndarray of bool, shape (n_segments,)
        Segments that touch the border of an organised cloud's image: cut by the field of view, so their extents
        are lower bounds (all False for an unorganised cloud, where the border is unknown).
    reference : ReferencePlane or None
        The plane the cloud was levelled on (None with a given transform or no levelling).
    support_plane : ndarray of shape (4,) or None
        In the tabletop mode, the table top's plane (a, b, c, d with a x + b y + c z + d = 0 in the world frame,
        fitted on the full-resolution points): the next frame's ``previous_support`` (see :func:`segment`).
    """

    scene: SceneBatch
    cloud: Cloud
    segment_of: NDArray[np.int64]
    transform: Array
    notes: tuple[str, ...]
    seconds: float
    polygons: tuple[Array | None, ...] = ()
    truncated: NDArray[np.bool_] = field(default_factory=lambda: np.zeros(0, bool))
    reference: ReferencePlane | None = None
    support_plane: Array | None = None

    @property
    def undersized(self) -> NDArray[np.bool_]:
        """Segments smaller than the domain's smallest object but resolved by the sensor (kept only with
        ``segment(..., keep_small=True)``), shape (n_segments,): no class of the domain can be this small, so they
        are unknown. The scene's own flags (``SceneBatch.undersized``)."""
        flags = self.scene.undersized
        return np.zeros(self.scene.n_nodes, bool) if flags is None else flags

    @property
    def off_support(self) -> NDArray[np.bool_]:
        """Segments of a tabletop frame in which no table top was found (kept only with ``keep_small=True``: what
        stands on the floor, segmented as objects), shape (n_segments,): the domain's objects stand on its support,
        so they are unknown. The scene's own flags (``SceneBatch.off_support``)."""
        flags = self.scene.off_support
        return np.zeros(self.scene.n_nodes, bool) if flags is None else flags

    def scene_dicts(self) -> Iterator[dict[str, Any]]:
        """The scene in the file format, with each patch's polygon added to its geometry, ``"truncated": true`` on
        segments cut by the image border, ``"undersized": true`` on those smaller than the domain's smallest
        object and ``"off_support": true`` on those of a tabletop frame with no table top in view."""
        for scene in scene_dicts(self.scene):
            for i, obj in enumerate(scene["objects"]):
                self.annotate(i, obj)
            yield scene

    def annotate(self, i: int, obj: dict[str, Any]) -> None:
        """Add what segmentation knows of segment ``i`` to its scene-file object: the patch's polygon, and
        ``"truncated"`` where it holds."""
        poly = self.polygons[i] if i < len(self.polygons) else None
        if poly is not None and obj["geometry"]["type"] == "patch":
            obj["geometry"]["polygon"] = np.round(poly, 6).tolist()
        if i < len(self.truncated) and self.truncated[i]:
            obj["truncated"] = True  # (``"undersized"`` is the scene's own: SceneBatch.undersized)

    @property
    def n_segments(self) -> int:
        return self.scene.n_nodes


# ---------------------------------------------------------------- 2-D helpers
_OCTAGON = np.stack([np.cos(np.arange(8) * np.pi / 4), np.sin(np.arange(8) * np.pi / 4)])  # (2, 8) directions


def _hull(xy: Array) -> NDArray[np.intp] | None:
    """Indices of the convex hull's vertices of 2-D points, counter-clockwise; None for degenerate input.

    Points strictly inside the octagon of the extreme points in eight directions cannot be vertices; they are most
    of a large segment's points and are left out before qhull (the Akl-Toussaint heuristic): a tenth of its time
    on 20,000 points.
    """
    candidates = np.arange(len(xy))
    if len(xy) > 1000:  # below, qhull alone is quicker
        along = _OCTAGON.T @ xy.T  # (8, n): rows, so that reductions run along contiguous memory
        extreme = np.argmax(along, axis=1)  # counter-clockwise around the hull, repeats possible
        extreme = extreme[np.r_[True, extreme[1:] != extreme[:-1]]]
        extreme = extreme[:-1] if len(extreme) > 1 and extreme[0] == extreme[-1] else extreme
        if len(extreme) >= 3:
            corner = xy[extreme]
            side = np.roll(corner, -1, axis=0) - corner
            inward = np.stack([-side[:, 1], side[:, 0]], axis=1)  # (corners, 2): the cross product with each side
            cross = inward @ xy.T - np.einsum("ij,ij->i", inward, corner)[:, None]  # as a product (corners, n)
            tol = 1e-9 * float(np.abs(side).max() * np.abs(xy).max())  # rounding: only clearly inside is left out
            candidates = np.flatnonzero(np.logical_or.reduce(cross <= tol, axis=0))  # on or outside a side
    try:
        return candidates[ConvexHull(xy[candidates]).vertices]
    except (QhullError, ValueError):
        return None


def min_area_rectangle(xy: Array) -> tuple[Array, Array, float, Array]:
    """Minimum-area bounding rectangle of 2-D points: (centre, (length, width), angle of the length side, hull).

    Rotating calipers over the convex hull's edge directions, vectorised; degenerate inputs fall back to the
    principal axes.
    """
    vertices = _hull(xy)
    if vertices is None or len(vertices) < 3:
        centred = xy - xy.mean(axis=0)
        _, _, vt = np.linalg.svd(centred, full_matrices=False) if len(xy) > 1 else (None, None, np.eye(2))
        angles = np.array([np.arctan2(vt[0, 1], vt[0, 0])])
        hull = xy[[0]] if len(xy) else np.zeros((1, 2))
        pts = xy
    else:
        hull = xy[vertices]
        edges = np.roll(hull, -1, axis=0) - hull
        angles = np.unique(np.mod(np.arctan2(edges[:, 1], edges[:, 0]), np.pi / 2))
        pts = hull
    c, s = np.cos(angles), np.sin(angles)
    u = pts[:, 0:1] * c + pts[:, 1:2] * s          # (m, a): coordinate along each candidate axis
    v = -pts[:, 0:1] * s + pts[:, 1:2] * c
    du, dv = u.max(axis=0) - u.min(axis=0), v.max(axis=0) - v.min(axis=0)
    k = int(np.argmin(du * dv))
    a, size = angles[k], np.array([du[k], dv[k]])
    mid_u, mid_v = (u[:, k].max() + u[:, k].min()) / 2, (v[:, k].max() + v[:, k].min()) / 2
    centre = np.array([mid_u * c[k] - mid_v * s[k], mid_u * s[k] + mid_v * c[k]])
    if size[1] > size[0]:
        size, a = size[::-1], a + np.pi / 2
    return centre, size, float(np.mod(a, np.pi)), hull


def _polygon_area(poly: Array) -> float:
    x, y = poly[:, 0], poly[:, 1]
    return float(0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))


def _grid_components(uv: Array, cell: float) -> NDArray[np.int64]:
    """Connected components of 2-D points on an occupancy grid (8-connected cells of side ``cell``)."""
    lo = uv.min(axis=0)
    span = uv.max(axis=0) - lo
    cell = max(cell, float(span.max()) / 4000.0)  # bound the grid's memory
    ij = np.floor((uv - lo) / cell).astype(np.int64)
    shape = tuple(ij.max(axis=0) + 1)
    grid = np.zeros(shape, dtype=bool)
    grid[ij[:, 0], ij[:, 1]] = True
    labels, _ = ndimage.label(grid, structure=np.ones((3, 3), dtype=bool))
    return labels[ij[:, 0], ij[:, 1]].astype(np.int64) - 1


def _plane_basis(normal: Array) -> tuple[Array, Array]:
    """Two in-plane unit axes; the first is horizontal unless the plane is horizontal."""
    a = np.cross(_UP, normal)
    if np.linalg.norm(a) < 1e-6:
        a = np.array([1.0, 0.0, 0.0])
    a /= np.linalg.norm(a)
    return a, np.cross(normal, a)


# ---------------------------------------------------------------- planes
@dataclass
class _Plane:
    normal: Array
    offset: float
    index: NDArray[np.intp]  # point indices of one connected component


def _extract_planes(points: Array, params: SegmentationParams, pool: NDArray[np.intp], *, max_planes: int,
                    rng: np.random.Generator, min_normal_z: float | None = None,
                    band: Array | None = None) -> tuple[list[_Plane], NDArray[np.intp]]:
    """Iterative RANSAC on ``points[pool]``; each plane's inliers split into grid-connected components of at least
    ``min_points`` (``min_normal_z`` keeps to horizontal planes). ``band`` is each point's inlier distance (default
    ``params.ransac_distance`` for all). Returns the components and the points left over."""
    planes: list[_Plane] = []
    remaining = pool.copy()
    for _ in range(max_planes + 4):
        if len(planes) >= max_planes or len(remaining) < max(params.min_points, 3):
            break
        distance = params.ransac_distance if band is None else band[remaining]
        found = ransac_plane(points[remaining], distance, params.ransac_iterations, rng, min_normal_z=min_normal_z)
        if found is None or found[2].sum() < params.min_points:
            break
        n, d, inlier_mask = found
        if n[2] < 0 or (abs(n[2]) < 1e-9 and (n[0] < 0 or (n[0] == 0 and n[1] < 0))):
            n, d = -n, -d
        inliers = np.flatnonzero(inlier_mask)
        mask = ~inlier_mask
        found_parts, taken = _plane_parts(points, remaining[inliers], n, d, params)
        planes += found_parts
        # Points of small components go back to the pool, unless nothing was taken (then drop them to progress).
        if taken.any():
            mask[inliers[~taken]] = True
        remaining = remaining[mask]
    return planes, remaining


def _plane_parts(points: Array, idx: NDArray[np.intp], n: Array, d: float,
                 params: SegmentationParams) -> tuple[list[_Plane], NDArray[np.bool_]]:
    """A plane's inliers ``idx`` split into grid-connected components of at least ``min_points``, largest first;
    and which of ``idx`` they took."""
    a1, a2 = _plane_basis(n)
    uv = np.stack([points[idx] @ a1, points[idx] @ a2], axis=1)
    comp = _grid_components(uv, params.cluster_eps)
    sizes = np.bincount(comp)
    big = np.flatnonzero(sizes >= params.min_points)
    return [_Plane(n, d, idx[comp == c]) for c in big[np.argsort(-sizes[big])]], np.isin(comp, big)


def _own_plane(points: Array, plane: _Plane) -> _Plane:
    """A connected piece of a RANSAC plane with the plane refitted to its own points (facing as before).

    RANSAC's band (5 cm and more far from the sensor) holds surfaces tilted by several degrees against each other,
    and the consensus plane through a table top and a chair seat beside it is tilted to both: on rendered offices
    table tops and seats came out 5-11 degrees from horizontal, where the ontology says 0 +- 1.5, so recognition
    called them unknown. A patch's orientation is its own surface's."""
    own, offset = fit_plane(points[plane.index])
    return _Plane(own, offset, plane.index) if own @ plane.normal >= 0 else _Plane(-own, -offset, plane.index)


def _patch(points: Array, plane: _Plane) -> tuple[Array, Array, Array, float, Array]:
    """(centre, axes (3, 3), in-plane extents, polygon area, polygon (k, 3)) of a planar patch."""
    n = plane.normal
    a1, a2 = _plane_basis(n)
    p = points[plane.index]
    p = p - np.outer(p @ n + plane.offset, n)  # project onto the plane
    uv = np.stack([p @ a1, p @ a2], axis=1)
    centre2, size, angle, hull = min_area_rectangle(uv)
    along = np.cos(angle) * a1 + np.sin(angle) * a2
    axes = np.stack([along, np.cross(n, along), n], axis=1)
    origin = -plane.offset * n
    centre = origin + centre2[0] * a1 + centre2[1] * a2
    polygon = origin + hull[:, 0:1] * a1 + hull[:, 1:2] * a2
    area = _polygon_area(hull) if len(hull) >= 3 else 0.0
    return centre, axes, size, area, polygon


# ---------------------------------------------------------------- boxes
def _upright_box(p: Array, bottom: float | None) -> tuple[Array, Array, Array]:
    """(centre, axes, extents) of the upright (yaw-only) box around points; ``bottom`` extends it down to a support."""
    centre2, size, angle, _ = min_area_rectangle(p[:, :2])
    z0, z1 = float(p[:, 2].min()), float(p[:, 2].max())
    if bottom is not None:
        z0 = min(z0, bottom)
    centre = np.array([centre2[0], centre2[1], (z0 + z1) / 2])
    return centre, rotation_z(np.array(angle)), np.array([size[0], size[1], max(z1 - z0, 1e-3)])


def _clusters(cloud: Cloud, index: NDArray[np.intp], params: SegmentationParams) -> list[NDArray[np.intp]]:
    """Euclidean clustering (DBSCAN with one-point cores) of ``cloud.points[index]``: points closer than
    ``cluster_eps`` join, and with colours and a ``color_threshold`` only when their hues also differ by less
    than it, so touching objects of different colour come apart (colour-based region growing)."""
    if len(index) < params.min_points:
        return []
    pts = cloud.points[index]
    pairs = cKDTree(pts).query_pairs(params.cluster_eps, output_type="ndarray")
    if params.color_threshold > 0 and cloud.colors is not None and len(pairs):
        pairs = pairs[similar_hue(hue_or_grey(cloud.colors[index]), pairs[:, 0], pairs[:, 1], params.color_threshold)]
    n = len(pts)
    graph = coo_matrix((np.ones(len(pairs), np.int8), (pairs[:, 0], pairs[:, 1])), shape=(n, n)) if len(pairs) else coo_matrix((n, n))
    _, labels = connected_components(graph, directed=False)
    sizes = np.bincount(labels)
    return [index[labels == c] for c in np.flatnonzero(sizes >= params.min_points)]


def _inside(x: Array, y: Array, polygon: Array, margin: float = 0.0, *, cells: int = 64) -> NDArray[np.bool_]:
    """Points (x, y) inside a counter-clockwise convex polygon grown by ``margin`` (each edge's line moved out by it).

    A frame's table has a few hundred thousand points and its hull a few dozen edges, so the points are first
    binned on a grid of about ``cells`` x ``cells`` over their bounding box: a cell whose four corners are inside
    is inside (the grown polygon is convex), a cell whose four corners are all beyond one edge is outside, and
    only the points of the cells in between are tested edge by edge."""
    start, end = polygon, np.roll(polygon, -1, axis=0)
    edge = end - start
    normal = np.stack([edge[:, 1], -edge[:, 0]], axis=1)  # outward for counter-clockwise order
    normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-12)
    limit = np.einsum("ij,ij->i", start, normal) + margin

    def test(x: Array, y: Array) -> NDArray[np.bool_]:
        inside = np.ones(len(x), bool)
        for (nx, ny), c in zip(normal, limit):  # one sweep per edge
            inside &= x * nx + y * ny <= c
        return inside

    if len(x) < 16 * cells * cells:
        return test(x, y)
    lo = np.array([x.min(), y.min()])
    size = max(float(max(x.max() - lo[0], y.max() - lo[1])) / cells, 1e-9)
    if not (np.isfinite(lo).all() and np.isfinite(size)):  # a NaN or infinite point: the plain test says False
        return test(x, y)
    i = ((x - lo[0]) / size).astype(np.intp)
    j = ((y - lo[1]) / size).astype(np.intp)
    shape = (int(i.max()) + 1, int(j.max()) + 1)
    cx, cy = np.meshgrid(lo[0] + size * np.arange(shape[0] + 1), lo[1] + size * np.arange(shape[1] + 1), indexing="ij")
    beyond = np.einsum("ek,kab->eab", normal, np.stack([cx, cy])) > limit[:, None, None]  # (edge, corner x, corner y)
    corners_in = ~beyond.any(axis=0)
    cell_in = corners_in[:-1, :-1] & corners_in[1:, :-1] & corners_in[:-1, 1:] & corners_in[1:, 1:]
    cell_out = (beyond[:, :-1, :-1] & beyond[:, 1:, :-1] & beyond[:, :-1, 1:] & beyond[:, 1:, 1:]).any(axis=0)
    cell = i * shape[1] + j
    inside = cell_in.ravel()[cell]
    unsure = np.flatnonzero(~(cell_in | cell_out).ravel()[cell])
    inside[unsure] = test(x[unsure], y[unsure])
    return inside


def _ccw(poly: Array) -> Array:
    area2 = np.dot(poly[:, 0], np.roll(poly[:, 1], -1)) - np.dot(poly[:, 1], np.roll(poly[:, 0], -1))
    return poly if area2 >= 0 else poly[::-1]


@dataclass
class _Support:
    height: float
    polygon: Array  # (k, 2) counter-clockwise
    index: NDArray[np.intp]
    normal: Array
    offset: float

    def above(self, points: Array) -> Array:
        """Signed distance of points above the support's plane (robust to a slightly tilted levelling)."""
        return points @ self.normal + self.offset


_HORIZONTAL = float(np.cos(np.radians(10)))  # |n_z| of a plane within 10 degrees of horizontal
_REFIT_POINTS = 20_000  # a table top's plane is refitted on a regular sample of this many of its points at most


def _supports(points: Array, params: SegmentationParams, pool: NDArray[np.intp], rng: np.random.Generator, *,
              min_height: float, min_area: float, max_planes: int,
              voxel: float | None = None) -> tuple[list[_Support], NDArray[np.intp]]:
    """Horizontal planes at least ``min_height`` above the floor and ``min_area`` large (table tops, counters).

    With ``voxel`` (the points are on that voxel grid), a plane whose inliers stand in a column of voxels as deep as
    the plane band holds is no surface but a horizontal slice through vertical ones (the sides of a cabinet, the
    panels of a shelf, which RANSAC's band also fits and whose outline can enclose enough area): ideally a
    horizontal surface stands one voxel deep in each column it covers and a slice of vertical surfaces
    ``2 ransac_distance / voxel`` deep; a plane is kept when its inliers' mean depth is nearer the first. In
    practice a surface stands 1.5-2.5 voxels deep (the grid is laid in the sensor's frame, tilted to the world's,
    and a top's rim adds a few), and a slice through a few vertical surfaces can be as shallow, so this takes out
    most slices, not all (README, "Touching objects")."""
    high = points[pool, 2] >= min_height - params.ransac_distance
    planes, rest = _extract_planes(points, params, pool[high], max_planes=max_planes, rng=rng, min_normal_z=_HORIZONTAL)
    supports, back = [], [rest, pool[~high]]
    deepest = None if voxel is None else (1.0 + 2.0 * params.ransac_distance / voxel) / 2.0
    for pl in planes:
        support = _as_support(points, pl, min_height=min_height, min_area=min_area)
        if support is not None and deepest is not None and _column_depth(points[pl.index], voxel) >= deepest:
            support = None
        if support is None:
            back.append(pl.index)
        else:
            supports.append(support)
    return supports, np.concatenate(back) if back else np.zeros(0, np.intp)


def _column_depth(points: Array, voxel: float) -> float:
    """Mean number of points per occupied vertical column of side ``voxel``."""
    column = np.floor(points[:, :2] / voxel).astype(np.int64)
    column -= column.min(axis=0)
    return len(points) / len(np.unique(column[:, 0] * (column[:, 1].max() + 1) + column[:, 1]))


def _as_support(points: Array, plane: _Plane, *, min_height: float, min_area: float) -> _Support | None:
    """A horizontal plane's patch as a support, or None when it is lower than ``min_height`` or its convex hull
    smaller than ``min_area``."""
    p = points[plane.index]
    height = float(np.median(p[:, 2]))
    vertices = _hull(p[:, :2])
    if height < min_height or vertices is None:
        return None
    polygon = _ccw(p[vertices, :2])
    if _polygon_area(polygon) < min_area:
        return None
    return _Support(height, polygon, plane.index, plane.normal, plane.offset)


def _tracked_support(points: Array, params: SegmentationParams, plane: Array, *, min_height: float,
                     min_area: float) -> _Support | None:
    """The support whose plane ``plane`` (a, b, c, d) a previous frame found, if it still fits ``points``: its
    inliers refitted as RANSAC refits its best candidate (:func:`refit_plane`), still horizontal, and their largest connected
    patch a support (:func:`_as_support`); None when it does not fit (the support left the view or moved), and the
    caller searches."""
    pool = np.flatnonzero(points[:, 2] >= min_height - params.ransac_distance)
    found = refit_plane(points[pool], np.asarray(plane[:3], float), float(plane[3]), params.ransac_distance,
                        min_normal_z=_HORIZONTAL, min_inliers=max(params.min_points, 3))
    if found is None:
        return None
    n, d, inliers = found
    n, d = (n, d) if n[2] > 0 else (-n, -d)
    parts, _ = _plane_parts(points, pool[inliers], n, d, params)
    return _as_support(points, parts[0], min_height=min_height, min_area=min_area) if parts else None


def _on_support(points: Array, index: NDArray[np.intp], s: _Support, params: SegmentationParams,
                reach: float) -> NDArray[np.bool_]:
    p = points[index]
    h = s.above(p)
    above = (h > params.ransac_distance) & (h < reach)
    out = np.zeros(len(index), bool)
    if above.any():
        out[above] = _inside(p[above, 0], p[above, 1], s.polygon, margin=params.cluster_eps)
    return out


# ---------------------------------------------------------------- the three modes
@dataclass
class _Parts:
    centre: list[Array]
    axes: list[Array]
    extents: list[Array]
    is_patch: list[bool]
    area: list[float]
    index: list[NDArray[np.intp]]
    polygon: list[Array | None]

    @classmethod
    def empty(cls) -> _Parts:
        return cls([], [], [], [], [], [], [])

    def add(self, centre: Array, axes: Array, extents: Array, index: NDArray[np.intp], *, patch: bool = False,
            area: float = np.nan, polygon: Array | None = None) -> None:
        self.polygon.append(polygon)
        self.centre.append(centre)
        self.axes.append(axes)
        self.extents.append(extents)
        self.is_patch.append(patch)
        self.area.append(area)
        self.index.append(index)


def _segment_patches(points: Array, params: SegmentationParams, rng: np.random.Generator, band: Array) -> _Parts:
    planes, _ = _extract_planes(points, params, np.arange(len(points)), max_planes=params.max_planes, rng=rng, band=band)
    parts = _Parts.empty()
    for pl in planes:
        centre, axes, size, area, polygon = _patch(points, _own_plane(points, pl))
        parts.add(centre, axes, np.array([size[0], size[1], 0.0]), pl.index, patch=True, area=area, polygon=polygon)
    return parts


def _segment_objects(cloud: Cloud, params: SegmentationParams, rng: np.random.Generator, band: Array,
                     sensor: Array | None = None, *, on_voxel_grid: bool = True) -> _Parts:
    """Structure planes as thin boxes, then the rest clustered, apart from what stands on the supports found, and
    split at concave creases with ``params.split_concave``. ``on_voxel_grid``: the points lie on the grid of
    ``params.voxel_size`` (what tells a support from a slice through vertical surfaces, see :func:`_supports`)."""
    points = cloud.points
    parts = _Parts.empty()
    planes, rest = _extract_planes(points, params, np.arange(len(points)), max_planes=params.max_planes, rng=rng, band=band)
    keep_back = [rest]
    for pl in planes:  # large planes are structure (floor, walls, ceiling), the rest goes on to clustering
        centre, axes, size, area, _ = _patch(points, pl)
        if area >= params.structure_area:  # a thin box: the patch rectangle with the plane band's thickness
            parts.add(centre, axes, np.array([size[0], size[1], 2 * params.ransac_distance]), pl.index)
        else:
            keep_back.append(pl.index)
    pool = np.concatenate(keep_back)
    split = params.split_concave and sensor is not None  # which side of a surface faces the sensor tells a crease's kind
    supports, _ = _supports(points, params, pool, rng, min_height=0.15, min_area=0.04, max_planes=6,
                            voxel=params.voxel_size if on_voxel_grid else None)
    on = np.zeros(len(pool), bool)
    for s in supports:
        on |= _on_support(points, pool, s, params, reach=0.6)
    for cluster in _clusters(cloud, pool[~on], params) + _clusters(cloud, pool[on], params):
        for piece in _convex_pieces(points, cluster, params, sensor) if split else (cluster,):
            centre, axes, ext = _upright_box(points[piece], None)
            parts.add(centre, axes, ext, piece)
    return parts


def _convex_pieces(points: Array, cluster: NDArray[np.intp], params: SegmentationParams,
                   sensor: Array) -> list[NDArray[np.intp]]:
    """A cluster split at its significant concave creases (:func:`convex_parts`), with patches sized for the
    sensor's depth noise at the cluster's median distance."""
    p = points[cluster]
    sigma = float(depth_sigma(np.median(np.linalg.norm(p - sensor, axis=1)), params.depth_noise))
    side = patch_size(sigma, params.voxel_size, params.concave_tolerance, params.cluster_eps)
    labels = convex_parts(p, sensor, patch=side, voxel=params.voxel_size, tolerance=params.concave_tolerance,
                          min_size=params.min_size, min_points=params.min_points)
    order = np.argsort(labels, kind="stable")
    return np.split(cluster[order], np.cumsum(np.bincount(labels))[:-1])


def _image_clusters(prepared: PreparedCloud, index: NDArray[np.intp],
                    params: SegmentationParams) -> tuple[Cloud, list[NDArray[np.intp]]]:
    """The points ``index`` of an organised cloud's full-resolution points clustered along its image, then
    down-sampled cluster by cluster: (the down-sampled cloud, each cluster's indices into it)."""
    part = prepared.levelled(index)
    labels = image_clusters(part.points, prepared.pixel[index], prepared.width, eps=params.cluster_eps,
                            colors=part.colors, color_threshold=params.color_threshold)
    fine, labels = voxel_by_label(part, labels, params.voxel_size)
    sizes = np.bincount(labels) if len(labels) else np.zeros(0, np.int64)
    order = np.argsort(labels, kind="stable")
    return fine, [c for c in np.split(order, np.cumsum(sizes)[:-1]) if len(c) >= params.min_points]


def _coarse(params: SegmentationParams) -> SegmentationParams:
    """The plane band and cluster distance for the tabletop mode's coarse grid (``support_voxel_size``)."""
    return replace(params, ransac_distance=max(params.ransac_distance, 0.6 * params.support_voxel_size),
                   cluster_eps=max(params.cluster_eps, 2.5 * params.support_voxel_size))


class _NoSupport(CloudError):
    """The tabletop mode found no table top in the frame."""


_NO_TABLE = "no table top found (a horizontal plane of at least 0.1 m² at least 0.3 m above the floor)"


def _off_support(prepared: PreparedCloud, params: SegmentationParams,
                 rng: np.random.Generator) -> tuple[SegmentationParams, _Parts]:
    """A tabletop frame without a table top, segmented as the objects mode would on the coarse cloud the table was
    searched on (the floor and walls as thin boxes, what stands on the floor clustered on distance alone): the
    parameters used and the parts. The coarse cloud is a pixel sample of an organised cloud, and its band is
    narrower than two of its cells, so the slice test of :func:`_supports` does not apply."""
    objects = replace(_coarse(params), mode="objects", voxel_size=params.support_voxel_size, color_threshold=0.0,
                      split_concave=False)
    points = prepared.cloud.points
    return objects, _segment_objects(prepared.cloud, objects, rng, _plane_band(points, objects, prepared.sensor),
                                     prepared.sensor, on_voxel_grid=False)


def _segment_tabletop(prepared: PreparedCloud, params: SegmentationParams, rng: np.random.Generator,
                      previous: Array | None = None) -> tuple[Cloud, _Parts, Supports, Array]:
    """Find the table top on the coarse cloud (or keep the ``previous`` frame's, when it still fits), re-sample
    its surroundings finely, cluster what stands on it; the last item returned is the top's refined plane."""
    coarse = prepared.cloud
    table_params = _coarse(params)
    table = None if previous is None else _tracked_support(coarse.points, table_params, previous, min_height=0.3,
                                                           min_area=0.1)
    if table is None:
        supports, _ = _supports(coarse.points, table_params, np.arange(len(coarse)), rng, min_height=0.3, min_area=0.1,
                                max_planes=4)
        if not supports:
            raise _NoSupport(f"{coarse.source}: {_NO_TABLE}; is the table in view, and the cloud levelled (z up, floor "
                             "at z = 0)?")
        table = max(supports, key=lambda s: _polygon_area(s.polygon))
    # The full-resolution points stay in input coordinates (planes are carried over to them), and only the table's
    # surroundings are levelled; rows are gathered by np.take (fancy indexing is 3x slower on a frame).
    normal, offset = prepared.raw_plane(table.normal, table.offset)
    h = prepared.raw.points @ normal + offset
    near = np.flatnonzero((h > -2 * table_params.ransac_distance) & (h < 0.5))  # over the top, by the coarse plane
    raw = np.take(prepared.raw.points, near, axis=0)
    x, y = [raw @ prepared.transform[k, :3] + prepared.transform[k, 3] for k in range(2)]
    inside = np.flatnonzero(_inside(x, y, table.polygon, margin=params.cluster_eps))
    near, raw, h = near[inside], np.take(raw, inside, axis=0), h[near[inside]]
    band = np.flatnonzero(np.abs(h) < 2 * table_params.ransac_distance)
    if len(band) >= 10:  # refine the top's plane on the full-resolution points (a regular sample: sub-mm already)
        sample = band[::max(1, len(band) // _REFIT_POINTS)]
        p_band = apply_transform(np.take(raw, sample, axis=0), prepared.transform)
        n, d = fit_plane(p_band)
        n, d = (n, d) if n[2] > 0 else (-n, -d)
        table = _Support(float(np.median(p_band[:, 2])), table.polygon, table.index, n, d)
        normal, offset = prepared.raw_plane(table.normal, table.offset)
        h = raw @ normal + offset
    above = near[(h > params.ransac_distance) & (h < 0.5)]
    if prepared.pixel is not None:  # an organised cloud: neighbours along the image
        fine, clusters = _image_clusters(prepared, above, params)
    else:
        fine = voxel_down_sample(prepared.levelled(above), params.voxel_size, params.outlier_neighbours, params.outlier_std) \
            if len(above) else Cloud(np.zeros((0, 3)), None, None, coarse.source)
        clusters = _clusters(fine, np.arange(len(fine)), params)
    parts = _Parts.empty()
    for cluster in clusters:
        centre, axes, ext = _upright_box(fine.points[cluster], table.height)
        parts.add(centre, axes, ext, cluster)
    centre = np.array([*table.polygon.mean(axis=0), table.height])
    return fine, parts, Supports(centre[None, :], table.polygon[None, :, :]), np.array([*table.normal, table.offset])


def _plane_band(points: Array, params: SegmentationParams, sensor: Array | None) -> Array:
    """Each point's plane inlier distance: ``params.ransac_distance``, widened to three standard deviations of the
    sensor's depth noise at the point's distance (a wall 5 m from a Kinect is a slab of several centimetres, and
    its quantised depth steps would otherwise come out as parallel walls)."""
    if sensor is None:
        return np.full(len(points), params.ransac_distance)
    return np.maximum(params.ransac_distance, 3.0 * depth_sigma(np.linalg.norm(points - sensor, axis=1), params.depth_noise))


def _resolvable(parts: _Parts, params: SegmentationParams, sensor: Array | None, *,
                keep_small: bool) -> tuple[_Parts, NDArray[np.bool_], int, int]:
    """The parts a person would call objects or surfaces: (kept parts, which of them are smaller than the domain's
    smallest object, fragments dropped, small parts dropped).

    A part's size is a box's largest extent or the square root of a patch's area. Below three standard deviations
    of the sensor's depth noise at its distance it is noise (texture and edge artefacts, mixed pixels at depth
    jumps) and always dropped. Between that and the domain's smallest object (``params.min_size``) it is something
    the sensor resolves but the domain has no class for: kept and flagged with ``keep_small`` (so that recognition
    reports it as unknown rather than drop it silently), dropped otherwise (training data, the world model)."""
    if not parts.index:
        return parts, np.zeros(0, bool), 0, 0
    size = np.array([np.sqrt(a) if patch else float(np.max(e))
                     for e, a, patch in zip(parts.extents, parts.area, parts.is_patch)])
    if sensor is not None:
        distance = np.linalg.norm(np.array(parts.centre) - sensor, axis=1)
        noise = 3.0 * depth_sigma(distance, params.depth_noise)
    else:
        noise = np.full(len(size), 3.0 * params.depth_noise[0])
    resolved = size >= noise
    small = resolved & (size < params.min_size)
    keep = resolved & (keep_small | ~small)
    dropped_small = int((small & ~keep).sum())
    if keep.all():
        return parts, small, 0, 0
    kept = _Parts.empty()
    for i in np.flatnonzero(keep):
        kept.add(parts.centre[i], parts.axes[i], parts.extents[i], parts.index[i], patch=parts.is_patch[i],
                 area=parts.area[i], polygon=parts.polygon[i])
    return kept, small[keep], int((~resolved).sum()), dropped_small


# ---------------------------------------------------------------- public entry points
def segment_prepared(prepared: PreparedCloud, params: SegmentationParams, *, measured: dict[str, str] | None = None,
                     scene_id: str = "scene-0", class_names: tuple[str, ...] = (), random_state: RandomState = 0,
                     started: float | None = None, keep_small: bool = False,
                     previous_support: Array | None = None) -> Segmentation:
    """Segment a cloud that :func:`prepare` has cleaned and levelled (see :func:`segment`)."""
    started = time.perf_counter() if started is None else started
    if previous_support is not None:
        previous_support = np.asarray(previous_support, dtype=float)
        if previous_support.shape != (4,) or not np.isfinite(previous_support).all():
            raise ValueError(f"previous_support must be a plane's four finite numbers (a, b, c, d), the previous frame's "
                             f"Segmentation.support_plane; got shape {previous_support.shape}")
    measured = measured or {}
    rng = check_random_state(random_state)
    cloud = prepared.cloud
    points = cloud.points
    support, support_plane = Supports.none(1), None
    used, off_support, notes = params, False, prepared.notes
    if params.mode == "patches":
        parts = _segment_patches(points, params, rng, _plane_band(points, params, prepared.sensor))
    elif params.mode == "objects":
        parts = _segment_objects(cloud, params, rng, _plane_band(points, params, prepared.sensor), prepared.sensor)
    else:
        try:
            cloud, parts, support, support_plane = _segment_tabletop(prepared, params, rng, previous_support)
        except _NoSupport:
            if not keep_small:  # training data and the world model: the frame has nothing of the domain
                raise
            used, parts = _off_support(prepared, params, rng)
            off_support = True
            notes += (f"{_NO_TABLE}: what stands on the floor is segmented as objects and flagged as not on the "
                      "domain's support (recognition calls it unknown)",)
        points = cloud.points
    parts, small, noise, dropped_small = _resolvable(parts, params, prepared.sensor, keep_small=keep_small)
    if noise:
        notes += (f"dropped {noise} fragments smaller than three times the sensor's depth noise at their distance",)
    if dropped_small:
        notes += (f"dropped {dropped_small} parts smaller than the domain's smallest object ({100 * params.min_size:.1f} cm)",)
    if small.any():
        notes += (f"{int(small.sum())} parts are smaller than the domain's smallest object ({100 * params.min_size:.1f} cm): "
                  "kept, flagged as undersized",)
    n = len(parts.index)
    segment_of = np.full(len(points), -1, dtype=np.int64)
    for i, idx in enumerate(parts.index):
        segment_of[idx] = i
    if n:
        prims = Primitives(np.array(parts.centre), np.array(parts.axes), np.array(parts.extents),
                           np.array(parts.is_patch), np.array(parts.area, dtype=float))
    else:
        prims = Primitives(np.zeros((0, 3)), np.zeros((0, 3, 3)), np.zeros((0, 3)), np.zeros(0, bool), np.zeros(0))
    values = {}
    for name, quantity in measured.items():
        fn = MEASUREMENTS.get(quantity)
        values[name] = np.array([fn(cloud, idx, used) for idx in parts.index]) if fn else np.full(n, np.nan)
    scene = SceneBatch.one_scene(scene_id=scene_id, primitives=prims, object_ids=[f"seg-{i}" for i in range(n)],
                                 measured=values, supports=support, class_names=tuple(class_names),
                                 metadata={"source": cloud.source, "segmentation": params.mode},
                                 undersized=small if small.any() else None,
                                 off_support=np.ones(n, bool) if off_support and n else None)
    return Segmentation(scene, cloud, segment_of, prepared.transform, notes, time.perf_counter() - started,
                        tuple(parts.polygon), _truncated(cloud.points, segment_of, n, prepared.edge, used),
                        prepared.reference, support_plane)


def _truncated(points: Array, segment_of: NDArray[np.int64], n: int, edge: Array | None,
               params: SegmentationParams) -> NDArray[np.bool_]:
    """Segments with a point within two grid cells of the image border's points."""
    out = np.zeros(n, bool)
    if edge is None or not n or not len(points):
        return out
    tree = cKDTree(points, balanced_tree=False, compact_nodes=False)  # built in half the time, for one query
    distance, nearest = tree.query(edge, distance_upper_bound=2 * params.voxel_size)
    hit = segment_of[nearest[np.isfinite(distance)]]
    out[hit[hit >= 0]] = True
    return out


def segment(cloud: Cloud, params: SegmentationParams, *, transform: Array | None = None,
            measured: dict[str, str] | None = None, scene_id: str = "scene-0", class_names: tuple[str, ...] = (),
            random_state: RandomState = 0, keep_small: bool = False,
            previous_support: Array | None = None) -> Segmentation:
    """Segment a point cloud into the primitives of ``params.mode``.

    Parameters
    ----------
    cloud : Cloud
    params : SegmentationParams
        See :func:`default_params` for the per-domain defaults.
    transform : ndarray of shape (4, 4), optional
        Sensor-to-world transform; when given the floor is not searched for. The cloud is then in the sensor's
        frame, and the sensor at the transform's origin: its depth noise and, with ``split_concave``, which side of a
        surface faces it are taken from there (world points with an identity transform put the sensor at the
        world's origin; give a rendered frame as :meth:`RenderedFrame.sensor_view` does).
    measured : dict of str to str, optional
        Measured features to compute per segment: feature name -> quantity (the property's local name,
        ``hasPlanarity`` or ``hasColorVariation``, see :data:`MEASUREMENTS`); unknown quantities give NaN.
    random_state : int, Generator or None, default=0
        RANSAC's sampling.
    keep_small : bool, default=False
        Keep parts that the sensor resolves but that are smaller than the domain's smallest object
        (``params.min_size``), flagged in ``Segmentation.undersized``, instead of dropping them: what recognition
        reports as unknown. Fragments below the sensor's noise are dropped either way. In the tabletop mode, a frame
        with no table top in view then gives what stands on the floor, flagged in ``Segmentation.off_support``,
        instead of raising.
    previous_support : ndarray of shape (4,), optional
        Tabletop mode, a frame of a sequence (a robot's camera with its pose from tf, or frames each levelled on
        the floor, which keep a table at its height): the previous frame's ``Segmentation.support_plane``. When the plane still fits this frame's points (refitted
        on its inliers, still horizontal, a top of at least 0.1 m²) the table top is taken from it instead of
        searched for by RANSAC (about 10 ms, a sixth of a 640x480 frame's segmentation); otherwise it is searched
        for as without it. A table does not move, so neither does its plane in the world frame. The outline is
        fitted on the tracked plane's inliers, so an object at the top's edge may keep a few points more or less.

    Raises
    ------
    CloudError
        See :func:`prepare`; also when the tabletop mode finds no table (without ``keep_small``).
    ValueError
        ``previous_support`` is not four finite numbers.
    """
    started = time.perf_counter()
    rng = check_random_state(random_state)
    coarse = params.support_voxel_size if params.mode == "tabletop" else None
    prepared = prepare(cloud, params, transform=transform, random_state=rng, voxel_size=coarse)
    return segment_prepared(prepared, params, measured=measured, scene_id=scene_id, class_names=class_names,
                            random_state=rng, started=started, keep_small=keep_small,
                            previous_support=previous_support)
