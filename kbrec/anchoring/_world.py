"""The world model: persistent anchors for the objects a robot has seen, and online recognition over them.

Each frame (published method, Sec. IV-B): (1) match detections to nearby anchors with the SVM similarity and the
Hungarian method, or by track id, creating anchors for the unmatched; (2) build the scene graph: the frame's
anchors, then recursively every anchor within the context range of one already in the graph, in view or not;
(3) recognise the graph jointly with the CRF (local confidences in the unary) and store the result in the anchors.
Anchors that should be visible but are not detected, or that are not seen for long, are retired.
"""

from __future__ import annotations

import time
import warnings
from collections import deque
from collections.abc import Callable
from dataclasses import replace
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import linear_sum_assignment
from scipy.spatial import ConvexHull, QhullError, cKDTree

from kbrec._errors import ConvergenceWarning
from kbrec.anchoring._detections import DetectionError, Detections, check_detections
from kbrec.anchoring._matcher import AnchorMatcher, pair_features
from kbrec.anchoring._planner import Change, nearest, objects_of, related
from kbrec.anchoring._records import Anchor, FrameResult, RecognisedObject, WorldParams
from kbrec.anchoring._table import AnchorTable, inside_share
from kbrec.domain import DomainModel
from kbrec.evaluation import extractor_for
from kbrec.geometry import Camera, Primitives, Supports, box_gap, pair_radius_cutoff
from kbrec.scenes import SceneBatch

__all__ = ["World"]

Array = NDArray[np.float64]


