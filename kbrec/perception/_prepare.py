"""Before segmentation: drop invalid points, check the scale, thin huge clouds, down-sample, remove outliers, and
level the cloud on its floor (z up, floor at z = 0)."""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from kbrec._random import RandomState, check_random_state
from kbrec.perception._cloud import Cloud, CloudError
from kbrec.perception._params import SegmentationParams

__all__ = ["PreparedCloud", "prepare", "voxel_down_sample", "fit_plane", "ransac_plane", "find_floor", "level_transform", "apply_transform", "CloudWarning"]

Array = NDArray[np.float64]
_STRAY = 1e4  # metres beyond the cloud's 1-99 % range: a point that far out is a stray return


class CloudWarning(UserWarning):
    """A cloud was usable only after a correction (thinned, points dropped); the message says what was done."""


@dataclass(frozen=True)
class PreparedCloud:
    """A down-sampled, levelled cloud and how it was obtained.

    Attributes
    ----------
    cloud : Cloud
        Down-sampled points in the world frame: z up, floor at z = 0 (when levelled).
    full : Cloud
        The cleaned input at full resolution in the same frame (the tabletop mode re-samples the table's
        surroundings from it at a finer grid).
    transform : ndarray of shape (4, 4)
        Applied to the (scaled) input points.
    floor : tuple of (normal, offset) or None
        The floor plane found, in input coordinates.
    notes : tuple of str
        What was corrected, for the report.
    """

    cloud: Cloud
    full: Cloud
    transform: Array
    floor: tuple[Array, float] | None
    notes: tuple[str, ...]


def apply_transform(points: Array, transform: Array) -> Array:
    return points @ transform[:3, :3].T + transform[:3, 3]


def _rotation_between(a: Array, b: Array) -> Array:
    """The smallest rotation taking unit vector a to unit vector b (Rodrigues)."""
    v = np.cross(a, b)
    c = float(np.dot(a, b))
    if np.linalg.norm(v) < 1e-12:
        if c > 0:
            return np.eye(3)
        axis = np.cross(a, [1.0, 0.0, 0.0])
        if np.linalg.norm(axis) < 1e-6:
            axis = np.cross(a, [0.0, 1.0, 0.0])
        axis /= np.linalg.norm(axis)
        return 2 * np.outer(axis, axis) - np.eye(3)
    vx = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + vx + vx @ vx / (1 + c)


def fit_plane(points: Array) -> tuple[Array, float]:
    """Least-squares plane through points (RANSAC's three-point model refined on its inliers): (unit n, d), n·p + d = 0."""
    centre = points.mean(axis=0)
    _, _, vt = np.linalg.svd(points - centre, full_matrices=False)
    n = vt[2]
    return n, float(-n @ centre)


def ransac_plane(points: Array, distance: float, iterations: int, rng: np.random.Generator, *,
                 min_normal_z: float | None = None, sample_size: int = 2500) -> tuple[Array, float, NDArray[np.bool_]] | None:
    """The plane with the most points within ``distance``: (unit normal, d, inlier mask over ``points``) or None.

    Vectorised RANSAC: ``iterations`` candidate planes through a random point and two of its 24 nearest neighbours
    (local triples are far likelier to lie on one surface), scored at once on a subsample of ``sample_size``
    points, the best refined by least squares on all its inliers (twice). ``min_normal_z`` keeps only planes
    with |n_z| at least that (horizontal surfaces). Deterministic for a given ``rng``.
    """
    n_points = len(points)
    if n_points < 3:
        return None
    sub = points if n_points <= sample_size else points[rng.choice(n_points, sample_size, replace=False)]
    k = min(24, len(sub) - 1)
    _, neighbours = cKDTree(sub).query(sub, k=k + 1)
    first = rng.integers(0, len(sub), iterations)
    pick = rng.integers(1, k + 1, (iterations, 2))
    a, b, c = sub[first], sub[neighbours[first, pick[:, 0]]], sub[neighbours[first, pick[:, 1]]]
    normal = np.cross(b - a, c - a)
    length = np.linalg.norm(normal, axis=1)
    ok = length > 1e-12
    normal, a = normal[ok] / length[ok, None], a[ok]
    if min_normal_z is not None:
        keep = np.abs(normal[:, 2]) >= min_normal_z
        normal, a = normal[keep], a[keep]
    if not len(normal):
        return None
    offset = -np.einsum("ij,ij->i", normal, a)
    score = (np.abs(sub @ normal.T + offset) < distance).sum(axis=0)
    best = int(np.argmax(score))
    n, d = normal[best], float(offset[best])
    for _ in range(2):
        inliers = np.abs(points @ n + d) < distance
        if inliers.sum() < 3:
            return None
        n, d = fit_plane(points[inliers])
        if min_normal_z is not None and abs(n[2]) < min_normal_z:
            return None
    return n, d, np.abs(points @ n + d) < distance


