"""The feature computations themselves, one small vectorised function each (units as in core.owl)."""

from __future__ import annotations

import numpy as np

from kbrec.features._registry import Array, FeatureContext, Index, pairwise, unary
from kbrec.geometry import bottom, box_gap, footprint_contains, top

__all__: list[str] = []


def _ratio(a: Array, b: Array) -> Array:
    with np.errstate(divide="ignore", invalid="ignore"):
        out = a / b
    return np.where(np.isfinite(out), out, np.nan)


# ---------------------------------------------------------------- unary
@unary("centroidHeight")
def _centroid_height(c: FeatureContext) -> Array:
    return c.p.centroid[:, 2].copy()


@unary("orientation")
def _orientation(c: FeatureContext) -> Array:
    return np.degrees(np.arccos(np.clip(np.abs(c.normal[:, 2]), 0.0, 1.0)))


@unary("boundingBoxArea")
def _bounding_box_area(c: FeatureContext) -> Array:
    return c.area


@unary("elongation")
def _elongation(c: FeatureContext) -> Array:
    return c.elongation


@unary("volume")
def _volume(c: FeatureContext) -> Array:
    return c.volume


@unary("biggestArea")
def _biggest_area(c: FeatureContext) -> Array:
    e = c.sorted_extents
    return e[:, 0] * e[:, 1]


@unary("horizontalArea")
def _horizontal_area(c: FeatureContext) -> Array:
    length, width, _ = c.horizontal
    return length * width


@unary("verticalArea")
def _vertical_area(c: FeatureContext) -> Array:
    length, _, height = c.horizontal
    return length * height


@unary("horizontalElongation")
def _horizontal_elongation(c: FeatureContext) -> Array:
    length, width, _ = c.horizontal
    return _ratio(length, width)


@unary("verticalElongation")
def _vertical_elongation(c: FeatureContext) -> Array:
    length, _, height = c.horizontal
    return _ratio(height, length)


@unary("distanceFromSupportCentre")
def _distance_from_support_centre(c: FeatureContext) -> Array:
    return c.centre_distance


@unary("distanceFromSupportBorder")
def _distance_from_support_border(c: FeatureContext) -> Array:
    return c.border_distance


# ---------------------------------------------------------------- pairwise
@pairwise("perpendicularity")
def _perpendicularity(c: FeatureContext, i: Index, j: Index) -> Array:
    return np.linalg.norm(np.cross(c.normal[i], c.normal[j]), axis=1)


@pairwise("onUnder")
def _on_under(c: FeatureContext, i: Index, j: Index) -> Array:
    tol = c.contact_tolerance
    top_i, top_j, bottom_i, bottom_j = top(c.p)[i], top(c.p)[j], bottom(c.p)[i], bottom(c.p)[j]
    on = (np.abs(bottom_i - top_j) <= tol) & footprint_contains(c.p, j, i, margin=tol)
    under = (np.abs(bottom_j - top_i) <= tol) & footprint_contains(c.p, i, j, margin=tol)
    return on.astype(float) - (under & ~on).astype(float)


@pairwise("verticalCentroidDistance")
def _vertical_centroid_distance(c: FeatureContext, i: Index, j: Index) -> Array:
    return c.p.centroid[i, 2] - c.p.centroid[j, 2]


@pairwise("areaRatio")
def _area_ratio(c: FeatureContext, i: Index, j: Index) -> Array:
    return _ratio(c.area[i], c.area[j])


@pairwise("elongationRatio")
def _elongation_ratio(c: FeatureContext, i: Index, j: Index) -> Array:
    return _ratio(c.elongation[i], c.elongation[j])


@pairwise("principalDirectionDifference")
def _principal_direction_difference(c: FeatureContext, i: Index, j: Index) -> Array:
    cos = np.abs(np.einsum("nk,nk->n", c.principal[i], c.principal[j]))
    return np.degrees(np.arccos(np.clip(cos, 0.0, 1.0)))


@pairwise("volumeRatio")
def _volume_ratio(c: FeatureContext, i: Index, j: Index) -> Array:
    return _ratio(c.volume[i], c.volume[j])


@pairwise("connectivity")
def _connectivity(c: FeatureContext, i: Index, j: Index) -> Array:
    return (box_gap(c.p, i, j) <= c.contact_tolerance).astype(float)


@pairwise("horizontalCentroidDistance")
def _horizontal_centroid_distance(c: FeatureContext, i: Index, j: Index) -> Array:
    return np.linalg.norm(c.p.centroid[i, :2] - c.p.centroid[j, :2], axis=1)


@pairwise("supportCentreDistanceDifference")
def _support_centre_distance_difference(c: FeatureContext, i: Index, j: Index) -> Array:
    return c.centre_distance[i] - c.centre_distance[j]


@pairwise("supportBorderDistanceDifference")
def _support_border_distance_difference(c: FeatureContext, i: Index, j: Index) -> Array:
    return c.border_distance[i] - c.border_distance[j]


@pairwise("lateralOffset")
def _lateral_offset(c: FeatureContext, i: Index, j: Index) -> Array:
    return _border_offsets(c, i, j)[0]


@pairwise("frontalOffset")
def _frontal_offset(c: FeatureContext, i: Index, j: Index) -> Array:
    return _border_offsets(c, i, j)[1]


def _border_offsets(c: FeatureContext, i: Index, j: Index) -> tuple[Array, Array]:
    """(left, ahead) offsets of j from i, for a person at the support border nearest i facing its centre (NaN
    without a support)."""
    forward, side = c.border_frames
    delta = c.p.centroid[j, :2] - c.p.centroid[i, :2]
    return np.einsum("nk,nk->n", delta, side[i]), np.einsum("nk,nk->n", delta, forward[i])


@pairwise("angleFromSupportCentre")
def _angle_from_support_centre(c: FeatureContext, i: Index, j: Index) -> Array:
    centre = c.support_centre[i, :2]
    a, b = c.p.centroid[i, :2] - centre, c.p.centroid[j, :2] - centre
    norm = np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        cos = np.einsum("nk,nk->n", a, b) / norm
    return np.where(norm > 0, np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))), np.nan)
