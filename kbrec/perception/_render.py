"""Render a synthetic scene into the point cloud a depth camera would see: labelled ground truth for tests, demos
and for training the local recogniser.

Each object becomes a triangle mesh of its class's shape model (``kbrec:hasShapeModel``: box, cylinder, bowl, mug,
cutlery) fitted into its sampled box; planar patches become flat rectangles; a scene with a support gets a table
(top slab and legs) and a floor. open3d's ray-casting scene (Embree) casts one ray per pixel, so occlusion and the
field of view are exact: only the first surface along each ray returns a point. Depth noise grows with the square of
the distance like a structured-light sensor's (Nguyen et al. 2012: 1.2 mm + 1.9 mm (d - 0.4 m)²).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import open3d as o3d
from numpy.typing import NDArray

from kbrec._random import RandomState, check_random_state
from kbrec.domain import DomainModel, local_name
from kbrec.geometry import Camera
from kbrec.perception._cloud import Cloud
from kbrec.perception._noise import depth_sigma
from kbrec.scenes import SceneBatch

__all__ = ["render_scene", "scene_camera", "shape_mesh", "SHAPE_MODELS", "RenderedFrame"]

Array = NDArray[np.float64]


# ---------------------------------------------------------------- unit shapes in the box [-0.5, 0.5]^3
def _box(lo: tuple[float, float, float] = (-0.5, -0.5, -0.5), hi: tuple[float, float, float] = (0.5, 0.5, 0.5)) -> tuple[Array, NDArray[np.int32]]:
    x0, y0, z0 = lo
    x1, y1, z1 = hi
    v = np.array([[x0, y0, z0], [x1, y0, z0], [x1, y1, z0], [x0, y1, z0], [x0, y0, z1], [x1, y0, z1], [x1, y1, z1], [x0, y1, z1]])
    f = np.array([[0, 2, 1], [0, 3, 2], [4, 5, 6], [4, 6, 7], [0, 1, 5], [0, 5, 4], [1, 2, 6], [1, 6, 5],
                  [2, 3, 7], [2, 7, 6], [3, 0, 4], [3, 4, 7]], dtype=np.int32)
    return v, f


def _frustum(r0: tuple[float, float], r1: tuple[float, float], z0: float, z1: float, centre_x: float = 0.0,
             top: bool = True, bottom: bool = True, k: int = 24) -> tuple[Array, NDArray[np.int32]]:
    """An elliptic frustum (radii (rx, ry) at z0 and z1) with optional caps."""
    a = np.linspace(0, 2 * np.pi, k, endpoint=False)
    ring0 = np.stack([centre_x + r0[0] * np.cos(a), r0[1] * np.sin(a), np.full(k, z0)], axis=1)
    ring1 = np.stack([centre_x + r1[0] * np.cos(a), r1[1] * np.sin(a), np.full(k, z1)], axis=1)
    v = [ring0, ring1, [[centre_x, 0.0, z0], [centre_x, 0.0, z1]]]
    i = np.arange(k)
    j = (i + 1) % k
    f = [np.stack([i, j, k + j], 1), np.stack([i, k + j, k + i], 1)]
    if bottom:
        f.append(np.stack([np.full(k, 2 * k), j, i], 1))
    if top:
        f.append(np.stack([np.full(k, 2 * k + 1), k + i, k + j], 1))
    return np.concatenate(v).astype(float), np.concatenate(f).astype(np.int32)


def _join(*parts: tuple[Array, NDArray[np.int32]]) -> tuple[Array, NDArray[np.int32]]:
    vs, fs, offset = [], [], 0
    for v, f in parts:
        vs.append(v)
        fs.append(f + offset)
        offset += len(v)
    return np.concatenate(vs), np.concatenate(fs)


SHAPE_MODELS: dict[str, tuple[Array, NDArray[np.int32]]] = {
    "boxShape": _box(),
    "cylinderShape": _frustum((0.5, 0.5), (0.5, 0.5), -0.5, 0.5),
    "bowlShape": _frustum((0.3, 0.3), (0.5, 0.5), -0.5, 0.5, top=False),
    "mugShape": _join(_frustum((0.4, 0.5), (0.4, 0.5), -0.5, 0.5, centre_x=-0.1, top=False),
                      _box((0.3, -0.06, -0.3), (0.5, 0.06, 0.3))),
    "cutleryShape": _join(_box((-0.5, -0.18, -0.5), (0.2, 0.18, 0.5)), _box((0.2, -0.5, -0.5), (0.5, 0.5, -0.1))),
}
"""Unit meshes (vertices in [-0.5, 0.5]^3, triangles) keyed by the core ontology's shape-model names."""


