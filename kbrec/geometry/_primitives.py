"""Oriented boxes and planar patches as one struct of arrays, with the derived quantities features need.

A primitive has a centroid, three local unit axes (the columns of ``axes[i]``) and its full extents along them.
A planar patch is a primitive whose third axis is its normal and whose third extent is 0; it may also carry the
area of its polygon (otherwise the area of its bounding rectangle is used). All functions work on whole arrays;
the floor is the plane z = 0 and z points up.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "Primitives",
    "rotation_z",
    "tilted_frames",
    "sorted_extents",
    "main_normal",
    "principal_axis",
    "orientation_deg",
    "bounding_box_area",
    "elongation",
    "volume",
    "vertical_extent",
    "horizontal_extents",
    "radius_along",
    "bottom",
    "top",
]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Primitives:
    """``n`` primitives; arrays are read-only views the caller must not change.

    Attributes
    ----------
    centroid : ndarray of shape (n, 3)
    axes : ndarray of shape (n, 3, 3)
        ``axes[i, :, k]`` is the k-th local axis of primitive i in world coordinates (a rotation matrix).
    extents : ndarray of shape (n, 3)
        Full side lengths along the local axes (``extents[i, 2] == 0`` for a patch).
    is_patch : ndarray of bool, shape (n,)
    area : ndarray of shape (n,)
        Polygon area of a patch, NaN where unknown or for boxes.
    """

    centroid: Array
    axes: Array
    extents: Array
    is_patch: NDArray[np.bool_]
    area: Array

    @classmethod
    def boxes(cls, centroid: Array, extents: Array, axes: Array | None = None) -> Primitives:
        """Oriented boxes; axis-aligned when ``axes`` is None."""
        centroid = np.asarray(centroid, dtype=float).reshape(-1, 3)
        n = len(centroid)
        axes = np.broadcast_to(np.eye(3), (n, 3, 3)).copy() if axes is None else np.asarray(axes, dtype=float).reshape(n, 3, 3)
        return cls(centroid, axes, np.asarray(extents, dtype=float).reshape(n, 3), np.zeros(n, bool), np.full(n, np.nan))

    @classmethod
    def patches(cls, centroid: Array, axes: Array, extents_2d: Array, area: Array | None = None) -> Primitives:
        """Planar patches with in-plane extents; ``axes[:, :, 2]`` is the normal."""
        centroid = np.asarray(centroid, dtype=float).reshape(-1, 3)
        n = len(centroid)
        ext = np.zeros((n, 3))
        ext[:, :2] = np.asarray(extents_2d, dtype=float).reshape(n, 2)
        area = np.full(n, np.nan) if area is None else np.asarray(area, dtype=float).reshape(n)
        return cls(centroid, np.asarray(axes, dtype=float).reshape(n, 3, 3), ext, np.ones(n, bool), area)

    def __len__(self) -> int:
        return len(self.centroid)

    def take(self, index: NDArray[np.intp]) -> Primitives:
        """The primitives at ``index`` (fancy indexing on every array)."""
        return Primitives(self.centroid[index], self.axes[index], self.extents[index], self.is_patch[index], self.area[index])

    @staticmethod
    def concatenate(parts: list[Primitives]) -> Primitives:
        return Primitives(*(np.concatenate([getattr(p, f) for p in parts]) for f in ("centroid", "axes", "extents", "is_patch", "area")))


def rotation_z(yaw: Array) -> Array:
    """Rotation matrices about the vertical axis, shape (n, 3, 3)."""
    yaw = np.asarray(yaw, dtype=float)
    c, s = np.cos(yaw), np.sin(yaw)
    out = np.zeros(yaw.shape + (3, 3))
    out[..., 0, 0], out[..., 0, 1], out[..., 1, 0], out[..., 1, 1], out[..., 2, 2] = c, -s, s, c, 1.0
    return out


def tilted_frames(yaw: Array, tilt_deg: Array) -> Array:
    """Frames whose first axis is horizontal (heading ``yaw``) and whose third axis leans ``tilt_deg`` from vertical.

    A patch with such a frame has its long side horizontal and its plane at ``tilt_deg`` from the horizontal:
    0 gives a horizontal patch (table top), 90 a vertical one (wall).
    """
    yaw, tilt = np.asarray(yaw, dtype=float), np.radians(np.asarray(tilt_deg, dtype=float))
    a1 = np.stack([np.cos(yaw), np.sin(yaw), np.zeros_like(yaw)], axis=-1)
    side = np.stack([-np.sin(yaw), np.cos(yaw), np.zeros_like(yaw)], axis=-1)
    up = np.zeros_like(a1)
    up[..., 2] = 1.0
    a3 = np.cos(tilt)[..., None] * up + np.sin(tilt)[..., None] * side
    a2 = np.cross(a3, a1)
    return np.stack([a1, a2, a3], axis=-1)


def sorted_extents(p: Primitives) -> Array:
    """Extents in descending order, shape (n, 3)."""
    return -np.sort(-p.extents, axis=1)


def _axis_of(p: Primitives, which: NDArray[np.intp]) -> Array:
    return p.axes[np.arange(len(p)), :, which]


def main_normal(p: Primitives) -> Array:
    """Normal of the main plane: a patch's normal, a box's thinnest axis (the normal of its largest face)."""
    which = np.where(p.is_patch, 2, np.argmin(p.extents, axis=1))
    return _axis_of(p, which)


def principal_axis(p: Primitives) -> Array:
    """Unit vector along the largest extent."""
    return _axis_of(p, np.argmax(p.extents, axis=1))


def orientation_deg(p: Primitives) -> Array:
    """Angle between the main plane and the horizontal in degrees: 0 horizontal, 90 vertical."""
    nz = np.abs(main_normal(p)[:, 2])
    return np.degrees(np.arccos(np.clip(nz, 0.0, 1.0)))


def bounding_box_area(p: Primitives) -> Array:
    """Area of the bounding rectangle in the main plane (a patch's polygon area when known)."""
    e = sorted_extents(p)
    rect = e[:, 0] * e[:, 1]
    return np.where(p.is_patch & np.isfinite(p.area), p.area, rect)


def elongation(p: Primitives) -> Array:
    """Ratio of the two largest extents (>= 1; NaN for a degenerate primitive)."""
    e = sorted_extents(p)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(e[:, 1] > 0, e[:, 0] / np.where(e[:, 1] > 0, e[:, 1], 1.0), np.nan)


def volume(p: Primitives) -> Array:
    """Volume of the box (0 for a patch)."""
    return np.prod(p.extents, axis=1)


def radius_along(p: Primitives, direction: Array) -> Array:
    """Half the width of each primitive along a unit direction (its support function): shape (n,)."""
    direction = np.broadcast_to(np.asarray(direction, dtype=float), (len(p), 3))
    proj = np.abs(np.einsum("nj,njk->nk", direction, p.axes))
    return 0.5 * np.einsum("nk,nk->n", proj, p.extents)


def vertical_extent(p: Primitives) -> Array:
    """Full height of each primitive along the world z axis."""
    return 2.0 * radius_along(p, np.array([0.0, 0.0, 1.0]))


def bottom(p: Primitives) -> Array:
    """Lowest z of each primitive."""
    return p.centroid[:, 2] - 0.5 * vertical_extent(p)


def top(p: Primitives) -> Array:
    """Highest z of each primitive."""
    return p.centroid[:, 2] + 0.5 * vertical_extent(p)


def horizontal_extents(p: Primitives) -> tuple[Array, Array, Array]:
    """(length, width, height): the box's extents with its most vertical axis as the height.

    Length >= width are the other two extents. For upright boxes these are the footprint's sides.
    """
    vertical = np.argmax(np.abs(p.axes[:, 2, :]), axis=1)
    rows = np.arange(len(p))
    height = p.extents[rows, vertical]
    others = np.where(np.arange(3)[None, :] == vertical[:, None], -np.inf, p.extents)
    others = -np.sort(-others, axis=1)
    return others[:, 0], others[:, 1], height
