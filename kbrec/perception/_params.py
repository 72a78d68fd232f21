"""Segmentation parameters, with defaults per kind of domain (planar patches, objects in a room, objects on a table)."""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from typing import Any, Literal

import numpy as np

from kbrec.domain import DomainModel, local_name
from kbrec.perception._noise import DEPTH_NOISE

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
        Statistical outlier removal over this many neighbours (0 turns it off). Not applied where the tabletop mode
        clusters an organised cloud along its image: an isolated pixel there has no image neighbour within the
        cluster distance and stays a fragment below ``min_points``.
    outlier_std : float, default=2.5
    level : {"floor", "support", "none"}, default="floor"
        The reference plane the cloud is levelled on (rotated so that it is horizontal with z up). ``floor``: the
        floor becomes z = 0. ``support``: the domain's support (a table top); when a floor is in view below it, the
        floor is still z = 0 and the support is found above it, otherwise the support itself is the reference and
        becomes z = ``support_height``. ``none`` trusts the cloud to be levelled already. An explicit ``transform``
        passed to :func:`segment` overrides all three.
    up : tuple of 3 floats, default=(0, 0, 1)
        Rough up direction of the input, to tell the floor from walls: ``(0, -1, 0)`` for a camera-frame cloud.
    max_tilt : float, default=60.0
        Degrees the reference plane's normal may be from ``up``: a camera's y axis is its up only when it looks
        level, and a camera looking down at the floor is pitched by 30-60 degrees.
    support_height : float or None
        ``support`` levelling without a floor in view: the height the support gets (the domain's typical
        centroid height of its support class).
    support_size : tuple of 2 floats or None
        Largest plausible (length, width) of the support (typical value plus three deviations): a lone plane
        larger than this is a floor, not the support.
    min_size : float, default=0.0
        Smallest object of the domain (its classes' least typical extent minus its deviation, metres; for planar
        patches the side of the least typical area): segments whose largest extent is smaller are fragments.
    depth_noise : tuple of 2 floats, default=(0.0012, 0.0019)
        The sensor's depth noise sigma(d) = a + b (d - 0.4 m)² (see :mod:`kbrec.perception._noise`): plane bands
        widen with the distance from the sensor, and segments smaller than three sigma at their distance are noise.
    max_points : int, default=3_000_000
        Larger clouds are randomly thinned to this many points first, with a warning.
    scale : float, default=1.0
        Multiplies every coordinate first (0.001 for a cloud in millimetres).
    support_voxel_size : float, default=0.015
        ``tabletop`` mode: the coarser grid the floor and the table top are found on; only the table's
        surroundings are then re-sampled at ``voxel_size``.
    split_concave : bool, default=False
        ``objects`` mode: split each cluster into its convex parts where they meet at a significant concave crease
        (two objects closer than ``cluster_eps``; the method: README, "Touching objects"); also splits single
        objects made of concave parts (a chair's seat and back), so a domain states it (``kbrec:splitConcaveParts``).
        Needs the sensor's position (a cloud in the sensor's frame, levelled or with its transform): a cloud declared
        levelled already (``level="none"``) is not split.
    concave_tolerance : float, default=10.0
        Degrees: with ``split_concave``, patches whose normals differ by less are one surface, and a crease must be
        concave by more (Stein et al. 2014's 10 degrees).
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
    level: Literal["floor", "support", "none"] = "floor"
    up: tuple[float, float, float] = (0.0, 0.0, 1.0)
    max_tilt: float = 60.0
    support_height: float | None = None
    support_size: tuple[float, float] | None = None
    min_size: float = 0.0
    depth_noise: tuple[float, float] = DEPTH_NOISE
    max_points: int = 3_000_000
    scale: float = 1.0
    support_voxel_size: float = 0.015
    split_concave: bool = False
    concave_tolerance: float = 10.0

    def __post_init__(self) -> None:
        if self.mode not in ("patches", "objects", "tabletop"):
            raise ValueError(f"mode not supported: {self.mode!r}; use 'patches', 'objects' or 'tabletop'")
        if self.level not in ("floor", "support", "none"):
            raise ValueError(f"level not supported: {self.level!r}; use 'floor', 'support' or 'none'")
        if self.level == "support" and self.support_height is None:
            raise ValueError("level='support' needs the support's height (support_height); default_params takes it "
                             "from a domain with a support class")
        if not (isinstance(self.max_tilt, (int, float)) and 0 < self.max_tilt < 90):
            raise ValueError(f"The 'max_tilt' segmentation parameter must be in (0, 90) degrees. Got {self.max_tilt!r}.")
        if not (isinstance(self.min_size, (int, float)) and np.isfinite(self.min_size) and self.min_size >= 0):
            raise ValueError(f"The 'min_size' segmentation parameter must be a number >= 0. Got {self.min_size!r}.")
        noise = np.asarray(self.depth_noise, float)
        if noise.shape != (2,) or not np.isfinite(noise).all() or (noise < 0).any():
            raise ValueError(f"The 'depth_noise' segmentation parameter must be two numbers >= 0. Got {self.depth_noise!r}.")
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
        if not isinstance(self.split_concave, (bool, np.bool_)):
            raise ValueError(f"The 'split_concave' segmentation parameter must be True or False. Got {self.split_concave!r}.")
        if not (isinstance(self.concave_tolerance, (int, float)) and not isinstance(self.concave_tolerance, bool)
                and 0 < self.concave_tolerance < 90):
            raise ValueError(f"The 'concave_tolerance' segmentation parameter must be in (0, 90) degrees. "
                             f"Got {self.concave_tolerance!r}.")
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
    # Per segmentation mode, for an ontology that does not state its scale (kbrec:voxelSize, kbrec:planeDistance,
    # kbrec:clusterDistance on its kbrec:Domain; the shipped ontologies do, with these values).
    # Planar patches: large surfaces, so a coarse grid; a wide plane band for walls several metres away.
    "patches": {"voxel_size": 0.03, "ransac_distance": 0.05, "cluster_eps": 0.12, "min_points": 25, "max_planes": 20},
    # Objects in rooms: furniture and items down to bottles.
    "objects": {"voxel_size": 0.02, "ransac_distance": 0.05, "cluster_eps": 0.05, "min_points": 20, "structure_area": 1.0},
    # Objects on a support: small items close to the sensor, a fine grid and a narrow plane band.
    "tabletop": {"voxel_size": 0.004, "ransac_distance": 0.005, "cluster_eps": 0.015, "min_points": 12,
                 "outlier_neighbours": 12, "color_threshold": 0.06},
}


