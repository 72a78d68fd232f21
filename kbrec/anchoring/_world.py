"""The world model: persistent anchors for the objects a robot has seen, and online recognition over them.

Each frame (published method, Sec. IV-B): (1) match detections to nearby anchors with the SVM similarity and the
Hungarian method, or by track id, creating anchors for the unmatched (:mod:`._association`); (2) build the scene
graph: the frame's anchors, then recursively every anchor within the context range of one already in the graph,
in view or not; (3) recognise the graph jointly with the CRF (local confidences in the unary) and store the result
in the anchors (:mod:`._graph`). Anchors that should be visible but are not detected, or that are not seen for
long, are retired. :class:`World` holds the state, runs these steps in order, keeps the change log and answers
the planner's questions (:mod:`._planner`).
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable
from dataclasses import replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from kbrec._random import RandomState
from kbrec.anchoring import _association as assoc
from kbrec.anchoring._detections import DetectionError, Detections, check_detections
from kbrec.anchoring._graph import expand, recognise
from kbrec.anchoring._matcher import AnchorMatcher
from kbrec.anchoring._planner import Change, nearest, objects_of, related
from kbrec.anchoring._records import Anchor, FrameResult, RecognisedObject, WorldParams
from kbrec.anchoring._table import AnchorTable
from kbrec.anchoring._train import train_matcher
from kbrec.domain import DomainModel
from kbrec.evaluation import extractor_for
from kbrec.geometry import Camera, Supports

__all__ = ["World"]


def _check_model(domain: DomainModel, model: Any) -> None:
    if model is not None and tuple(model.classes_) != domain.class_names:
        raise DetectionError(f"the model knows the classes {list(model.classes_)}, but the domain {domain.name} has "
                             f"{list(domain.class_names)}")


class World:
    """A robot's world model with online, context-based recognition (the published online method).

    Parameters
    ----------
    domain : DomainModel
    model : recogniser, optional
        A fitted CRF (or other recogniser on the domain's features) for joint recognition; None uses the local
        confidences alone (the published "Loc" baseline).
    matcher : AnchorMatcher
        The fitted similarity of detections and anchors (:func:`train_matcher`); :meth:`for_domain` trains one.
    params : WorldParams, optional

    Raises
    ------
    DetectionError
        The model knows other classes than the domain.
    TypeError
        No matcher.

    Examples
    --------
    >>> world = World(domain, crf, matcher=matcher)              # doctest: +SKIP
    >>> world = World.for_domain(domain, crf)                    # doctest: +SKIP
    >>> result = world.observe(detections, camera, timestamp=3.0)  # doctest: +SKIP
    >>> [(o.anchor_id, o.class_name) for o in result.objects]    # doctest: +SKIP
    """

    def __init__(self, domain: DomainModel, model: Any = None, *, matcher: AnchorMatcher,
                 params: WorldParams | None = None) -> None:
        _check_model(domain, model)
        if matcher is None:
            raise TypeError("World needs a fitted AnchorMatcher (matcher=train_matcher(domain)); "
                            "World.for_domain(domain, model) trains one")
        self.domain = domain
        self.model = model
        self.matcher = matcher
        self.params = params or WorldParams()
        self.class_names = domain.class_names
        self._extractor = extractor_for(model, domain) if model is not None else None
        self._table = AnchorTable(len(self.class_names), tuple(f.name for f in domain.features if f.measured))
        self._identities = assoc.Identities()
        self._support = assoc.FusedSupport()
        self._time: float | None = None
        self._class_iri = {c.name: c.iri for c in domain.classes}
        self._changes: deque[Change] = deque(maxlen=self.params.change_log)
        self._subscribers: list[Callable[[Change], None]] = []

    @classmethod
    def for_domain(cls, domain: DomainModel, model: Any = None, *, params: WorldParams | None = None,
                   random_state: RandomState = 0) -> World:
        """An empty world with a matcher trained on simulated pairs of the domain's synthetic scenes (about a
        second; :func:`train_matcher` with ``random_state``)."""
        _check_model(domain, model)  # before the training, not after it
        return cls(domain, model, matcher=train_matcher(domain, random_state=random_state), params=params)

    def with_params(self, **changes: Any) -> World:
        """A new, empty world with the same domain, model and matcher and changed parameters."""
        return World(self.domain, self.model, matcher=self.matcher, params=replace(self.params, **changes))

    # ------------------------------------------------------------------ queries
    def __len__(self) -> int:
        return int(self._table.alive[: self._table.size].sum())

    def _snapshot(self, i: int) -> Anchor:
        a, names = self._table, self.class_names
        dist = a.distribution[i]
        conf = None if a.n_conf[i] == 0 else {c: float(v) for c, v in zip(names, a.confidence[i])}
        label = int(a.label[i]) if a.label[i] >= 0 else int(np.argmax(dist))
        atypical = a.atypicality[i]
        known = np.isfinite(atypical)
        return Anchor(id=f"anchor-{a.serial[i]:06d}", class_name=names[label], probability=float(dist[label]),
                      distribution={c: float(v) for c, v in zip(names, dist)}, centroid=tuple(map(float, a.centroid[i])),
                      extents=tuple(map(float, a.extents[i])), axes=tuple(tuple(map(float, r)) for r in a.axes[i]),
                      confidence=conf, track=str(a.track[i]), first_seen=float(a.first_seen[i]),
                      last_seen=float(a.last_seen[i]), observations=int(a.n_obs[i]), misses=int(a.misses[i]),
                      features={n: float(a.measured(n)[i]) for n in a.names if np.isfinite(a.measured(n)[i])},
                      class_iri=self._class_iri[names[label]],
                      unknown=bool(self.params.reject and known.any() and atypical[known].min() > 1.0),
                      atypicality={c: float(v) for c, v, ok in zip(names, atypical, known) if ok} or None)

    def anchors(self) -> list[Anchor]:
        """Every anchor the world holds (not retired), oldest first."""
        return [self._snapshot(int(i)) for i in np.flatnonzero(self._table.alive[: self._table.size])]

    def anchor(self, anchor_id: str) -> Anchor:
        """The anchor with this id; KeyError if it was never created or is retired."""
        try:
            serial = int(anchor_id.rsplit("-", 1)[1])
        except (IndexError, ValueError):
            raise KeyError(f"no anchor {anchor_id!r}") from None
        a = self._table
        hit = np.flatnonzero((a.serial[: a.size] == serial) & a.alive[: a.size])
        if not len(hit):
            raise KeyError(f"no anchor {anchor_id!r} (never created, or retired)")
        return self._snapshot(int(hit[0]))

    @property
    def support(self) -> Supports:
        """The support surface fused over all frames (convex hull of every polygon seen), or none."""
        return self._support.supports()

    # ------------------------------------------------------------------ one frame
    def observe(self, detections: Detections, camera: Camera, timestamp: float | None = None) -> FrameResult:
        """Anchor, relate and recognise one frame of detections seen from ``camera``.

        Raises
        ------
        DetectionError
            The frame is malformed (shapes, confidence length) or its timestamp is before the previous frame's;
            the world is left exactly as it was.
        """
        start = time.perf_counter()
        det, notes, kept = check_detections(detections, len(self.class_names))
        try:
            t = (0.0 if self._time is None else self._time + 1.0) if timestamp is None else float(timestamp)
        except (TypeError, ValueError):
            raise DetectionError(f"timestamp {timestamp!r} is not a number of seconds (the world is unchanged)") from None
        if not np.isfinite(t):
            raise DetectionError(f"timestamp {timestamp!r} is not a finite number")
        if self._time is not None and t < self._time:
            raise DetectionError(f"timestamp {t} is before the previous frame's {self._time}; frames must come in time order "
                                 "(the world is unchanged)")
        self._time = t
        a, ident, p = self._table, self._identities, self.params
        self._support = assoc.fuse_support(self._support, det)
        nodes = assoc.match(a, det, ident.tracks, self.matcher, p)
        new = nodes < 0
        nodes[new] = assoc.create(a, ident, int(new.sum()), t)
        assoc.fuse(a, det, nodes, t, ident.tracks, p)
        nodes, new, merged = assoc.merge_duplicates(a, nodes, new, p)
        retired = assoc.anchor_ids(a, merged) + assoc.anchor_ids(a, assoc.retire(a, camera, nodes, t, ident.tracks, p))
        context = expand(a, nodes, self.domain, p) if p.use_context else np.zeros(0, np.intp)
        graph_nodes = np.concatenate([nodes, context])
        ids = assoc.anchor_ids(a, graph_nodes)
        rec = recognise(a, graph_nodes, ids, domain=self.domain, model=self.model, extractor=self._extractor,
                        support=self.support, params=p)
        proba, labels, n = rec.proba, rec.labels, len(nodes)
        a.distribution[graph_nodes] = proba
        a.label[graph_nodes] = labels
        a.atypicality[graph_nodes] = rec.atypicality
        objects = tuple(RecognisedObject(int(kept[i]), ids[i], self.class_names[labels[i]], float(proba[i, labels[i]]),
                                         tuple(map(float, proba[i])), bool(new[i])) for i in range(n))
        result = FrameResult(t, objects, tuple(ids[n:]), tuple((ids[i], ids[j]) for i, j in rec.edges),
                             tuple(ids[i] for i in range(n) if new[i]), tuple(retired), kept,
                             tuple([*notes, *rec.notes]), time.perf_counter() - start, self.class_names)
        self._record(result, nodes, new)
        assoc.compact(a, ident)
        return result

    def _record(self, result: FrameResult, observed: NDArray[np.intp], new: NDArray[np.bool_]) -> None:
        """Log the frame's changes and tell the subscribers: new and updated anchors, then retired ones."""
        a = self._table
        events = [Change("new" if is_new else "updated", self._snapshot(int(i)), result.timestamp)
                  for i, is_new in zip(observed, new)]
        if result.retired:
            serials = {int(r.rsplit("-", 1)[1]) for r in result.retired}
            gone = [int(i) for i in np.flatnonzero(np.isin(a.serial[: a.size], list(serials)))]
            events += [Change("retired", self._snapshot(i), result.timestamp) for i in gone]
        self._changes.extend(events)
        for callback in list(self._subscribers):
            for event in events:
                callback(event)

    # ------------------------------------------------------------------ the planner's questions
    def subscribe(self, callback: Callable[[Change], None]) -> Callable[[], None]:
        """Call ``callback(change)`` for every new, updated and retired anchor from now on; returns an unsubscribe
        function."""
        self._subscribers.append(callback)
        return lambda: self._subscribers.remove(callback) if callback in self._subscribers else None

    def changed_since(self, t: float) -> list[Change]:
        """Changes (new, updated, retired) from time ``t`` on (inclusive), in time order; the log keeps the last
        ``params.change_log``."""
        return sorted((c for c in self._changes if c.timestamp >= t), key=lambda c: c.timestamp)

    def objects(self, class_name_or_iri: str, min_probability: float = 0.0) -> list[tuple[Anchor, float]]:
        """Anchors of the class or its subclasses with at least ``min_probability`` (summed over the subclasses),
        most probable first, as (anchor, probability)."""
        return objects_of(self, class_name_or_iri, min_probability)

    def on(self, anchor_id: str) -> list[Anchor]:
        """What stands on the anchor."""
        return related(self, anchor_id, "on")

    def under(self, anchor_id: str) -> list[Anchor]:
        """What is under the anchor."""
        return related(self, anchor_id, "under")

    def near(self, anchor_id: str) -> list[Anchor]:
        """What is within the context range of the anchor."""
        return related(self, anchor_id, "near")

    def related(self, anchor_id: str, relation: str) -> list[Anchor]:
        """Anchors standing in ``relation`` (on, under, near, left, right, behind, front) to the anchor: "left" are
        those to its left, seen from the support border nearest it."""
        return related(self, anchor_id, relation)

    def nearest(self, class_name_or_iri: str, point: tuple[float, float, float], *,
                min_probability: float = 0.5) -> tuple[Anchor, float] | None:
        """The nearest anchor of the class to ``point`` and its distance, or None."""
        return nearest(self, class_name_or_iri, point, min_probability=min_probability)
