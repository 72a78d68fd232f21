"""Association: which anchor each detection of a frame is, and folding the frame into the anchor table.

The steps of one frame, in the order :meth:`World.observe` calls them (published method, Sec. IV-B):
:func:`match` (track ids first, then k-d tree gating, the SVM similarity and the Hungarian method),
:func:`create` (anchors for the unmatched), :func:`fuse` (running means of geometry, confidences and measured
features), :func:`merge_duplicates` (an anchor that turns out to be the same object as one seen now),
:func:`retire` (anchors missed while in view, or unseen for long) and, now and then, :func:`compact`.
:func:`fuse_support` pools the support surfaces of all frames.

They are plain functions over an :class:`AnchorTable`: the only other state they keep is :class:`Identities`
(track ids and the next serial number) and :class:`FusedSupport`, both passed in explicitly, so each step can be
tested on its own and the world model stays a thin holder of state.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import linear_sum_assignment
from scipy.spatial import ConvexHull, QhullError, cKDTree

from kbrec.anchoring._detections import Detections
from kbrec.anchoring._matcher import AnchorMatcher, pair_features
from kbrec.anchoring._records import WorldParams
from kbrec.anchoring._table import AnchorTable, inside_share
from kbrec.geometry import Camera, Supports

__all__ = ["FusedSupport", "Identities", "anchor_ids", "compact", "create", "fuse", "fuse_support", "match",
           "merge_duplicates", "retire"]

Array = NDArray[np.float64]
Rows = NDArray[np.intp]


@dataclass(kw_only=True, slots=True)
class Identities:
    """What names the anchors: the row of the anchor each track id last named, and the next anchor serial.

    Attributes
    ----------
    tracks : dict of str to int, default={}
        Track id (of the detector's tracker) → row of its anchor in the table.
    next_serial : int, default=0
        Serial number of the next anchor created (anchor ids are ``anchor-{serial:06d}``, never reused).
    """

    tracks: dict[str, int] = field(default_factory=dict)
    next_serial: int = 0


@dataclass(frozen=True, kw_only=True, slots=True)
class FusedSupport:
    """The support surface fused over frames: the convex hull of every support polygon seen, and a running height.

    Attributes
    ----------
    points : ndarray of shape (n_vertices, 2), default=empty
        The hull's vertices, counter-clockwise; empty until a frame brings a support polygon.
    height : float, default=nan
        Exponential mean (weight 0.2 for each new frame) of the support centres' heights.
    """

    points: Array = field(default_factory=lambda: np.zeros((0, 2)))
    height: float = np.nan

    def supports(self) -> Supports:
        """The fused surface as one support (its centre at the hull's vertex mean), or none before any polygon."""
        if not len(self.points):
            return Supports.none(1)
        return Supports(np.array([[*self.points.mean(axis=0), self.height]]), self.points[None])


def anchor_ids(table: AnchorTable, rows: Rows) -> list[str]:
    """The public ids (``anchor-000042``) of the anchors in ``rows``."""
    return [f"anchor-{s:06d}" for s in table.serial[rows]]


def fuse_support(support: FusedSupport, det: Detections) -> FusedSupport:
    """``support`` grown by the frame's support polygon (unchanged if the frame has none or it is degenerate)."""
    if det.support_polygon is None:
        return support
    pts = np.concatenate([support.points, det.support_polygon])
    try:
        hull = ConvexHull(pts)
    except (QhullError, ValueError):
        return support
    h = float(det.support_centre[2])
    height = h if not np.isfinite(support.height) else 0.8 * support.height + 0.2 * h
    return FusedSupport(points=pts[hull.vertices], height=height)  # ConvexHull gives 2-D vertices counter-clockwise


def match(table: AnchorTable, det: Detections, tracks: dict[str, int], matcher: AnchorMatcher,
          params: WorldParams) -> Rows:
    """Row of the existing anchor each detection is, or -1 for a new object.

    A detection whose track id names a live anchor is that anchor. The others are compared, by the matcher's
    similarity, with the remaining live anchors within ``params.gate`` of them, and assigned one to one by the
    Hungarian method; an assignment below ``params.min_similarity`` is no match.
    """
    a, n = table, len(det)
    rows = np.full(n, -1, dtype=np.intp)
    if det.track_ids is not None:
        for i, tr in enumerate(det.track_ids):
            j = tracks.get(str(tr)) if tr else None
            if j is not None and a.alive[j] and j not in rows:
                rows[i] = j
    pending = np.flatnonzero(rows < 0)
    alive = np.flatnonzero(a.alive[: a.size])
    alive = alive[~np.isin(alive, rows)]
    if not len(pending) or not len(alive):
        return rows
    lists = cKDTree(a.centroid[alive]).query_ball_point(det.centroid[pending], r=params.gate)
    pair_row = np.repeat(np.arange(len(pending)), [len(x) for x in lists])
    if not len(pair_row):
        return rows
    cand = alive[np.concatenate([np.asarray(x, dtype=np.intp) for x in lists])]
    conf_a = np.where(a.n_conf[cand, None] > 0, a.confidence[cand], np.nan)
    conf_d = None if det.confidence is None else det.confidence[pending[pair_row]]
    feats = pair_features(det.centroid[pending[pair_row]], det.extents[pending[pair_row]], conf_d,
                          a.centroid[cand], a.extents[cand], conf_a)
    similarity = matcher.predict_proba(feats)
    cols, col_of = np.unique(cand, return_inverse=True)
    cost = np.full((len(pending), len(cols)), 2.0)
    # 1 - similarity, with the distance as a tie-breaker where the SVM is equally sure of several anchors.
    cost[pair_row, col_of] = 1.0 - similarity + 1e-3 * feats[:, 0] / params.gate
    r, c = linear_sum_assignment(cost)
    good = cost[r, c] <= 1.0 - params.min_similarity
    rows[pending[r[good]]] = cols[c[good]]
    return rows


def create(table: AnchorTable, ids: Identities, n: int, t: float) -> Rows:
    """Rows of ``n`` new, live, not yet observed anchors first seen at time ``t``, with the next serials."""
    if not n:
        return np.zeros(0, np.intp)
    a = table
    a.grow(a.size + n)
    rows = np.arange(a.size, a.size + n)
    a.size += n
    a.serial[rows] = np.arange(ids.next_serial, ids.next_serial + n)
    ids.next_serial += n
    a.alive[rows] = True
    a.first_seen[rows] = t
    a.n_obs[rows] = 0
    return rows


def fuse(table: AnchorTable, det: Detections, rows: Rows, t: float, tracks: dict[str, int],
         params: WorldParams) -> None:
    """Fuse each detection into its anchor ``rows[i]``: running means over ``params.fusion_window`` observations
    of centroid, extents, local confidences and measured features; the latest axes; seen at ``t``; its track id."""
    a = table
    a.n_obs[rows] += 1
    w = 1.0 / np.minimum(a.n_obs[rows], params.fusion_window)
    a.centroid[rows] += w[:, None] * (det.centroid - a.centroid[rows])
    a.extents[rows] += w[:, None] * (det.extents - a.extents[rows])
    a.axes[rows] = det.axes
    if det.confidence is not None:
        has = np.isfinite(det.confidence).all(axis=1)
        j = rows[has]
        a.n_conf[j] += 1
        wc = 1.0 / np.minimum(a.n_conf[j], params.fusion_window)
        old = np.where(a.n_conf[j, None] > 1, a.confidence[j], 0.0)
        a.confidence[j] = old + wc[:, None] * (det.confidence[has] - old)
    for name, values in det.measured.items():
        if name in a.names:
            col = a.measured(name)
            ok = np.isfinite(values)
            j = rows[ok]
            old = np.where(np.isfinite(col[j]), col[j], values[ok])
            col[j] = old + w[ok] * (values[ok] - old)
    a.last_seen[rows] = t
    a.misses[rows] = 0
    if det.track_ids is not None:
        for i, tr in zip(rows, det.track_ids):
            if tr:
                a.track[i] = str(tr)
                tracks[str(tr)] = int(i)


def merge_duplicates(table: AnchorTable, rows: Rows, new: NDArray[np.bool_],
                     params: WorldParams) -> tuple[Rows, NDArray[np.bool_], Rows]:
    """Fold anchors that turn out to be the same object as one observed now into the older of the two.

    Two boxes are one object when one lies mostly inside the other (``params.merge_overlap`` of its volume), e.g.
    an early partial view of a plate inside the plate's later, fuller box. The survivor takes the fresh geometry
    and pools the observations and confidences of both; the other is retired.

    Returns
    -------
    rows : ndarray of shape (n_detections,)
        The detections' anchors after merging.
    new : ndarray of shape (n_detections,)
        Which detections still made a new anchor.
    dropped : ndarray of shape (n_dropped,)
        Rows of the anchors folded away (no longer alive).
    """
    a, rows, new = table, rows.copy(), new.copy()
    alive = np.flatnonzero(a.alive[: a.size])
    others = alive[~np.isin(alive, rows)]
    if not len(others) or not len(rows):
        return rows, new, np.zeros(0, np.intp)
    lists = cKDTree(a.centroid[others]).query_ball_point(a.centroid[rows], r=params.gate)
    gone: list[int] = []
    blocked = np.zeros(a.size, bool)  # anchors that now stand for a detection of this frame
    for slot, (m, near) in enumerate(zip(rows.copy(), lists)):
        cand = others[np.asarray(near, dtype=np.intp)] if near else np.zeros(0, np.intp)
        cand = cand[a.alive[cand] & ~blocked[cand]]
        if not len(cand):
            continue
        overlap = np.maximum(inside_share(a, cand, int(m)), inside_share(a, np.full(len(cand), m), cand))
        hit = np.flatnonzero(overlap >= params.merge_overlap)
        if not len(hit):
            continue
        c = int(cand[hit[np.argmax(overlap[hit])]])
        keep, drop = (c, int(m)) if a.first_seen[c] <= a.first_seen[m] else (int(m), c)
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
        rows[slot] = keep
        new[slot] = bool(new[slot]) and keep == m
        gone.append(drop)
    return rows, new, np.array(gone, dtype=np.intp)


def retire(table: AnchorTable, camera: Camera, rows: Rows, t: float, tracks: dict[str, int],
           params: WorldParams) -> Rows:
    """Count a miss for every live anchor not in ``rows`` that ``camera`` should have seen; retire (and forget the
    track ids of) those missed ``params.miss_limit`` times in a row or unseen for ``params.max_unseen`` seconds.
    Returns the retired rows."""
    a = table
    alive = np.flatnonzero(a.alive[: a.size])
    unseen = alive[~np.isin(alive, rows)]
    if len(unseen):
        expected = camera.in_view(a.centroid[unseen], margin=params.view_margin)
        a.misses[unseen[expected]] += 1
    gone = alive[(a.misses[alive] >= params.miss_limit) | (t - a.last_seen[alive] > params.max_unseen)]
    if not len(gone):
        return gone
    a.alive[gone] = False
    for i in gone:
        if a.track[i] and tracks.get(str(a.track[i])) == int(i):
            del tracks[str(a.track[i])]
    return gone


def compact(table: AnchorTable, ids: Identities) -> None:
    """Drop retired anchors from a table of over 1,024 rows once more than half are retired (rows move, so the
    track index is rebuilt); otherwise do nothing."""
    a = table
    if a.size > 1024 and (~a.alive[: a.size]).sum() > a.size // 2:
        a.compact()
        ids.tracks = {str(a.track[i]): int(i) for i in np.flatnonzero(a.alive[: a.size]) if a.track[i]}
