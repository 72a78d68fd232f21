"""Attributes measured from a segment's points, keyed by the ontology property they measure (the home domain's
planarity and colour variation). Each function takes the prepared cloud, the segment's point indices and the
segmentation parameters, and returns a number or NaN when the points cannot tell."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from kbrec.perception._cloud import Cloud
from kbrec.perception._params import SegmentationParams
from kbrec.perception._prepare import ransac_plane

__all__ = ["MEASUREMENTS", "planarity", "hue_variation", "hue", "hue_or_grey", "similar_hue"]


def planarity(cloud: Cloud, index: NDArray[np.intp], params: SegmentationParams) -> float:
    """Fraction of the points within RANSAC distance of the segment's best plane: 1 = all on one plane."""
    if len(index) < 10:
        return float("nan")
    found = ransac_plane(cloud.points[index], params.ransac_distance, 100, np.random.default_rng(0))
    return float(found[2].mean()) if found is not None else float("nan")


def hue(rgb: NDArray[np.float64]) -> NDArray[np.float64]:
    """Hue of RGB colours in [0, 1) (fraction of the hue circle)."""
    r, g, b = rgb[:, 0], rgb[:, 1], rgb[:, 2]
    mx, mn = np.maximum(np.maximum(r, g), b), np.minimum(np.minimum(r, g), b)  # column-wise: fast on (n, 3)
    delta = np.where(mx > mn, mx - mn, 1.0)
    h = np.where(mx == r, (g - b) / delta, np.where(mx == g, 2.0 + (b - r) / delta, 4.0 + (r - g) / delta))
    return np.mod(h / 6.0, 1.0)


def hue_or_grey(rgb: NDArray[np.float64]) -> NDArray[np.float64]:
    """Hue of RGB colours in [0, 1), NaN for grey ones (too little saturation to have a hue): what
    :func:`similar_hue` compares."""
    r, g, b = rgb[:, 0], rgb[:, 1], rgb[:, 2]
    grey = np.maximum(np.maximum(r, g), b) - np.minimum(np.minimum(r, g), b) < 0.08
    return np.where(grey, np.nan, hue(rgb))


def similar_hue(hues: NDArray[np.float64], first: NDArray[np.intp], second: NDArray[np.intp],
                threshold: float) -> NDArray[np.bool_]:
    """Which pairs of points (``first[i]``, ``second[i]``) may join one segment by colour: hues (of
    :func:`hue_or_grey`) closer than ``threshold`` round the hue circle, or either point grey."""
    dh = np.abs(hues[first] - hues[second])
    with np.errstate(invalid="ignore"):
        return ~(np.minimum(dh, 1.0 - dh) >= threshold)  # NaN (a grey point) compares False: similar


def hue_variation(cloud: Cloud, index: NDArray[np.intp], params: SegmentationParams) -> float:
    """Circular standard deviation of the points' hue as a fraction of the hue circle (ontology: hasColorVariation);
    NaN without colours. Grey points (no saturation) carry no hue and are left out."""
    if cloud.colors is None or len(index) == 0:
        return float("nan")
    rgb = cloud.colors[index]
    saturated = (rgb.max(axis=1) - rgb.min(axis=1)) > 0.05
    if saturated.sum() < 5:
        return float("nan")
    angle = 2 * np.pi * hue(rgb[saturated])
    r = np.hypot(np.cos(angle).mean(), np.sin(angle).mean())
    return float(np.sqrt(-2.0 * np.log(max(r, 1e-12))) / (2 * np.pi))


MEASUREMENTS: dict[str, Callable[[Cloud, NDArray[np.intp], SegmentationParams], float]] = {
    "hasPlanarity": planarity,
    "hasColorVariation": hue_variation,
}
"""Measurement functions keyed by the local name of the ontology property they measure."""