def find_floor(points: Array, params: SegmentationParams, *, random_state: RandomState = 0) -> tuple[Array, float] | None:
    """The floor: of the large planes whose normal is within 25 degrees of ``params.up``, the lowest one with
    (almost) nothing below it. Returns (unit normal pointing up, offset d with n·p + d = 0) or None."""
    rng = check_random_state(random_state)
    sample = points if len(points) <= 30_000 else points[rng.choice(len(points), 30_000, replace=False)]
    up = np.asarray(params.up, float) / np.linalg.norm(params.up)
    distance = max(params.ransac_distance, 0.015)  # the floor is far from the sensor, where depth noise is large
    remaining = np.arange(len(sample))
    best: tuple[Array, float] | None = None
    best_height = np.inf
    for _ in range(6):
        if len(remaining) < max(50, 0.02 * len(sample)):
            break
        found = ransac_plane(sample[remaining], distance, params.ransac_iterations, rng)
        if found is None or found[2].sum() < max(50, 0.02 * len(sample)):
            break
        n, d, inliers = found
        if np.dot(n, up) < 0:
            n, d = -n, -d
        if np.dot(n, up) >= np.cos(np.radians(25)):
            height = sample @ n + d
            below = np.mean(height < -3 * distance)
            plane_height = -d  # height of the plane along n, relative to the origin
            if below < 0.02 and plane_height < best_height:
                best, best_height = (n, d), plane_height
        remaining = remaining[~inliers]
    return best


def level_transform(normal: Array, offset: float) -> Array:
    """The 4x4 transform taking the plane n·p + d = 0 to z = 0 with n to +z (no turn about z beyond that)."""
    t = np.eye(4)
    t[:3, :3] = _rotation_between(normal, np.array([0.0, 0.0, 1.0]))
    t[2, 3] = offset
    return t


def voxel_down_sample(cloud: Cloud, voxel_size: float, outlier_neighbours: int = 0, outlier_std: float = 2.5, *,
                      truth: bool = True) -> Cloud:
    """Down-sample with open3d (points and colours averaged per voxel), optionally remove statistical outliers, and
    carry ground truth over from each kept point's nearest input point."""
    pc = cloud.to_open3d()
    down = pc.voxel_down_sample(voxel_size)
    if outlier_neighbours > 0 and len(down.points) > outlier_neighbours:
        down, _ = down.remove_statistical_outlier(outlier_neighbours, outlier_std)
    points = np.asarray(down.points).copy()
    colors = np.asarray(down.colors).copy() if down.has_colors() else None
    labels = None
    if truth and cloud.truth is not None and len(points):
        _, nearest = cKDTree(cloud.points).query(points, workers=-1)
        labels = cloud.truth[nearest]
    return Cloud(points, colors, labels, cloud.source)


def _checked(cloud: Cloud) -> Cloud:
    """The cloud with float points (n, 3), float colours (n, 3) or None and integer truth (n,) or None."""
    src = cloud.source
    try:
        pts = np.asarray(cloud.points, dtype=np.float64)
        colors = None if cloud.colors is None else np.asarray(cloud.colors, dtype=np.float64)
        truth = None if cloud.truth is None else np.asarray(cloud.truth)
    except (TypeError, ValueError) as exc:
        raise CloudError(f"{src}: points and colours must be arrays of numbers ({exc})") from None
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise CloudError(f"{src}: points must have shape (n, 3); got {pts.shape}")
    if colors is not None and colors.shape != pts.shape:
        raise CloudError(f"{src}: colours must have shape {pts.shape}, one RGB triple per point; got {colors.shape}")
    if truth is not None and (truth.shape != (len(pts),) or truth.dtype.kind not in "iu"):
        raise CloudError(f"{src}: truth must hold one integer object index per point, shape ({len(pts)},); got "
                         f"{truth.dtype} of shape {truth.shape}")
    return Cloud(pts, colors, None if truth is None else truth.astype(np.int64), src)


