"""Geometric primitives (oriented boxes, planar patches), pair quantities and support surfaces, as arrays."""

from kbrec.geometry._camera import Camera
from kbrec.geometry._pairs import box_gap, footprint_contains, gap_axes, gap_from_axes, is_on, is_under, pair_radius_cutoff
from kbrec.geometry._primitives import (
    Primitives,
    bottom,
    bounding_box_area,
    elongation,
    horizontal_extents,
    main_normal,
    orientation_deg,
    principal_axis,
    radius_along,
    rotation_z,
    sorted_extents,
    tilted_frames,
    top,
    vertical_extent,
    volume,
)
from kbrec.geometry._support import Supports, border_distance, border_frame, centre_distance, rectangle_polygon

__all__ = [
    "Camera",
    "Primitives",
    "Supports",
    "border_distance",
    "border_frame",
    "bottom",
    "bounding_box_area",
    "box_gap",
    "centre_distance",
    "elongation",
    "footprint_contains",
    "gap_axes",
    "gap_from_axes",
    "horizontal_extents",
    "is_on",
    "is_under",
    "main_normal",
    "orientation_deg",
    "pair_radius_cutoff",
    "principal_axis",
    "radius_along",
    "rectangle_polygon",
    "rotation_z",
    "sorted_extents",
    "tilted_frames",
    "top",
    "vertical_extent",
    "volume",
]