def shape_mesh(shape: str, centroid: Array, axes: Array, extents: Array) -> tuple[Array, NDArray[np.int32]]:
    """The shape model scaled to ``extents`` along ``axes`` (columns) and moved to ``centroid``."""
    if shape not in SHAPE_MODELS:
        raise ValueError(f"shape model not supported: {shape!r}; known: {', '.join(SHAPE_MODELS)}")
    v, f = SHAPE_MODELS[shape]
    return (v * extents) @ axes.T + centroid, f


def _rectangle(centroid: Array, axes: Array, extents: Array) -> tuple[Array, NDArray[np.int32]]:
    corners = np.array([[-0.5, -0.5, 0.0], [0.5, -0.5, 0.0], [0.5, 0.5, 0.0], [-0.5, 0.5, 0.0]])
    return (corners * np.array([extents[0], extents[1], 0.0])) @ axes.T + centroid, np.array([[0, 1, 2], [0, 2, 3]], np.int32)


def _table(centre: Array, polygon: Array) -> list[tuple[Array, NDArray[np.int32]]]:
    """A table top slab (3 cm, the support polygon extruded) and four legs under its corners."""
    h = float(centre[2])
    k = len(polygon)
    top = np.c_[polygon, np.full(k, h)]
    under = np.c_[polygon, np.full(k, h - 0.03)]
    v = np.concatenate([top, under, [[*centre[:2], h], [*centre[:2], h - 0.03]]])
    i = np.arange(k)
    j = (i + 1) % k
    f = np.concatenate([np.stack([np.full(k, 2 * k), i, j], 1), np.stack([np.full(k, 2 * k + 1), k + j, k + i], 1),
                        np.stack([i, k + i, k + j], 1), np.stack([i, k + j, j], 1)]).astype(np.int32)
    parts = [(v, f)]
    inward = centre[:2] - polygon
    inward /= np.maximum(np.linalg.norm(inward, axis=1, keepdims=True), 1e-9)
    for corner in polygon[:: max(1, k // 4)][:4] + 0.08 * inward[:: max(1, k // 4)][:4]:
        lv, lf = _box()
        parts.append((lv * np.array([0.04, 0.04, h - 0.03]) + np.array([corner[0], corner[1], (h - 0.03) / 2]), lf))
    return parts


# ---------------------------------------------------------------- camera placement
def scene_camera(batch: SceneBatch, scene: int = 0, *, azimuth: float = 0.0, distance: float | None = None,
                 eye_height: float | None = None, **camera: float) -> Camera:
    """A camera looking at a scene from ``azimuth`` (radians about its centre): a robot's head at a table
    (0.55 m above and 0.5 m back from its border) or at a room (1.5 m high, 3 m back). ``camera`` keywords
    (fov_deg, width, height, max_range) go to :class:`Camera`."""
    lo, hi = int(batch.node_ptr[scene]), int(batch.node_ptr[scene + 1])
    if batch.supports.present[scene]:
        centre = batch.supports.centre[scene]
        reach = float(np.max(np.linalg.norm(batch.supports.polygon[scene] - centre[:2], axis=1)))
        return Camera.around(centre, distance=reach + 0.5 if distance is None else distance,
                             eye_height=centre[2] + 0.55 if eye_height is None else eye_height, azimuth=azimuth, **camera)
    pts = batch.primitives.centroid[lo:hi]
    centre = pts.mean(axis=0) if len(pts) else np.zeros(3)
    return Camera.around(np.array([centre[0], centre[1], 0.6]), distance=3.0 if distance is None else distance,
                         eye_height=1.5 if eye_height is None else eye_height, azimuth=azimuth, **{"max_range": 6.0, **camera})


# ---------------------------------------------------------------- rendering
@dataclass(frozen=True)
class RenderedFrame:
    """A rendered cloud and what it shows.

    Attributes
    ----------
    cloud : Cloud
        World-frame points (z up) with ``truth`` = index of the scene's object (0-based within the scene), -1 for
        background (floor, table).
    camera : Camera
    visible_points : ndarray of int, shape (n_objects,)
        How many returns each of the scene's objects gave.
    pixel : ndarray of int, shape (len(cloud),)
        The pixel (row-major) each point was seen at.
    """

    cloud: Cloud
    camera: Camera
    visible_points: NDArray[np.int64]
    pixel: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, np.int64))

    def sensor_view(self) -> tuple[Cloud, Array]:
        """The frame as a posed sensor gives it: the points in the camera's frame (x right, y down, z forward; with
        the ground truth) and the camera-to-world transform to pass to :func:`segment`, which then knows where the
        sensor was (its depth noise and, for ``split_concave``, which side of a surface faces it). World points
        with an identity transform would put the sensor at the world's origin."""
        cloud = self.cloud
        return (Cloud(self.camera.to_camera(cloud.points), cloud.colors, cloud.truth, cloud.source),
                np.linalg.inv(self.camera.extrinsics()))

    def organised(self) -> Cloud:
        """The frame as a depth camera delivers it: one point per pixel, row by row, NaN (colour 0, truth -1) where
        the ray hit nothing; in the world frame like ``cloud``."""
        cam, cloud = self.camera, self.cloud
        if len(self.pixel) != len(cloud):
            raise ValueError(f"{cloud.source}: the frame does not say which pixel each of its {len(cloud)} points was "
                             "seen at (RenderedFrame.pixel); render it with render_scene")
        n = cam.width * cam.height
        points = np.full((n, 3), np.nan)
        points[self.pixel] = cloud.points
        colors = None if cloud.colors is None else np.zeros((n, 3))
        if colors is not None:
            colors[self.pixel] = cloud.colors
        truth = None if cloud.truth is None else np.full(n, -1, np.int64)
        if truth is not None:
            truth[self.pixel] = cloud.truth
        return Cloud(points, colors, truth, cloud.source, (cam.height, cam.width))


