"""Before segmentation: drop invalid points, check the scale, thin huge clouds, down-sample, remove outliers, and
level the cloud on its floor (z up, floor at z = 0)."""

from __future__ import annotations

import warnings
from dataclasses import dataclass, replace
from typing import Literal

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from kbrec._random import RandomState, check_random_state
from kbrec.perception._cloud import Cloud, CloudError
from kbrec.perception._params import SegmentationParams

__all__ = ["PreparedCloud", "ReferencePlane", "prepare", "voxel_down_sample", "fit_plane", "ransac_plane", "find_floor",
           "find_reference", "level_transform", "apply_transform", "CloudWarning"]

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
    raw : Cloud
        The cleaned input at full resolution, in the input's (scaled) coordinates: ``transform`` takes it to the
        world frame (see :meth:`levelled`). The tabletop mode re-samples the table's surroundings from it at a finer
        grid; it is left untransformed because only those surroundings need levelling (a tenth of a frame's time).
        (Before 2026-12-20 this was ``full``, levelled.)
    transform : ndarray of shape (4, 4)
        Applied to the (scaled) input points.
    reference : ReferencePlane or None
        The plane the cloud was levelled on (None with a given transform or no levelling).
    notes : tuple of str
        What was corrected and which plane was used, for the report.
    sensor : ndarray of shape (3,) or None
        The sensor's position in the world frame: the input's origin, for a cloud in the sensor's frame (None for
        a cloud declared levelled already, whose sensor position is unknown).
    edge : ndarray of shape (m, 3) or None
        For an organised cloud, the world points of the image's border (each row's and column's outermost valid
        pixels): a segment touching them is cut by the field of view.
    pixel : ndarray of int, shape (len(raw),) or None
        For an organised cloud, the pixel (row-major) of each point of ``raw``: which points are image neighbours.
    width : int
        The organised cloud's image width (0 for an unorganised one).
    """

    cloud: Cloud
    raw: Cloud
    transform: Array
    reference: ReferencePlane | None
    notes: tuple[str, ...]
    sensor: Array | None = None
    edge: Array | None = None
    pixel: NDArray[np.intp] | None = None
    width: int = 0

    def levelled(self, index: NDArray[np.intp]) -> Cloud:
        """The full-resolution points at ``index`` in the world frame."""
        part = self.raw.take(index)
        return Cloud(apply_transform(part.points, self.transform), part.colors, part.truth, part.source)

    def raw_plane(self, normal: Array, offset: float) -> tuple[Array, float]:
        """A world plane n·p + d = 0 as a plane over :attr:`raw`'s input coordinates."""
        rotation, shift = self.transform[:3, :3], self.transform[:3, 3]
        return rotation.T @ normal, float(normal @ shift + offset)

    @property
    def floor(self) -> tuple[Array, float] | None:
        """The floor plane (normal, offset) in input coordinates, when the cloud was levelled on it."""
        ref = self.reference
        return (ref.normal, ref.offset) if ref is not None and ref.kind == "floor" else None


def apply_transform(points: Array, transform: Array) -> Array:
    out = points @ np.ascontiguousarray(transform[:3, :3].T)  # a transposed view takes BLAS's slow path: 3x slower
    out += transform[:3, 3]  # in place: a second (n, 3) array costs as much as the product on a full frame
    return out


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
    """Least-squares plane through points (RANSAC's three-point model refined on its inliers): (unit n, d), n·p + d = 0.

    The normal is the scatter matrix's least eigenvector, the scatter from the points' sums and products (two BLAS
    passes over the points: a tenth of an SVD of the centred points on a table's 100,000 points). sum(p p^T) -
    n c c^T cancels digits as the centre's distance grows against the points' spread (about 8 of 16 digits for a
    plane a few metres across, a few metres away); beyond a hundred spreads the points are centred first."""
    count = len(points)
    total = np.ones(count) @ points
    centre = total / count
    scatter = points.T @ points - np.outer(total, centre)
    if centre @ centre > 1e4 * max(np.trace(scatter) / count, 1e-300):  # far from the origin: centre, then multiply
        centred = points - centre
        scatter = centred.T @ centred
    _, vectors = np.linalg.eigh(scatter)
    n = vectors[:, 0]
    return n, float(-n @ centre)


