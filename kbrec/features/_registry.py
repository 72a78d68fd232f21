"""The registry binding each computation of the core ontology (``kbrec:centroidHeight`` ...) to its function.

Unary functions take a ``FeatureContext`` and return one value per node; pairwise functions take the context and
two node-index arrays and return one value per pair. A test checks that the registry and the core ontology's
``kbrec:Computation`` individuals are the same set.
"""

from __future__ import annotations

import functools
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from kbrec.geometry import (
    Primitives,
    Supports,
    border_distance,
    border_frame,
    bounding_box_area,
    elongation,
    horizontal_extents,
    main_normal,
    principal_axis,
    sorted_extents,
    volume,
)
from kbrec.kb import KBREC_NS

__all__ = ["FeatureContext", "UNARY", "PAIRWISE", "unary", "pairwise"]

Array = NDArray[np.float64]
Index = NDArray[np.intp]


class FeatureContext:
    """The geometry features are computed from, with derived quantities computed once and cached."""

    def __init__(self, primitives: Primitives, scene_of: NDArray[np.int64], supports: Supports, contact_tolerance: float) -> None:
        self.p = primitives
        self.scene_of = scene_of
        self.supports = supports
        self.contact_tolerance = contact_tolerance

    @functools.cached_property
    def sorted_extents(self) -> Array:
        return sorted_extents(self.p)

    @functools.cached_property
    def normal(self) -> Array:
        return main_normal(self.p)

    @functools.cached_property
    def principal(self) -> Array:
        return principal_axis(self.p)

    @functools.cached_property
    def area(self) -> Array:
        return bounding_box_area(self.p)

    @functools.cached_property
    def elongation(self) -> Array:
        return elongation(self.p)

    @functools.cached_property
    def volume(self) -> Array:
        return volume(self.p)

    @functools.cached_property
    def horizontal(self) -> tuple[Array, Array, Array]:
        return horizontal_extents(self.p)

    @functools.cached_property
    def support_centre(self) -> Array:
        """(n, 3) centre of each node's support; NaN for nodes of scenes without one."""
        return self.supports.centre[self.scene_of]

    @functools.cached_property
    def centre_distance(self) -> Array:
        return np.linalg.norm(self.p.centroid[:, :2] - self.support_centre[:, :2], axis=1)

    @functools.cached_property
    def border_distance(self) -> Array:
        out = np.full(len(self.p), np.nan)
        has = self.supports.present[self.scene_of]
        if np.any(has):
            out[has] = border_distance(self.p.centroid[has, :2], self.supports.polygon[self.scene_of[has]])
        return out

    @functools.cached_property
    def border_frames(self) -> tuple[Array, Array]:
        """(forward, left) unit vectors (n, 2) of a person at the support border nearest each node, facing the
        support's centre (``geometry.border_frame``); NaN for nodes of scenes without a support. Once per node, so
        that the offsets of every edge, read from either end, share it."""
        forward, left = np.full((len(self.p), 2), np.nan), np.full((len(self.p), 2), np.nan)
        has = np.isfinite(self.support_centre[:, 0])
        if np.any(has):
            forward[has], left[has] = border_frame(self.p.centroid[has, :2], self.supports.polygon[self.scene_of[has]])
        return forward, left


UNARY: dict[str, Callable[[FeatureContext], Array]] = {}
PAIRWISE: dict[str, Callable[[FeatureContext, Index, Index], Array]] = {}


def unary(name: str) -> Callable[[Callable[[FeatureContext], Array]], Callable[[FeatureContext], Array]]:
    """Register a unary computation under ``kbrec:<name>``."""
    def register(fn: Callable[[FeatureContext], Array]) -> Callable[[FeatureContext], Array]:
        UNARY[KBREC_NS + name] = fn
        return fn
    return register


def pairwise(name: str) -> Callable[[Callable[[FeatureContext, Index, Index], Array]], Callable[[FeatureContext, Index, Index], Array]]:
    """Register a pairwise computation under ``kbrec:<name>``."""
    def register(fn: Callable[[FeatureContext, Index, Index], Array]) -> Callable[[FeatureContext, Index, Index], Array]:
        PAIRWISE[KBREC_NS + name] = fn
        return fn
    return register
