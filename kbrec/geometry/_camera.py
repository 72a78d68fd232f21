"""A pinhole depth camera in the world frame: its pose, field of view and range, and which points it sees.

The renderer casts its rays, and the world model asks it which anchors should be in view. Camera axes follow
the OpenCV convention: x to the right of the image, y down, z forward along the optical axis.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["Camera"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Camera:
    """A depth camera at ``position`` looking at ``target`` with z up.

    Parameters
    ----------
    position, target : tuple of 3 floats
        World coordinates in metres (z up, floor at z = 0).
    fov_deg : float, default=58.0
        Horizontal field of view (the vertical one follows from the image's aspect ratio).
    width, height : int, default=640, 480
        Image size in pixels: the number of rays a rendered frame casts.
    max_range : float, default=4.0
        Returns farther than this are dropped, as a depth sensor drops them.
    """

    position: tuple[float, float, float]
    target: tuple[float, float, float]
    fov_deg: float = 58.0
    width: int = 640
    height: int = 480
    max_range: float = 4.0

    def __post_init__(self) -> None:
        pos, tgt = np.asarray(self.position, float), np.asarray(self.target, float)
        if pos.shape != (3,) or tgt.shape != (3,) or not (np.isfinite(pos).all() and np.isfinite(tgt).all()):
            raise ValueError(f"camera position and target must be 3 finite numbers each; got {self.position!r}, {self.target!r}")
        forward = tgt - pos
        if np.linalg.norm(forward) < 1e-9 or np.linalg.norm(np.cross(forward, [0.0, 0.0, 1.0])) < 1e-9 * np.linalg.norm(forward):
            raise ValueError("camera target must differ from its position and not lie straight above or below it")
        if not 1.0 <= self.fov_deg < 179.0:
            raise ValueError(f"camera fov_deg must be in [1, 179); got {self.fov_deg!r}")
        if self.width < 1 or self.height < 1 or not self.max_range > 0:
            raise ValueError(f"camera width, height and max_range must be positive; got {self.width}, {self.height}, {self.max_range}")

    @property
    def rotation(self) -> Array:
        """Camera-to-world rotation, shape (3, 3): columns are the camera's x (right), y (down) and z (forward)."""
        forward = np.asarray(self.target, float) - np.asarray(self.position, float)
        forward /= np.linalg.norm(forward)
        right = np.cross(forward, [0.0, 0.0, 1.0])
        right /= np.linalg.norm(right)
        down = np.cross(forward, right)
        return np.stack([right, down, forward], axis=1)

    @property
    def focal(self) -> float:
        """Focal length in pixels (square pixels)."""
        return 0.5 * self.width / np.tan(np.radians(self.fov_deg) / 2)

    def intrinsics(self) -> Array:
        """The 3x3 pinhole intrinsic matrix with the principal point at the image centre."""
        f = self.focal
        return np.array([[f, 0.0, (self.width - 1) / 2], [0.0, f, (self.height - 1) / 2], [0.0, 0.0, 1.0]])

    def extrinsics(self) -> Array:
        """The 4x4 world-to-camera transform."""
        r = self.rotation
        out = np.eye(4)
        out[:3, :3] = r.T
        out[:3, 3] = -r.T @ np.asarray(self.position, float)
        return out

    def to_camera(self, points: Array) -> Array:
        """World points, shape (n, 3), in camera coordinates."""
        return (np.asarray(points, float) - np.asarray(self.position, float)) @ self.rotation

    def in_view(self, points: Array, *, margin: float = 0.0) -> NDArray[np.bool_]:
        """Which world points fall inside the image and within range (``margin`` in pixels shrinks the image)."""
        c = self.to_camera(points)
        z = c[:, 2]
        ok = (z > 1e-6) & (np.linalg.norm(c, axis=1) <= self.max_range)
        with np.errstate(divide="ignore", invalid="ignore"):
            k = self.intrinsics()
            u = k[0, 0] * c[:, 0] / z + k[0, 2]
            v = k[1, 1] * c[:, 1] / z + k[1, 2]
        inside = (u >= margin - 0.5) & (u <= self.width - 0.5 - margin) & (v >= margin - 0.5) & (v <= self.height - 0.5 - margin)
        return ok & inside

    def ray_directions(self) -> Array:
        """Unit world direction of each pixel's ray, shape (height, width, 3), rows top to bottom."""
        k = self.intrinsics()
        u, v = np.meshgrid(np.arange(self.width, dtype=float), np.arange(self.height, dtype=float))
        local = np.stack([(u - k[0, 2]) / k[0, 0], (v - k[1, 2]) / k[1, 1], np.ones_like(u)], axis=-1)
        local /= np.linalg.norm(local, axis=-1, keepdims=True)
        return local @ self.rotation.T

    @classmethod
    def around(cls, centre: Array, *, distance: float, eye_height: float, azimuth: float, target_height: float | None = None,
               **kwargs: float) -> Camera:
        """A camera ``distance`` metres from ``centre`` (horizontally) at ``azimuth`` radians, ``eye_height`` above the
        floor, looking at ``centre`` (at ``target_height`` when given); ``kwargs`` go to the constructor."""
        c = np.asarray(centre, float)
        pos = (c[0] + distance * np.cos(azimuth), c[1] + distance * np.sin(azimuth), eye_height)
        tgt = (c[0], c[1], c[2] if target_height is None else target_height)
        return cls(pos, tgt, **kwargs)