def default_params(domain: DomainModel | None = None, mode: Mode | None = None, **overrides: Any) -> SegmentationParams:
    """The documented defaults for a domain: patches for a planar-patch domain, tabletop for a domain with a support
    class (levelled on the support), objects otherwise; the scale (voxel size, plane and cluster distances) comes
    from the domain's ``segmentation_scale`` where its ontology states it, the smallest object's size and the
    support's height and size from its typical values. ``overrides`` replace single fields."""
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
    known = {**dict(domain.segmentation_scale), **_from_domain(domain, mode)} if domain is not None else {}
    return SegmentationParams(mode=mode, **{**_DEFAULTS[mode], **known}).with_overrides(**overrides)


_EXTENTS = ("hasLength", "hasWidth", "hasHeight")
_AREAS = ("hasArea", "hasBiggestArea")


def _from_domain(domain: DomainModel, mode: Mode) -> dict[str, Any]:
    """What segmentation takes from the domain's knowledge: the smallest object and the support."""
    values: dict[str, dict[str, tuple[float, float]]] = {}
    for tv in domain.typical_values:  # per class: property -> (least typical value, typical value)
        least = tv.mean * np.exp(-tv.log_std) if tv.log_std is not None else max(tv.mean - tv.std, 0.0)
        values.setdefault(tv.class_iri, {})[local_name(tv.property_iri)] = (float(least), float(tv.mean))
    sizes = []
    for cls in domain.classes:
        known = values.get(cls.iri, {})
        extents = [known[p][0] for p in _EXTENTS if p in known]
        areas = [np.sqrt(known[p][0]) for p in _AREAS if p in known]
        if extents or areas:
            sizes.append(max(extents) if extents else max(areas))
    out: dict[str, Any] = {"min_size": float(min(sizes)) if sizes else 0.0}
    if mode == "objects":
        out["split_concave"] = domain.split_concave_parts
    support = values.get(domain.support_class.iri, {}) if domain.support_class is not None else {}
    if mode == "tabletop" and "hasCentroidHeight" in support:
        out["level"], out["support_height"] = "support", support["hasCentroidHeight"][1]
        stds = {local_name(t.property_iri): t.std for t in domain.typical_values if t.class_iri == domain.support_class.iri}
        if "hasLength" in support and "hasWidth" in support:
            out["support_size"] = tuple(support[p][1] + 3 * stds[p] for p in ("hasLength", "hasWidth"))
    return out