class World:
    """A robot's world model with online, context-based recognition (the published online method).

    Parameters
    ----------
    domain : DomainModel
    model : recogniser, optional
        A fitted CRF (or other recogniser on the domain's features) for joint recognition; None uses the local
        confidences alone (the published "Loc" baseline).
    matcher : AnchorMatcher, optional
        The similarity of detections and anchors; by default one trained on simulated pairs of the domain's
        synthetic scenes (about a second).
    params : WorldParams, optional

    Examples
    --------
    >>> world = World(domain, crf, matcher=matcher)              # doctest: +SKIP
    >>> result = world.observe(detections, camera, timestamp=3.0)  # doctest: +SKIP
    >>> [(o.anchor_id, o.class_name) for o in result.objects]    # doctest: +SKIP
    """

    def __init__(self, domain: DomainModel, model: Any = None, *, matcher: AnchorMatcher | None = None,
                 params: WorldParams | None = None) -> None:
        self.domain = domain
        self.model = model
        self.params = params or WorldParams()
        self.class_names = domain.class_names
        if model is not None and tuple(model.classes_) != self.class_names:
            raise DetectionError(f"the model knows the classes {list(model.classes_)}, but the domain {domain.name} has "
                                 f"{list(self.class_names)}")
        if matcher is None:
            from kbrec.anchoring._train import train_matcher

            matcher = train_matcher(domain, random_state=0)
        self.matcher = matcher
        self._extractor = extractor_for(model, domain) if model is not None else None
        measured = tuple(f.name for f in domain.features if f.measured)
        self._a = AnchorTable(len(self.class_names), measured)
        self._serial = 0
        self._time: float | None = None
        self._support_points = np.zeros((0, 2))
        self._support_height = np.nan
        self._support_polygon: Array | None = None
        self._tracks: dict[str, int] = {}
        self._last_warnings: list[str] = []
        self._class_iri = {c.name: c.iri for c in domain.classes}
        self._changes: deque[Change] = deque(maxlen=self.params.change_log)
        self._subscribers: list[Callable[[Change], None]] = []

    # ------------------------------------------------------------------ queries
    def __len__(self) -> int:
        return int(self._a.alive[: self._a.size].sum())

    def _ids(self, index: NDArray[np.intp]) -> list[str]:
        return [f"anchor-{s:06d}" for s in self._a.serial[index]]

    def _snapshot(self, i: int) -> Anchor:
        a, names = self._a, self.class_names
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
        return [self._snapshot(int(i)) for i in np.flatnonzero(self._a.alive[: self._a.size])]

    def anchor(self, anchor_id: str) -> Anchor:
        try:
            serial = int(anchor_id.rsplit("-", 1)[1])
        except (IndexError, ValueError):
            raise KeyError(f"no anchor {anchor_id!r}") from None
        hit = np.flatnonzero((self._a.serial[: self._a.size] == serial) & self._a.alive[: self._a.size])
        if not len(hit):
            raise KeyError(f"no anchor {anchor_id!r} (never created, or retired)")
        return self._snapshot(int(hit[0]))

    @property
    def support(self) -> Supports:
        """The support surface fused over all frames (convex hull of every polygon seen), or none."""
        if self._support_polygon is None:
            return Supports.none(1)
        poly = self._support_polygon
        return Supports(np.array([[*poly.mean(axis=0), self._support_height]]), poly[None])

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
        self._fuse_support(det)
        a = self._a
        match, new = self._match(det)
        self._update(det, match, t)
        merged = self._merge_duplicates(match, new)
        retired = merged + self._forget(camera, match, t)
        nodes = match.copy()
        context = self._expand(nodes) if self.params.use_context else np.zeros(0, np.intp)
        graph_nodes = np.concatenate([nodes, context])
        self._last_warnings = []
        proba, labels, edges, atypical = self._recognise(graph_nodes)
        notes.extend(self._last_warnings)
        a.distribution[graph_nodes] = proba
        a.label[graph_nodes] = labels
        a.atypicality[graph_nodes] = atypical
        ids = self._ids(graph_nodes)
        objects = tuple(RecognisedObject(int(kept[i]), ids[i], self.class_names[labels[i]], float(proba[i, labels[i]]),
                                         tuple(map(float, proba[i])), bool(new[i])) for i in range(len(nodes)))
        result = FrameResult(t, objects, tuple(ids[len(nodes):]), tuple((ids[i], ids[j]) for i, j in edges),
                             tuple(ids[i] for i in range(len(nodes)) if new[i]), tuple(retired), kept, tuple(notes),
                             time.perf_counter() - start, self.class_names)
        self._record(result, graph_nodes[: len(nodes)], new)
        if a.size > 1024 and (~a.alive[: a.size]).sum() > a.size // 2:
            a.compact()
            self._tracks = {str(a.track[i]): int(i) for i in np.flatnonzero(a.alive[: a.size]) if a.track[i]}
        return result

    def _record(self, result: FrameResult, observed: NDArray[np.intp], new: NDArray[np.bool_]) -> None:
        """Log the frame's changes and tell the subscribers: new and updated anchors, then retired ones."""
        a = self._a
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

    def changed_since(self, t: float) -> list[Change]:
        """Changes (new, updated, retired) from time ``t`` on (inclusive), in time order; the log keeps the last
        ``params.change_log``."""
        return sorted((c for c in self._changes if c.timestamp >= t), key=lambda c: c.timestamp)

    def _fuse_support(self, det: Detections) -> None:
        if det.support_polygon is None:
            return
        pts = np.concatenate([self._support_points, det.support_polygon])
        try:
            hull = ConvexHull(pts)
        except (QhullError, ValueError):
            return
        self._support_points = pts[hull.vertices]
        self._support_polygon = self._support_points  # ConvexHull gives 2-D vertices counter-clockwise
        h = float(det.support_centre[2])
        self._support_height = h if not np.isfinite(self._support_height) else 0.8 * self._support_height + 0.2 * h

    def _match(self, det: Detections) -> tuple[NDArray[np.intp], NDArray[np.bool_]]:
        """Anchor index for every detection (existing or newly created) and which are new."""
        a, n = self._a, len(det)
        match = np.full(n, -1, dtype=np.intp)
        if det.track_ids is not None:
            for i, tr in enumerate(det.track_ids):
                j = self._tracks.get(str(tr)) if tr else None
                if j is not None and a.alive[j] and j not in match:
                    match[i] = j
        pending = np.flatnonzero(match < 0)
        alive = np.flatnonzero(a.alive[: a.size])
        alive = alive[~np.isin(alive, match)]
        if len(pending) and len(alive):
            tree = cKDTree(a.centroid[alive])
            lists = tree.query_ball_point(det.centroid[pending], r=self.params.gate)
            rows = np.repeat(np.arange(len(pending)), [len(x) for x in lists])
            if len(rows):
                cand = alive[np.concatenate([np.asarray(x, dtype=np.intp) for x in lists])]
                conf_a = np.where(a.n_conf[cand, None] > 0, a.confidence[cand], np.nan)
                conf_d = None if det.confidence is None else det.confidence[pending[rows]]
                feats = pair_features(det.centroid[pending[rows]], det.extents[pending[rows]], conf_d,
                                      a.centroid[cand], a.extents[cand], conf_a)
                similarity = self.matcher.predict_proba(feats)
                cols, col_of = np.unique(cand, return_inverse=True)
                cost = np.full((len(pending), len(cols)), 2.0)
                # 1 - similarity, with the distance as a tie-breaker where the SVM is equally sure of several anchors.
                cost[rows, col_of] = 1.0 - similarity + 1e-3 * feats[:, 0] / self.params.gate
                r, c = linear_sum_assignment(cost)
                good = cost[r, c] <= 1.0 - self.params.min_similarity
                match[pending[r[good]]] = cols[c[good]]
        new = match < 0
        n_new = int(new.sum())
        if n_new:
            a.grow(a.size + n_new)
            idx = np.arange(a.size, a.size + n_new)
            a.size += n_new
            a.serial[idx] = np.arange(self._serial, self._serial + n_new)
            self._serial += n_new
            a.alive[idx] = True
            a.first_seen[idx] = self._time
            a.n_obs[idx] = 0
            match[new] = idx
        return match, new

    def _update(self, det: Detections, match: NDArray[np.intp], t: float) -> None:
        """Fuse each detection into its anchor: running means over ``fusion_window`` observations."""
        a = self._a
        a.n_obs[match] += 1
        w = 1.0 / np.minimum(a.n_obs[match], self.params.fusion_window)
        a.centroid[match] += w[:, None] * (det.centroid - a.centroid[match])
        a.extents[match] += w[:, None] * (det.extents - a.extents[match])
        a.axes[match] = det.axes
        if det.confidence is not None:
            has = np.isfinite(det.confidence).all(axis=1)
            j = match[has]
            a.n_conf[j] += 1
            wc = 1.0 / np.minimum(a.n_conf[j], self.params.fusion_window)
            old = np.where(a.n_conf[j, None] > 1, a.confidence[j], 0.0)
            a.confidence[j] = old + wc[:, None] * (det.confidence[has] - old)
        for name, values in det.measured.items():
            if name in a.names:
                col = a.measured(name)
                ok = np.isfinite(values)
                j = match[ok]
                old = np.where(np.isfinite(col[j]), col[j], values[ok])
                col[j] = old + w[ok] * (values[ok] - old)
        a.last_seen[match] = t
        a.misses[match] = 0
        if det.track_ids is not None:
            for i, tr in zip(match, det.track_ids):
                if tr:
                    a.track[i] = str(tr)
                    self._tracks[str(tr)] = int(i)

    def _merge_duplicates(self, match: NDArray[np.intp], new: NDArray[np.bool_]) -> list[str]:
        """Fold anchors that turn out to be the same object as one observed now into the older of the two: a box
        mostly inside the other (``merge_overlap`` of its volume, e.g. an early partial view of a plate inside the
        plate's later, fuller box)."""
        a = self._a
        alive = np.flatnonzero(a.alive[: a.size])
        others = alive[~np.isin(alive, match)]
        if not len(others) or not len(match):
            return []
        lists = cKDTree(a.centroid[others]).query_ball_point(a.centroid[match], r=self.params.gate)
        gone: list[int] = []
        blocked = np.zeros(a.size, bool)  # anchors that now stand for a detection of this frame
        for slot, (m, near) in enumerate(zip(match, lists)):
            cand = others[np.asarray(near, dtype=np.intp)] if near else np.zeros(0, np.intp)
            cand = cand[a.alive[cand] & ~blocked[cand]]
            if not len(cand):
                continue
            overlap = np.maximum(inside_share(a, cand, int(m)), inside_share(a, np.full(len(cand), m), cand))
            hit = np.flatnonzero(overlap >= self.params.merge_overlap)
            if not len(hit):
                continue
            c = int(cand[hit[np.argmax(overlap[hit])]])
            keep, drop = (c, int(m)) if a.first_seen[c] <= a.first_seen[m] else (int(m), c)
            # The survivor takes the fresh geometry and pools the observations and confidences of both.
            a.centroid[keep], a.extents[keep], a.axes[keep] = a.centroid[m], a.extents[m], a.axes[m]
            total = a.n_conf[keep] + a.n_conf[drop]
            if total:
                ck = np.where(a.n_conf[keep] > 0, a.confidence[keep], 0.0)
                cd = np.where(a.n_conf[drop] > 0, a.confidence[drop], 0.0)
                a.confidence[keep] = (a.n_conf[keep] * ck + a.n_conf[drop] * cd) / total
            a.n_conf[keep] = total
            a.n_obs[keep] += a.n_obs[drop]
            a.first_seen[keep] = min(a.first_seen[keep], a.first_seen[drop])
            a.last_seen[keep] = max(a.last_seen[keep], a.last_seen[drop])
            a.misses[keep] = 0
            if not a.track[keep] and a.track[drop]:
                a.track[keep] = a.track[drop]
            a.alive[drop] = False
            blocked[keep] = True
            match[slot] = keep
            new[slot] = bool(new[slot]) and keep == m
            gone.append(drop)
        return self._ids(np.array(gone, dtype=np.intp)) if gone else []

    def _forget(self, camera: Camera, match: NDArray[np.intp], t: float) -> list[str]:
        """Count misses of anchors that should have been seen; retire the missed and the long unseen."""
        a = self._a
        alive = np.flatnonzero(a.alive[: a.size])
        unseen = alive[~np.isin(alive, match)]
        if len(unseen):
            expected = camera.in_view(a.centroid[unseen], margin=self.params.view_margin)
            a.misses[unseen[expected]] += 1
        gone = alive[(a.misses[alive] >= self.params.miss_limit) | (t - a.last_seen[alive] > self.params.max_unseen)]
        if not len(gone):
            return []
        a.alive[gone] = False
        for i in gone:
            if a.track[i] and self._tracks.get(str(a.track[i])) == int(i):
                del self._tracks[str(a.track[i])]
        return self._ids(gone)

    def _primitives(self) -> Primitives:
        a, n = self._a, self._a.size
        return Primitives(a.centroid[:n], a.axes[:n], a.extents[:n], np.zeros(n, bool), np.full(n, np.nan))

    def _expand(self, nodes: NDArray[np.intp]) -> NDArray[np.intp]:
        """Anchors reachable from ``nodes`` through steps of at most the context range (box gap), in or out of view."""
        a = self._a
        alive = np.flatnonzero(a.alive[: a.size])
        if not len(nodes) or len(alive) <= len(nodes):
            return np.zeros(0, np.intp)
        confirmed = alive[a.n_obs[alive] >= self.params.min_context_observations]
        alive = np.union1d(confirmed, nodes)
        prims = self._primitives()
        reach = pair_radius_cutoff(prims.take(alive))
        radius = self.domain.context_range + 2.0 * float(reach.max())
        tree = cKDTree(a.centroid[alive])
        in_graph = np.zeros(a.size, bool)
        in_graph[nodes] = True
        frontier, found = nodes, []
        while len(frontier):
            lists = tree.query_ball_point(a.centroid[frontier], r=radius)
            rows = np.repeat(frontier, [len(x) for x in lists])
            if not len(rows):
                break
            cand = alive[np.concatenate([np.asarray(x, dtype=np.intp) for x in lists])]
            fresh = ~in_graph[cand]
            rows, cand = rows[fresh], cand[fresh]
            if not len(cand):
                break
            close = box_gap(prims, rows, cand) <= self.domain.context_range
            new = np.unique(cand[close])
            in_graph[new] = True
            found.append(new)
            frontier = new
        return np.concatenate(found) if found else np.zeros(0, np.intp)

    def _recognise(self, nodes: NDArray[np.intp]) -> tuple[Array, NDArray[np.int64], NDArray[np.int64], Array]:
        """(marginals, MAP labels, edges as local index pairs, per-class atypicality or NaN) of the scene graph over
        ``nodes``."""
        a, k, m = self._a, len(self.class_names), len(nodes)
        if m == 0:
            return np.zeros((0, k)), np.zeros(0, np.int64), np.zeros((0, 2), np.int64), np.zeros((0, k))
        conf = np.where(a.n_conf[nodes, None] > 0, a.confidence[nodes], np.nan)
        if self.model is None:
            proba = np.where(np.isfinite(conf), conf, 1.0 / k)
            proba /= proba.sum(axis=1, keepdims=True)
            from kbrec.features import context_edges

            edges = context_edges(np.array([0, m]), self._primitives().take(nodes), self.domain.context_range,
                                  max_neighbours=self.domain.context_neighbours)
            return proba, np.argmax(proba, axis=1), edges, np.full((m, k), np.nan)
        batch = SceneBatch.one_scene(
            scene_id="frame", primitives=self._primitives().take(nodes), object_ids=self._ids(nodes),
            measured={name: a.measured(name)[nodes] for name in a.names},
            confidence=conf if self.params.use_confidence and bool(np.isfinite(conf).any()) else None,
            track_ids=np.asarray(a.track[nodes], dtype=str), supports=self.support, class_names=self.class_names)
        graphs = self._extractor.transform(batch)
        with warnings.catch_warnings(record=True) as caught:  # reported in the frame's notes, not once per frame
            warnings.simplefilter("always", ConvergenceWarning)
            proba = self.model.predict_proba(graphs)
        self._last_warnings = [str(w.message) for w in caught if issubclass(w.category, ConvergenceWarning)]
        # Labels are the marginals' argmax: one inference per frame (max-product BP rarely converges on these dense
        # table graphs, and the marginals are what the anchors keep).
        atypical = self.model.class_atypicality(graphs) if hasattr(self.model, "class_atypicality") else np.full((m, k), np.nan)
        return proba, np.argmax(proba, axis=1).astype(np.int64), graphs.edges, atypical

    def with_params(self, **changes: Any) -> World:
        """A new, empty world with the same domain, model and matcher and changed parameters."""
        return World(self.domain, self.model, matcher=self.matcher, params=replace(self.params, **changes))