def ransac_plane(points: Array, distance: float | Array, iterations: int, rng: np.random.Generator, *,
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
    band = np.broadcast_to(np.asarray(distance, dtype=np.float64), (n_points,))
    if n_points <= sample_size:
        sub, sub_band = points, band
    else:
        pick_sub = rng.choice(n_points, sample_size, replace=False)
        sub, sub_band = points[pick_sub], band[pick_sub]
    k = min(24, len(sub) - 1)
    first = rng.integers(0, len(sub), iterations)
    pick = rng.integers(1, k + 1, (iterations, 2))
    _, neighbours = cKDTree(sub).query(sub[first], k=k + 1)  # only the seeds' neighbours are needed
    rows = np.arange(iterations)
    a, b, c = sub[first], sub[neighbours[rows, pick[:, 0]]], sub[neighbours[rows, pick[:, 1]]]
    normal = _cross(b - a, c - a)
    length = np.linalg.norm(normal, axis=1)
    ok = length > 1e-12
    normal, a = normal[ok] / length[ok, None], a[ok]
    if min_normal_z is not None:
        keep = np.abs(normal[:, 2]) >= min_normal_z
        normal, a = normal[keep], a[keep]
    if not len(normal):
        return None
    offset = -np.einsum("ij,ij->i", normal, a)
    # (points, candidates), in place from here: the largest arrays of a segmentation's RANSAC (the candidates'
    # normals copied first: a transposed view of them is BLAS's slow path, up to 8x slower)
    gap = sub @ np.ascontiguousarray(normal.T)
    gap += offset
    np.abs(gap, out=gap)
    score = (gap < (sub_band[:, None] if np.ndim(distance) else float(distance))).sum(axis=0)
    best = int(np.argmax(score))
    return refit_plane(points, normal[best], float(offset[best]), band, min_normal_z=min_normal_z)


def refit_plane(points: Array, normal: Array, offset: float, distance: float | Array, *,
                min_normal_z: float | None = None, min_inliers: int = 3) -> tuple[Array, float, NDArray[np.bool_]] | None:
    """A candidate plane refined by least squares on its inliers within ``distance``, twice: (unit normal, d,
    inlier mask over ``points``), or None when fewer than ``min_inliers`` points are inliers or the plane tilts
    below ``min_normal_z`` (|n_z|). RANSAC's last step, and how a plane found in an earlier frame is checked."""
    n, d = normal, offset
    for _ in range(2):
        inliers = np.abs(points @ n + d) < distance
        if inliers.sum() < min_inliers:
            return None
        n, d = fit_plane(points[inliers])
        if min_normal_z is not None and abs(n[2]) < min_normal_z:
            return None
    return n, d, np.abs(points @ n + d) < distance


def _cross(u: Array, v: Array) -> Array:
    """Row-wise cross products of (n, 3) arrays, as ``np.cross`` computes them (without its axis handling, which
    costs more than the products for the few hundred rows of a RANSAC round)."""
    return np.stack([u[:, 1] * v[:, 2] - u[:, 2] * v[:, 1], u[:, 2] * v[:, 0] - u[:, 0] * v[:, 2],
                     u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0]], axis=1)


@dataclass(frozen=True, kw_only=True)
class ReferencePlane:
    """The plane a cloud was levelled on, and how well it fits.

    Attributes
    ----------
    kind : {"floor", "support"}
        The floor (z = 0) or the domain's support seen without a floor (z = its typical height).
    normal, offset : ndarray (3,), float
        The plane n·p + d = 0 in input coordinates, n pointing up.
    height : float
        The z the plane has after levelling.
    inliers : int
        Points of the (sub-sampled) cloud within the plane band.
    rms : float
        Root-mean-square distance of those points from the plane, metres.
    tilt : float
        Degrees between the plane's normal and the given rough up direction.
    """

    kind: Literal["floor", "support"]
    normal: Array
    offset: float
    height: float
    inliers: int
    rms: float
    tilt: float

    def describe(self) -> str:
        where = "the floor (z = 0)" if self.kind == "floor" else \
            f"the support, no floor in view (set to its typical height z = {self.height:.2f} m)"
        return (f"levelled on {where}: {self.inliers} points within the plane band, rms {1000 * self.rms:.1f} mm, "
                f"normal {self.tilt:.0f} degrees from the given up direction")

    def transform(self) -> Array:
        """The 4x4 input-to-world transform: this plane to z = ``height``, its normal to +z."""
        t = level_transform(self.normal, self.offset)
        t[2, 3] += self.height
        return t


