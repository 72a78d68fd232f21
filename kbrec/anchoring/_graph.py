"""The scene graph of one frame and its joint recognition (published method, Sec. IV-B, steps 2 and 3).

:func:`expand` grows the frame's anchors into the scene graph: recursively every anchor within the context range
of one already in it, in view or not, so that context the camera no longer sees still informs recognition.
:func:`recognise` labels the graph jointly with the CRF (the anchors' fused local confidences in the unary), or
with the local confidences alone when there is no model (the published "Loc" baseline). Both read the
:class:`AnchorTable` and write nothing: the world model stores the result.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from kbrec._errors import ConvergenceWarning
from kbrec.anchoring._records import WorldParams
from kbrec.anchoring._table import AnchorTable
from kbrec.domain import DomainModel
from kbrec.features import FeatureExtractor, context_edges
from kbrec.geometry import Primitives, Supports, box_gap, pair_radius_cutoff
from kbrec.scenes import SceneBatch

__all__ = ["Recognition", "expand", "primitives", "recognise"]

Array = NDArray[np.float64]
Rows = NDArray[np.intp]


@dataclass(frozen=True, kw_only=True, slots=True)
class Recognition:
    """What :func:`recognise` found for the graph's nodes.

    Attributes
    ----------
    proba : ndarray of shape (n_nodes, n_classes)
        Marginals of the classes.
    labels : ndarray of shape (n_nodes,)
        Index of the most probable class (the marginals' argmax).
    edges : ndarray of shape (n_edges, 2)
        The graph's edges as pairs of node positions.
    atypicality : ndarray of shape (n_nodes, n_classes)
        The model's per-class atypicality, NaN where the model has none.
    notes : tuple of str
        The model's convergence warnings, to report in the frame's notes (not once per frame as warnings).
    """

    proba: Array
    labels: NDArray[np.int64]
    edges: NDArray[np.int64]
    atypicality: Array
    notes: tuple[str, ...] = ()


def primitives(table: AnchorTable) -> Primitives:
    """The table's rows (retired ones included) as boxes, so that a row index is a primitive index."""
    a, n = table, table.size
    return Primitives(a.centroid[:n], a.axes[:n], a.extents[:n], np.zeros(n, bool), np.full(n, np.nan))


def expand(table: AnchorTable, nodes: Rows, domain: DomainModel, params: WorldParams) -> Rows:
    """Anchors reachable from ``nodes`` through steps of at most the domain's context range (box gap), in or out of
    view; anchors out of the frame join only once seen ``params.min_context_observations`` times."""
    a = table
    alive = np.flatnonzero(a.alive[: a.size])
    if not len(nodes) or len(alive) <= len(nodes):
        return np.zeros(0, np.intp)
    confirmed = alive[a.n_obs[alive] >= params.min_context_observations]
    alive = np.union1d(confirmed, nodes)
    prims = primitives(a)
    reach = pair_radius_cutoff(prims.take(alive))
    radius = domain.context_range + 2.0 * float(reach.max())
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
        close = box_gap(prims, rows, cand) <= domain.context_range
        new = np.unique(cand[close])
        in_graph[new] = True
        found.append(new)
        frontier = new
    return np.concatenate(found) if found else np.zeros(0, np.intp)


def recognise(table: AnchorTable, nodes: Rows, ids: list[str], *, domain: DomainModel, model: Any,
              extractor: FeatureExtractor | None, support: Supports, params: WorldParams) -> Recognition:
    """Recognise the scene graph over the anchors ``nodes`` (public ids ``ids``) standing on ``support``.

    With ``model`` None the marginals are the anchors' normalised local confidences (uniform where an anchor has
    none) and the edges the domain's context edges; otherwise ``extractor`` turns the graph into ``model``'s
    features and the model gives marginals and, if it has ``class_atypicality``, the atypicality.
    """
    a, k, m = table, len(domain.class_names), len(nodes)
    if m == 0:
        return Recognition(proba=np.zeros((0, k)), labels=np.zeros(0, np.int64), edges=np.zeros((0, 2), np.int64),
                           atypicality=np.zeros((0, k)))
    conf = np.where(a.n_conf[nodes, None] > 0, a.confidence[nodes], np.nan)
    if model is None:
        proba = np.where(np.isfinite(conf), conf, 1.0 / k)
        proba /= proba.sum(axis=1, keepdims=True)
        edges = context_edges(np.array([0, m]), primitives(a).take(nodes), domain.context_range,
                              max_neighbours=domain.context_neighbours)
        return Recognition(proba=proba, labels=np.argmax(proba, axis=1), edges=edges,
                           atypicality=np.full((m, k), np.nan))
    batch = SceneBatch.one_scene(
        scene_id="frame", primitives=primitives(a).take(nodes), object_ids=ids,
        measured={name: a.measured(name)[nodes] for name in a.names},
        confidence=conf if params.use_confidence and bool(np.isfinite(conf).any()) else None,
        track_ids=np.asarray(a.track[nodes], dtype=str), supports=support, class_names=domain.class_names)
    graphs = extractor.transform(batch)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", ConvergenceWarning)
        proba = model.predict_proba(graphs)
    notes = tuple(str(w.message) for w in caught if issubclass(w.category, ConvergenceWarning))
    # Labels are the marginals' argmax: one inference per frame (max-product BP rarely converges on these dense
    # table graphs, and the marginals are what the anchors keep).
    atypical = model.class_atypicality(graphs) if hasattr(model, "class_atypicality") else np.full((m, k), np.nan)
    return Recognition(proba=proba, labels=np.argmax(proba, axis=1).astype(np.int64), edges=graphs.edges,
                       atypicality=atypical, notes=notes)