def _hsv_to_rgb(h: Array, s: Array, v: Array) -> Array:
    i = np.floor(h * 6.0).astype(int) % 6
    f = h * 6.0 - np.floor(h * 6.0)
    p, q, t = v * (1 - s), v * (1 - f * s), v * (1 - (1 - f) * s)
    choices = [(v, t, p), (q, v, p), (p, v, t), (p, q, v), (t, p, v), (v, p, q)]
    out = np.zeros((len(h), 3))
    for k, (r, g, b) in enumerate(choices):
        m = i == k
        out[m] = np.stack([r[m], g[m], b[m]], axis=1)
    return out


def render_scene(batch: SceneBatch, domain: DomainModel, camera: Camera | None = None, *, scene: int = 0,
                 noise: float = 1.0, colors: bool = True, floor: bool | None = None,
                 random_state: RandomState = None) -> RenderedFrame:
    """Cast ``camera``'s rays at scene ``scene`` of ``batch`` and return the labelled point cloud.

    Parameters
    ----------
    batch : SceneBatch
        Labelled scenes (e.g. from :class:`kbrec.synth.SceneGenerator`); labels pick each object's shape model.
    domain : DomainModel
    camera : Camera, optional
        Defaults to :func:`scene_camera` at azimuth 0.
    noise : float, default=1.0
        Multiplies the sensor's depth noise (0 for exact depths).
    colors : bool, default=True
        RGB per point: a hue per object, spread by the object's sampled colour variation when the domain measures
        one, shaded by the angle of incidence.
    floor : bool, optional
        Add a floor plane; by default only for scenes on a support (other domains have a Floor class).
    random_state : int, Generator or None
    """
    rng = check_random_state(random_state)
    camera = scene_camera(batch, scene) if camera is None else camera
    lo, hi = int(batch.node_ptr[scene]), int(batch.node_ptr[scene + 1])
    prims = batch.primitives
    shapes = {c.name: c.shape_model for c in domain.classes}
    rc = o3d.t.geometry.RaycastingScene()
    owner: dict[int, int] = {}

    def add(mesh: tuple[Array, NDArray[np.int32]], index: int) -> None:
        gid = rc.add_triangles(o3d.core.Tensor(mesh[0].astype(np.float32)), o3d.core.Tensor(mesh[1].astype(np.uint32)))
        owner[int(gid)] = index

    for k, i in enumerate(range(lo, hi)):
        label = int(batch.labels[i])
        if prims.is_patch[i]:
            add(_rectangle(prims.centroid[i], prims.axes[i], prims.extents[i]), k)
        else:
            shape = shapes.get(batch.class_names[label], "boxShape") if label >= 0 else "boxShape"
            add(shape_mesh(shape, prims.centroid[i], prims.axes[i], np.maximum(prims.extents[i], 1e-4)), k)
    has_support = bool(batch.supports.present[scene])
    if has_support:
        for part in _table(batch.supports.centre[scene], batch.supports.vertices(scene)):
            add(part, -1)
    if floor if floor is not None else has_support:
        c = camera.position
        add(_rectangle(np.array([c[0], c[1], 0.0]), np.eye(3), np.array([2 * camera.max_range, 2 * camera.max_range, 0.0])), -1)

    directions = camera.ray_directions().reshape(-1, 3)
    origin = np.broadcast_to(np.asarray(camera.position, float), directions.shape)
    rays = o3d.core.Tensor(np.concatenate([origin, directions], axis=1).astype(np.float32))
    hit = rc.cast_rays(rays)
    t = hit["t_hit"].numpy().astype(np.float64)
    gid = hit["geometry_ids"].numpy().astype(np.int64)
    ok = np.isfinite(t) & (t <= camera.max_range)
    pixel = np.flatnonzero(ok)
    t, gid, d = t[ok], gid[ok], directions[ok]
    normals = hit["primitive_normals"].numpy()[ok].astype(np.float64)
    lookup = np.full(max(owner) + 1 if owner else 1, -1, dtype=np.int64)
    for g, idx in owner.items():
        lookup[g] = idx
    truth = lookup[gid]
    if noise > 0:
        sigma = noise * depth_sigma(t)
        t = t + rng.normal(0.0, 1.0, len(t)) * sigma
    points = np.asarray(camera.position, float) + d * t[:, None]
    rgb = None
    if colors:
        rgb = _colours(batch, domain, scene, truth, normals, d, rng)
    visible = np.bincount(truth[truth >= 0], minlength=hi - lo).astype(np.int64)
    return RenderedFrame(Cloud(points, rgb, truth, f"rendered:{batch.scene_ids[scene]}"), camera, visible, pixel)


def _colours(batch: SceneBatch, domain: DomainModel, scene: int, truth: NDArray[np.int64], normals: Array,
             directions: Array, rng: np.random.Generator) -> Array:
    lo, hi = int(batch.node_ptr[scene]), int(batch.node_ptr[scene + 1])
    spread_name = next((f.name for f in domain.features if f.measured and f.property_iri
                        and local_name(f.property_iri) == "hasColorVariation"), None)
    spread = np.full(hi - lo, 0.02)
    if spread_name and spread_name in batch.measured:
        values = batch.measured[spread_name][lo:hi]
        spread = np.where(np.isfinite(values), np.clip(values, 0.0, 0.5), 0.02)
    base = rng.random(hi - lo)
    obj = truth >= 0
    h = np.full(len(truth), 0.08)  # background (table, floor) is grey: zero saturation below
    s = np.where(obj, 0.7, 0.0)
    h[obj] = np.mod(base[truth[obj]] + rng.normal(0.0, 1.0, int(obj.sum())) * spread[truth[obj]], 1.0)
    shade = 0.35 + 0.6 * np.abs(np.einsum("ij,ij->i", normals, directions))
    return _hsv_to_rgb(h, s, shade)