@dataclass(frozen=True, kw_only=True)
class _Candidate:
    normal: Array   # in the roughly levelled frame
    offset: float
    count: int
    below: float    # share of the cloud more than three band widths below the plane
    height: float   # median z of its inliers in the roughly levelled frame
    rms: float
    extent: tuple[float, float]  # (length, width) of its inliers' bounding rectangle


def _horizontal_planes(q: Array, distance: float, params: SegmentationParams, rng: np.random.Generator) -> list[_Candidate]:
    """Iterative RANSAC over planes within ``params.max_tilt`` of +z in the roughly levelled points ``q``."""
    least = max(50, int(0.02 * len(q)))
    min_z = float(np.cos(np.radians(params.max_tilt)))
    remaining = np.arange(len(q))
    found: list[_Candidate] = []
    for _ in range(8):
        if len(remaining) < least:
            break
        plane = ransac_plane(q[remaining], distance, params.ransac_iterations, rng, min_normal_z=min_z)
        if plane is None or plane[2].sum() < least:
            break
        n, d, inliers = plane
        if n[2] < 0:
            n, d = -n, -d
        members = q[remaining[inliers]]
        residual = members @ n + d
        flat = members - np.outer(residual, n)
        a = np.cross(n, [1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.cross(n, [0.0, 1.0, 0.0])
        a /= np.linalg.norm(a)
        b = np.cross(n, a)
        uv = np.c_[flat @ a, flat @ b]
        lo, hi = np.percentile(uv, [1, 99], axis=0)
        side = np.sort(hi - lo)[::-1]
        found.append(_Candidate(normal=n, offset=d, count=int(inliers.sum()), below=float(np.mean(q @ n + d < -3 * distance)),
                                height=float(np.median(members[:, 2])), rms=float(np.sqrt(np.mean(residual ** 2))),
                                extent=(float(side[0]), float(side[1]))))
        remaining = remaining[~inliers]
    return found


def find_reference(points: Array, params: SegmentationParams, *, random_state: RandomState = 0) -> ReferencePlane | None:
    """The plane to level on, or None.

    The cloud is first turned so that ``params.up`` is +z; of the large planes within ``params.max_tilt`` of
    it, the floor is the lowest with (almost) nothing below it. With ``params.level == "support"`` that plane is
    the support instead when no other horizontal plane stands 0.3 m or more above it and it is no larger than
    the support can be (``params.support_size``): a camera looking down at a table sees no floor, and nothing
    below the table top either. Planes with less than 30 % of the largest such plane's points do not count.
    """
    rng = check_random_state(random_state)
    sample = points if len(points) <= 30_000 else points[rng.choice(len(points), 30_000, replace=False)]
    up = np.asarray(params.up, float) / np.linalg.norm(params.up)
    rough = _rotation_between(up, np.array([0.0, 0.0, 1.0]))
    q = sample @ np.ascontiguousarray(rough.T)
    distance = max(params.ransac_distance, 0.015)  # the floor is far from the sensor, where depth noise is large
    candidates = _horizontal_planes(q, distance, params, rng)
    grounded = [c for c in candidates if c.below < 0.02]
    if not grounded:
        return None
    # of the large ones (a noisy far end of the floor comes out as a second, small plane), the lowest: a wall the
    # camera faces with nothing behind it is within the cone when the camera is pitched, but it rises above the floor
    largest = max(c.count for c in grounded)
    lowest = min((c for c in grounded if c.count >= 0.3 * largest), key=lambda c: c.height)
    kind: Literal["floor", "support"] = "floor"
    if params.level == "support":
        above = any(c.height - lowest.height >= 0.3 for c in candidates if c is not lowest)
        size = params.support_size
        fits = size is None or (lowest.extent[0] <= size[0] and lowest.extent[1] <= size[1])
        if not above and fits:
            kind = "support"
    normal = rough.T @ lowest.normal  # back in input coordinates
    tilt = float(np.degrees(np.arccos(np.clip(normal @ up, -1.0, 1.0))))
    height = 0.0 if kind == "floor" else float(params.support_height)
    return ReferencePlane(kind=kind, normal=normal, offset=lowest.offset, height=height, inliers=lowest.count,
                          rms=lowest.rms, tilt=tilt)


def find_floor(points: Array, params: SegmentationParams, *, random_state: RandomState = 0) -> tuple[Array, float] | None:
    """The floor: of the large planes whose normal is within ``params.max_tilt`` of ``params.up``, the lowest one
    with (almost) nothing below it. Returns (unit normal pointing up, offset d with n·p + d = 0) or None."""
    found = find_reference(points, replace(params, level="floor"), random_state=random_state)
    return None if found is None else (found.normal, found.offset)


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
    grid = cloud.grid
    width = 0 if grid is None else grid[1]
    cloud = _checked(cloud)
    pts = cloud.points
    pixel = np.arange(len(pts)) if width else None
    if len(cloud) == 0:
        raise CloudError(f"{src}: the point cloud is empty; nothing to segment")
    finite = _finite_rows(pts)
    if cloud.colors is not None:
        finite &= _finite_rows(cloud.colors)
    if not finite.any():
        raise CloudError(f"{src}: all {len(pts)} points are NaN or infinite; check the sensor driver's invalid-depth value")
    edge = None if grid is None else _image_edge(pts.reshape(*grid, 3), finite.reshape(grid))
    if not finite.all():
        notes.append(f"dropped {int((~finite).sum())} of {len(pts)} points with NaN or infinite coordinates")
        cloud = cloud.take(finite)
        pts = cloud.points
        pixel = None if pixel is None else pixel[finite]
    if params.scale != 1.0:
        pts = pts * params.scale
        edge = None if edge is None else edge * params.scale
    lo, hi = np.percentile(pts[::max(1, len(pts) // 20_000)], [1, 99], axis=0)  # a regular sample tells the range
    span = float(np.max(hi - lo))
    if span > 200.0:
        raise CloudError(f"{src}: the cloud spans {span:.0f} units, implausible for a robot's view in metres. In "
                         f"centimetres it would span {span / 100:.3g} m (pass scale=0.01, --scale 0.01), in millimetres "
                         f"{span / 1000:.3g} m (scale=0.001, --scale 0.001)")
    if span < 0.02:
        raise CloudError(f"{src}: the cloud spans only {span:.4f} units; if it is in metres it is too small to segment, "
                         "otherwise give its scale (--scale)")
    beyond = any(pts[:, k].min() < lo[k] - _STRAY or pts[:, k].max() > hi[k] + _STRAY for k in range(3))
    stray = ((pts < lo - _STRAY) | (pts > hi + _STRAY)).any(axis=1) if beyond else None
    if stray is not None:  # a few wild returns (beyond the 1-99 % range): no view reaches them, and voxel grids overflow
        notes.append(f"dropped {int(stray.sum())} of {len(pts)} points more than {_STRAY:.0f} m beyond the rest of the cloud")
        cloud, pts = cloud.take(~stray), pts[~stray]
        pixel = None if pixel is None else pixel[~stray]
    rng = check_random_state(random_state)
    if len(pts) > params.max_points:
        keep = np.sort(rng.choice(len(pts), params.max_points, replace=False))
        msg = f"{src}: {len(pts)} points is more than max_points={params.max_points}; randomly thinned to {params.max_points}"
        warnings.warn(CloudWarning(msg), stacklevel=3)
        notes.append(msg)
        cloud, pts = cloud.take(keep), pts[keep]
        pixel = None if pixel is None else pixel[keep]
    cloud = Cloud(pts, cloud.colors, cloud.truth, src)
    if voxel_size is None:
        down = voxel_down_sample(cloud, params.voxel_size, params.outlier_neighbours, params.outlier_std)
    elif pixel is not None:  # a coarse pass on an organised cloud: a regular sample of its pixels
        down = cloud.take(_image_sample(pts, pixel, width, voxel_size))
        down = Cloud(down.points, down.colors, None, src)
    else:  # a coarse pass to find the floor and supports: no outlier removal, no ground truth needed
        down = voxel_down_sample(cloud, voxel_size, truth=False)
    points, colors, truth = down.points, down.colors, down.truth
    if len(points) < params.min_points:
        raise CloudError(f"{src}: only {len(points)} points remain after {voxel_size or params.voxel_size} m down-sampling; "
                         "the cloud is too sparse or too small (lower voxel_size)")
    reference = None
    sensor: Array | None = np.zeros(3)
    if transform is not None:
        t = np.asarray(transform, float)
        if t.shape != (4, 4) or not np.isfinite(t).all():
            raise CloudError(f"{src}: the transform must be a finite 4x4 matrix; got shape {t.shape}")
    elif params.level in ("floor", "support"):
        reference = find_reference(points, params, random_state=rng)
        if reference is None:
            raise CloudError(f"{src}: no floor plane found (a large plane within {params.max_tilt:g} degrees of the up "
                             f"direction {params.up} with nothing below it); give the sensor-to-world transform "
                             "(--transform), the right up direction (--up 0 -1 0 for a camera-frame cloud) or "
                             "level='none' (--no-level) for a levelled cloud")
        t = reference.transform()
        notes.append(reference.describe())
    else:
        t, sensor = np.eye(4), None
    if not np.allclose(t, np.eye(4)):
        points = apply_transform(points, t)
    if sensor is not None:
        sensor = t[:3, 3].copy()  # the input origin, where a camera-frame cloud's sensor is
    raw = Cloud(pts, cloud.colors, cloud.truth, src)
    edge = None if edge is None else apply_transform(edge, t)
    return PreparedCloud(Cloud(points, colors, truth, src), raw, t, reference, tuple(notes), sensor, edge, pixel, width)


def _image_sample(points: Array, pixel: NDArray[np.intp], width: int, spacing: float) -> NDArray[np.intp]:
    """Indices of every k-th pixel of every k-th row of an organised cloud, k such that neighbouring samples are
    about ``spacing`` apart at the median distance between neighbouring pixels: the coarse pass's points without
    a voxel grid (a third of its time on a 640x480 frame; the planes the coarse pass looks for are large)."""
    at = np.arange(0, len(pixel) - 1, max(1, len(pixel) // 20_000))  # a regular sample of points whose next
    beside = at[(pixel[at + 1] - pixel[at] == 1) & (pixel[at] % width != width - 1)]  # point is the pixel to the right
    gap = np.take(points, beside + 1, axis=0) - np.take(points, beside, axis=0)
    footprint = float(np.median(np.sqrt(np.einsum("ij,ij->i", gap, gap)))) if len(gap) else spacing
    most = max(1, int(np.sqrt(len(pixel) / 1000)))  # keep at least about a thousand samples
    k = min(max(1, int(spacing / max(footprint, 1e-9))), most)
    grid = np.zeros((int(pixel.max()) // width + 1, width), bool)
    grid[::k, ::k] = True
    return np.flatnonzero(grid.ravel()[pixel])


def _finite_rows(values: Array) -> NDArray[np.bool_]:
    """Rows of an (n, 3) array with all three numbers finite (the sum of columns: much faster than a reduction
    along rows, and NaN or infinite wherever one of them is)."""
    with np.errstate(invalid="ignore", over="ignore"):
        return np.isfinite(values[:, 0] + values[:, 1] + values[:, 2])


def _image_edge(image: Array, valid: NDArray[np.bool_]) -> Array | None:
    """The outermost valid pixel of every row and column of an organised cloud's image (rows, columns, 3)."""
    picked = []
    for mask, axis in ((valid, 1), (valid.T, 1)):
        rows = np.flatnonzero(mask.any(axis=axis))
        first = np.argmax(mask[rows], axis=1)
        last = mask.shape[1] - 1 - np.argmax(mask[rows, ::-1], axis=1)
        picked += [(rows, first), (rows, last)] if mask is valid else [(first, rows), (last, rows)]
    if not picked or not valid.any():
        return None
    return np.concatenate([image[r, c] for r, c in picked])
