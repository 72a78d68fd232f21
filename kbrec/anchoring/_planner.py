"""Questions a task planner asks the world model, answered in Python without SPARQL: objects of a class (its
subclasses included) with a minimum probability, what is on / under / near an object, the nearest object of a
class, what changed since a time. Answers are :class:`Anchor` snapshots (class IRI, probability, geometry)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from kbrec.anchoring._records import Anchor
from kbrec.domain import DomainModel
from kbrec.geometry import Primitives, Supports, box_gap
from kbrec.scenes import SceneBatch

__all__ = ["Change", "WorldView", "anchors_to_batch", "class_probability", "objects_of", "related", "nearest"]


class WorldView(Protocol):
    """What the planner's questions read of a world model (:class:`kbrec.World` is one): its anchors, its domain
    and classes, and its fused support."""

    domain: DomainModel
    class_names: tuple[str, ...]

    @property
    def support(self) -> Supports: ...

    def anchors(self) -> list[Anchor]: ...


@dataclass(frozen=True)
class Change:
    """One change of the world: ``kind`` is "new", "updated" or "retired"; ``anchor`` the snapshot (the last one
    for a retired anchor)."""

    kind: str
    anchor: Anchor
    timestamp: float


def class_probability(world: WorldView, anchor: Anchor, class_name_or_iri: str) -> float:
    """Probability that the anchor is of the class: the sum over the recognised classes below it (itself included)."""
    target = world.domain.resolve_class(class_name_or_iri).iri
    return float(sum(p for name, p in anchor.distribution.items()
                     if target in world.domain.ancestors(world.domain.resolve_class(name).iri)))


def objects_of(world: WorldView, class_name_or_iri: str, min_probability: float = 0.0) -> list[tuple[Anchor, float]]:
    """Anchors that are of the class (or a subclass) with at least ``min_probability``, most probable first."""
    out = [(a, class_probability(world, a, class_name_or_iri)) for a in world.anchors()]
    out = [(a, p) for a, p in out if p >= min_probability and p > 0]
    return sorted(out, key=lambda ap: -ap[1])


def anchors_to_batch(anchors: list[Anchor], class_names: tuple[str, ...], support: Supports) -> SceneBatch:
    """The anchors as one unlabelled scene on ``support``: the input of the pair geometry (relations, context edges)."""
    n = len(anchors)
    prims = Primitives(np.array([a.centroid for a in anchors], float).reshape(n, 3),
                       np.array([a.axes for a in anchors], float).reshape(n, 3, 3),
                       np.array([a.extents for a in anchors], float).reshape(n, 3), np.zeros(n, bool), np.full(n, np.nan))
    return SceneBatch.one_scene(scene_id="world", primitives=prims, object_ids=[a.id for a in anchors], supports=support,
                                class_names=tuple(class_names))


def related(world: WorldView, anchor_id: str, relation: str) -> list[Anchor]:
    """Anchors standing in ``relation`` to the given one: "on" (what is on it), "under" (what is under it), "near",
    "left" / "right" / "behind" / "front" (of it), with the geometry the synthetic scenes use."""
    from kbrec.synth import RELATION_KINDS, relation_holds

    if relation not in RELATION_KINDS.values():
        raise ValueError(f"relation not supported: {relation!r}; use {', '.join(RELATION_KINDS.values())}")
    anchors = world.anchors()
    ids = [a.id for a in anchors]
    if anchor_id not in ids:
        raise KeyError(f"no anchor {anchor_id!r} (never created, or retired)")
    j = ids.index(anchor_id)
    others = np.array([i for i in range(len(anchors)) if i != j], dtype=np.int64)
    if not len(others):
        return []
    batch = anchors_to_batch(anchors, world.class_names, world.support)
    close = box_gap(batch.primitives, others, np.full(len(others), j)) <= world.domain.context_range
    others = others[close]
    holds = relation_holds(batch, others, np.full(len(others), j), np.full(len(others), relation),
                           context_range=world.domain.context_range, contact_tolerance=world.domain.contact_tolerance)
    return [anchors[i] for i in others[holds]]


def nearest(world: WorldView, class_name_or_iri: str, point: tuple[float, float, float], *,
            min_probability: float = 0.5) -> tuple[Anchor, float] | None:
    """The anchor of the class (at least ``min_probability``) whose centroid is nearest ``point``, and the distance."""
    best = None
    for a, _ in objects_of(world, class_name_or_iri, min_probability):
        d = float(np.linalg.norm(np.asarray(a.centroid) - np.asarray(point, float)))
        if best is None or d < best[1]:
            best = (a, d)
    return best

