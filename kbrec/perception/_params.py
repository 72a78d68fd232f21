"""Segmentation parameters, with defaults per kind of domain (planar patches, objects in a room, objects on a table)."""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from typing import Any, Literal

import numpy as np

from kbrec.domain import DomainModel

__all__ = ["SegmentationParams", "default_params"]

Mode = Literal["patches", "objects", "tabletop"]


@dataclass(frozen=True)
class SegmentationParams:
    """How a cloud becomes primitives. Lengths are metres; point counts are after down-sampling.

    Parameters
    ----------
    mode : {"patches", "objects", "tabletop"}
        ``patches``: every planar surface is a primitive (office). ``objects``: floor, walls and other large
        planes become thin boxes, everything else is clustered into boxes, objects standing on a horizontal
        surface apart from it (home). ``tabletop``: find the table top, cluster what stands on it (tabletop).
    voxel_size : float
        Down-sampling grid; also sets the radius of normals and descriptors.
    ransac_distance : float
        Inlier distance of RANSAC plane fitting.
    ransac_iterations : int, default=300
    cluster_eps : float
        Neighbour distance of Euclidean clustering (in-plane grid cell for patches, DBSCAN eps for objects).
    min_points : int
        Smallest segment kept.
    color_threshold : float, default=0.0
        Object clustering on a coloured cloud: neighbours join only if their hues differ by less than this
        (fraction of the hue circle); 0 clusters on distance alone.
    max_planes : int, default=12
        Most planes iterative RANSAC extracts.
    structure_area : float, default=1.5
        ``objects`` mode: planes of at least this area (m²) are structure (floor, walls) rather than furniture tops.
    outlier_neighbours : int, default=0
        Statistical outlier removal over this many neighbours (0 turns it off).
    outlier_std : float, default=2.5
    level : {"floor", "none"}, default="floor"
        ``floor`` finds the floor plane and rotates the cloud so that it is z = 0 with z up; ``none`` trusts the
        cloud to be levelled already. An explicit ``transform`` passed to :func:`segment` overrides both.
    up : tuple of 3 floats, default=(0, 0, 1)
        Rough up direction of the input, to tell the floor from walls: ``(0, -1, 0)`` for a camera-frame cloud.
    max_points : int, default=3_000_000
        Larger clouds are randomly thinned to this many points first, with a warning.
    scale : float, default=1.0
        Multiplies every coordinate first (0.001 for a cloud in millimetres).
    support_voxel_size : float, default=0.015
        ``tabletop`` mode: the coarser grid the floor and the table top are found on; only the table's
        surroundings are then re-sampled at ``voxel_size``.
    """

    mode: Mode
    voxel_size: float
    ransac_distance: float
    cluster_eps: float
    min_points: int
    color_threshold: float = 0.0
    ransac_iterations: int = 300
    max_planes: int = 12
    structure_area: float = 1.5
    outlier_neighbours: int = 0
    outlier_std: float = 2.5
    level: Literal["floor", "none"] = "floor"
    up: tuple[float, float, float] = (0.0, 0.0, 1.0)
    max_points: int = 3_000_000
    scale: float = 1.0
    support_voxel_size: float = 0.015

    def __post_init__(self) -> None:
        if self.mode not in ("patches", "objects", "tabletop"):
            raise ValueError(f"mode not supported: {self.mode!r}; use 'patches', 'objects' or 'tabletop'")
        if self.level not in ("floor", "none"):
            raise ValueError(f"level not supported: {self.level!r}; use 'floor' or 'none'")
        for name in ("voxel_size", "ransac_distance", "cluster_eps", "scale", "structure_area", "outlier_std",
                     "support_voxel_size"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and np.isfinite(value) and value > 0):
                raise ValueError(f"The {name!r} segmentation parameter must be a positive number. Got {value!r}.")
        for name in ("min_points", "ransac_iterations", "max_planes", "max_points"):
            value = getattr(self, name)
            if not (isinstance(value, (int, np.integer)) and value >= 1):
                raise ValueError(f"The {name!r} segmentation parameter must be a positive integer. Got {value!r}.")
        if not (isinstance(self.color_threshold, (int, float)) and 0 <= self.color_threshold <= 0.5):
            raise ValueError(f"The 'color_threshold' segmentation parameter must be in [0, 0.5]. Got {self.color_threshold!r}.")
        if not (isinstance(self.outlier_neighbours, int) and self.outlier_neighbours >= 0):
            raise ValueError(f"The 'outlier_neighbours' segmentation parameter must be an integer >= 0. Got {self.outlier_neighbours!r}.")
        up = np.asarray(self.up, float)
        if up.shape != (3,) or not np.isfinite(up).all() or np.linalg.norm(up) == 0:
            raise ValueError(f"The 'up' segmentation parameter must be a non-zero 3-vector. Got {self.up!r}.")

    def with_overrides(self, **overrides: Any) -> SegmentationParams:
        """A copy with the given fields replaced (None values are ignored); unknown names raise."""
        known = {f.name for f in fields(self)}
        unknown = sorted(set(overrides) - known)
        if unknown:
            raise ValueError(f"unknown segmentation parameter(s) {', '.join(unknown)}; known: {', '.join(sorted(known))}")
        return replace(self, **{k: v for k, v in overrides.items() if v is not None})


_DEFAULTS: dict[str, dict[str, Any]] = {
    # Offices: surfaces are large, so a 3 cm grid keeps a 300k-point frame to ~40k points; a 5 cm plane band
    # because walls 4-5 m away carry 3-4 cm of depth noise.
    "patches": {"voxel_size": 0.03, "ransac_distance": 0.05, "cluster_eps": 0.12, "min_points": 25, "max_planes": 20},
    # Rooms: furniture and items down to bottles; 2 cm keeps a bottle at a few dozen points, and walls several
    # metres away need a wide plane band.
    "objects": {"voxel_size": 0.02, "ransac_distance": 0.05, "cluster_eps": 0.05, "min_points": 20, "structure_area": 1.0},
    # Table tops: cutlery is 1-2 cm high and 2 cm wide, so 4 mm points and a 5 mm plane band.
    "tabletop": {"voxel_size": 0.004, "ransac_distance": 0.005, "cluster_eps": 0.015, "min_points": 12,
                 "outlier_neighbours": 12, "color_threshold": 0.06},
}


def default_params(domain: DomainModel | None = None, mode: Mode | None = None, **overrides: Any) -> SegmentationParams:
    """The documented defaults for a domain: patches for a planar-patch domain, tabletop for a domain with a support
    class, objects otherwise; ``overrides`` replace single fields."""
    if mode is None:
        if domain is None:
            raise ValueError("give a domain or a mode ('patches', 'objects', 'tabletop')")
        if domain.primitive_kind == "planarPatch":
            mode = "patches"
        elif domain.support_class is not None:
            mode = "tabletop"
        else:
            mode = "objects"
    if mode not in _DEFAULTS:
        raise ValueError(f"mode not supported: {mode!r}; use 'patches', 'objects' or 'tabletop'")
    return SegmentationParams(mode=mode, **_DEFAULTS[mode]).with_overrides(**overrides)