def prepare(cloud: Cloud, params: SegmentationParams, *, transform: Array | None = None,
            random_state: RandomState = 0, voxel_size: float | None = None) -> PreparedCloud:
    """Clean, check, down-sample and level ``cloud``; a ``voxel_size`` other than ``params.voxel_size`` asks for a coarse
    pass (no outlier removal, no ground truth on the down-sampled points).

    Raises
    ------
    CloudError
        Empty cloud, no finite point, implausible scale (e.g. millimetres), no floor when ``level="floor"``.
    """
    src = cloud.source
    notes: list[str] = []
    cloud = _checked(cloud)
    pts = cloud.points
    if len(cloud) == 0:
        raise CloudError(f"{src}: the point cloud is empty; nothing to segment")
    finite = np.isfinite(pts).all(axis=1)
    if cloud.colors is not None:
        finite &= np.isfinite(cloud.colors).all(axis=1)
    if not finite.any():
        raise CloudError(f"{src}: all {len(pts)} points are NaN or infinite; check the sensor driver's invalid-depth value")
    if not finite.all():
        notes.append(f"dropped {int((~finite).sum())} of {len(pts)} points with NaN or infinite coordinates")
        cloud = cloud.take(finite)
        pts = pts[finite]
    if params.scale != 1.0:
        pts = pts * params.scale
    lo, hi = np.percentile(pts, [1, 99], axis=0)
    span = float(np.max(hi - lo))
    if span > 200.0:
        raise CloudError(f"{src}: the cloud spans {span:.0f} units, implausible for a robot's view in metres. In "
                         f"centimetres it would span {span / 100:.3g} m (pass scale=0.01, --scale 0.01), in millimetres "
                         f"{span / 1000:.3g} m (scale=0.001, --scale 0.001)")
    if span < 0.02:
        raise CloudError(f"{src}: the cloud spans only {span:.4f} units; if it is in metres it is too small to segment, "
                         "otherwise give its scale (--scale)")
    stray = ((pts < lo - _STRAY) | (pts > hi + _STRAY)).any(axis=1)
    if stray.any():  # a few wild returns (beyond the 1-99 % range): no view reaches them, and voxel grids overflow
        notes.append(f"dropped {int(stray.sum())} of {len(pts)} points more than {_STRAY:.0f} m beyond the rest of the cloud")
        cloud, pts = cloud.take(~stray), pts[~stray]
    rng = check_random_state(random_state)
    if len(pts) > params.max_points:
        keep = np.sort(rng.choice(len(pts), params.max_points, replace=False))
        msg = f"{src}: {len(pts)} points is more than max_points={params.max_points}; randomly thinned to {params.max_points}"
        warnings.warn(CloudWarning(msg), stacklevel=3)
        notes.append(msg)
        cloud, pts = cloud.take(keep), pts[keep]
    cloud = Cloud(pts, cloud.colors, cloud.truth, src)
    if voxel_size is None:
        down = voxel_down_sample(cloud, params.voxel_size, params.outlier_neighbours, params.outlier_std)
    else:  # a coarse pass to find the floor and supports: no outlier removal, no ground truth needed
        down = voxel_down_sample(cloud, voxel_size, truth=False)
    points, colors, truth = down.points, down.colors, down.truth
    if len(points) < params.min_points:
        raise CloudError(f"{src}: only {len(points)} points remain after {voxel_size or params.voxel_size} m down-sampling; "
                         "the cloud is too sparse or too small (lower voxel_size)")
    floor = None
    if transform is not None:
        t = np.asarray(transform, float)
        if t.shape != (4, 4) or not np.isfinite(t).all():
            raise CloudError(f"{src}: the transform must be a finite 4x4 matrix; got shape {t.shape}")
    elif params.level == "floor":
        floor = find_floor(points, params, random_state=rng)
        if floor is None:
            raise CloudError(f"{src}: no floor plane found (a large plane near the up direction {params.up} with nothing "
                             "below it); give the sensor-to-world transform (--transform), the right up direction "
                             "(--up 0 -1 0 for a camera-frame cloud) or level='none' (--no-level) for a levelled cloud")
        t = level_transform(*floor)
    else:
        t = np.eye(4)
    if not np.allclose(t, np.eye(4)):
        points, pts = apply_transform(points, t), apply_transform(pts, t)
    full = Cloud(pts, cloud.colors, cloud.truth, src)
    return PreparedCloud(Cloud(points, colors, truth, src), full, t, floor, tuple(notes))
