"""Per-segment descriptors for the local recogniser: open3d FPFH histograms pooled over each segment's points, and
shape statistics of its points and primitive. Context-free by construction: nothing here looks at other segments.
"""

from __future__ import annotations

import numpy as np
import open3d as o3d
from numpy.typing import NDArray

from kbrec.features import GraphFeatures
from kbrec.geometry import horizontal_extents
from kbrec.perception._segment import Segmentation

__all__ = ["DESCRIPTOR_NAMES", "describe_segments", "descriptor_graphs"]

_FPFH_BINS = 33
_SHAPE_NAMES = ("length", "width", "height", "log_volume", "linearity", "planarity", "scattering", "verticality",
                "top_above_support", "fill_ratio")
DESCRIPTOR_NAMES: tuple[str, ...] = (
    tuple(f"fpfh_mean_{i:02d}" for i in range(_FPFH_BINS)) + tuple(f"fpfh_std_{i:02d}" for i in range(_FPFH_BINS))
    + tuple(f"shape_{n}" for n in _SHAPE_NAMES))
"""Column names of the descriptor matrix: FPFH mean and spread (33 bins each), then shape statistics."""


def _grid_subsample(points: NDArray[np.float64], cell: float) -> NDArray[np.intp]:
    """Indices of one point per occupied grid cell (the first in input order)."""
    ijk = np.floor(points / cell).astype(np.int64)
    ijk -= ijk.min(axis=0)
    dims = ijk.max(axis=0) + 1
    key = (ijk[:, 0] * dims[1] + ijk[:, 1]) * dims[2] + ijk[:, 2]
    _, first = np.unique(key, return_index=True)
    return np.sort(first)


def _fpfh(points: NDArray[np.float64], voxel: float, viewpoint: NDArray[np.float64] | None) -> NDArray[np.float64]:
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    pc.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=3 * voxel, max_nn=20))
    if viewpoint is not None:
        pc.orient_normals_towards_camera_location(viewpoint)
    else:
        pc.orient_normals_to_align_with_direction(np.array([0.0, 0.0, 1.0]))
    f = o3d.pipelines.registration.compute_fpfh_feature(pc, o3d.geometry.KDTreeSearchParamHybrid(radius=5 * voxel, max_nn=40))
    return np.asarray(f.data).T / 100.0  # open3d's bins sum to 300 (three 11-bin angle histograms in percent)


def describe_segments(segmentation: Segmentation, *, voxel_size: float,
                      viewpoint: tuple[float, float, float] | None = None) -> NDArray[np.float64]:
    """The descriptor matrix, shape (n_segments, len(DESCRIPTOR_NAMES)), columns as in :data:`DESCRIPTOR_NAMES`.

    ``voxel_size`` is the segmentation's grid; FPFH runs on a grid twice as coarse (normals over 3, histograms over
    5 segmentation voxels), which keeps a frame's descriptors at a few tens of milliseconds. ``viewpoint`` (the
    camera position) orients normals towards the sensor, otherwise upwards.
    """
    n = segmentation.n_segments
    out = np.full((n, len(DESCRIPTOR_NAMES)), np.nan)
    if n == 0:
        return out
    owner = segmentation.segment_of
    used = owner >= 0
    pts = segmentation.cloud.points[used]
    seg = owner[used]
    coarse = _grid_subsample(pts, 2 * voxel_size)
    fpfh = _fpfh(pts[coarse], 2 * voxel_size, None if viewpoint is None else np.asarray(viewpoint, float))
    fseg = seg[coarse]
    fcount = np.maximum(np.bincount(fseg, minlength=n).astype(float), 1)[:, None]
    mean = np.stack([np.bincount(fseg, fpfh[:, b], minlength=n) for b in range(_FPFH_BINS)], axis=1) / fcount
    sq = np.stack([np.bincount(fseg, fpfh[:, b] ** 2, minlength=n) for b in range(_FPFH_BINS)], axis=1) / fcount
    std = np.sqrt(np.maximum(sq - mean**2, 0.0))
    counts = np.bincount(seg, minlength=n).astype(float)
    out[:, :_FPFH_BINS], out[:, _FPFH_BINS:2 * _FPFH_BINS] = mean, std

    prims = segmentation.scene.primitives
    length, width, height = horizontal_extents(prims)
    support = segmentation.scene.supports.centre[0, 2]
    shape = np.full((n, len(_SHAPE_NAMES)), np.nan)
    shape[:, 0], shape[:, 1], shape[:, 2] = length, width, height
    shape[:, 3] = np.log(np.maximum(length * width * np.maximum(height, voxel_size), 1e-9))
    order = np.argsort(seg, kind="stable")
    starts = np.concatenate([[0], np.cumsum(counts.astype(int))])
    sorted_pts = pts[order]
    for i in range(n):
        p = sorted_pts[starts[i]:starts[i + 1]]
        if len(p) < 4:
            continue
        w, v = np.linalg.eigh(np.cov(p.T))
        l3, l2, l1 = np.maximum(w, 0.0)  # ascending
        if l1 <= 0:
            continue
        shape[i, 4], shape[i, 5], shape[i, 6] = (l1 - l2) / l1, (l2 - l3) / l1, l3 / l1
        shape[i, 7] = abs(v[2, 0])  # |z| of the smallest-variance direction: 1 for a horizontal surface
    top = prims.centroid[:, 2] + height / 2
    shape[:, 8] = top - support if np.isfinite(support) else top
    footprint = np.maximum(length * width, voxel_size**2)
    shape[:, 9] = np.minimum(counts * voxel_size**2 / footprint, 5.0)
    out[:, 2 * _FPFH_BINS:] = shape
    return out


def descriptor_graphs(descriptors: NDArray[np.float64], labels: NDArray[np.int64] | None = None, *,
                      class_names: tuple[str, ...] = (), node_ptr: NDArray[np.int64] | None = None) -> GraphFeatures:
    """Descriptors as GraphFeatures without edges: the input of the local point recogniser (the recogniser contract)."""
    x = np.asarray(descriptors, dtype=np.float64)
    n = len(x)
    return GraphFeatures(
        x, np.zeros((0, 2), np.int64), np.zeros((0, 0)),
        np.array([0, n], np.int64) if node_ptr is None else np.asarray(node_ptr, np.int64),
        np.full(n, -1, np.int64) if labels is None else np.asarray(labels, np.int64), None,
        DESCRIPTOR_NAMES, (), tuple(class_names))
