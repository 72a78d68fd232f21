"""Support surfaces (a table top): convex polygons in the horizontal plane, one per scene."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from kbrec.geometry._primitives import Array

__all__ = ["Supports", "border_distance", "centre_distance", "border_frame", "rectangle_polygon"]


@dataclass(frozen=True)
class Supports:
    """One convex support polygon per scene (padded to a common vertex count by repeating the last vertex).

    Attributes
    ----------
    centre : ndarray of shape (s, 3)
        Centre of the surface (x, y) and its height z; NaN rows for scenes without a support.
    polygon : ndarray of shape (s, v, 2)
        Counter-clockwise vertices in the horizontal plane.
    """

    centre: Array
    polygon: Array

    @property
    def present(self) -> NDArray[np.bool_]:
        return np.isfinite(self.centre[:, 0])

    def vertices(self, scene: int) -> Array:
        """The polygon of one scene without the padding vertices, shape (k, 2)."""
        poly = self.polygon[scene]
        return poly[np.r_[True, np.any(np.diff(poly, axis=0) != 0, axis=1)]]

    @classmethod
    def none(cls, n_scenes: int) -> Supports:
        return cls(np.full((n_scenes, 3), np.nan), np.full((n_scenes, 3, 2), np.nan))


def rectangle_polygon(centre_xy: Array, length: Array, width: Array, yaw: Array) -> Array:
    """Counter-clockwise corners of rectangles, shape (n, 4, 2)."""
    corners = np.array([[0.5, 0.5], [-0.5, 0.5], [-0.5, -0.5], [0.5, -0.5]])
    local = corners[None, :, :] * np.stack([length, width], axis=-1)[:, None, :]
    c, s = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
    x = c * local[..., 0] - s * local[..., 1]
    y = s * local[..., 0] + c * local[..., 1]
    return np.stack([x, y], axis=-1) + centre_xy[:, None, :]


def _edges(polygon: Array) -> tuple[Array, Array]:
    start = polygon
    end = np.roll(polygon, -1, axis=1)
    return start, end


def border_distance(xy: Array, polygon: Array) -> Array:
    """Distance from each point to its polygon's border: positive inside, negative outside. Shapes (n,2), (n,v,2)."""
    start, end = _edges(polygon)
    seg = end - start
    rel = xy[:, None, :] - start
    length2 = np.einsum("nvk,nvk->nv", seg, seg)
    t = np.clip(np.einsum("nvk,nvk->nv", rel, seg) / np.where(length2 > 0, length2, 1.0), 0.0, 1.0)
    closest = start + t[..., None] * seg
    dist = np.linalg.norm(xy[:, None, :] - closest, axis=2)
    dist = np.where(length2 > 0, dist, np.inf)
    cross = seg[..., 0] * rel[..., 1] - seg[..., 1] * rel[..., 0]
    inside = np.all((cross >= -1e-12) | (length2 == 0), axis=1)
    d = np.min(dist, axis=1)
    return np.where(inside, d, -d)


def centre_distance(xy: Array, centre_xy: Array) -> Array:
    """Horizontal distance from each point to its support's centre."""
    return np.linalg.norm(xy - centre_xy, axis=1)


def border_frame(xy: Array, polygon: Array) -> tuple[Array, Array]:
    """(forward, left) unit vectors for a person at the border nearest each point, facing the support's centre.

    ``forward`` is the inward normal of the nearest edge; ``left`` is it turned 90 degrees counter-clockwise.
    """
    start, end = _edges(polygon)
    seg = end - start
    rel = xy[:, None, :] - start
    length2 = np.einsum("nvk,nvk->nv", seg, seg)
    t = np.clip(np.einsum("nvk,nvk->nv", rel, seg) / np.where(length2 > 0, length2, 1.0), 0.0, 1.0)
    dist = np.linalg.norm(rel - t[..., None] * seg, axis=2)
    dist = np.where(length2 > 0, dist, np.inf)
    nearest = np.argmin(dist, axis=1)
    edge = seg[np.arange(len(xy)), nearest]
    edge = edge / np.linalg.norm(edge, axis=1, keepdims=True)
    forward = np.stack([-edge[:, 1], edge[:, 0]], axis=1)  # inward normal of a counter-clockwise polygon
    left = np.stack([-forward[:, 1], forward[:, 0]], axis=1)
    return forward, left
