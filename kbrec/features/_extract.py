"""Feature extraction for a SceneBatch: the features of a domain's feature set, as node and edge matrices."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from kbrec.domain import DomainModel, Feature
from kbrec.features._edges import context_edges
from kbrec.features._registry import PAIRWISE, UNARY, FeatureContext
from kbrec.features._shaping import REPRESENTATIONS, ClassValueModel, log_shaped
from kbrec.scenes import SceneBatch

__all__ = ["GraphFeatures", "FeatureExtractor", "unary_values"]


def unary_values(batch: SceneBatch, features: tuple[Feature, ...], context: FeatureContext) -> NDArray[np.float64]:
    """Unshaped values of unary ``features`` per node, shape (n_nodes, len(features)): a value the scene file gives
    under the feature's name wins over the computation; neither gives NaN (missing)."""
    out = np.full((batch.n_nodes, len(features)), np.nan)
    for k, f in enumerate(features):
        given = batch.measured.get(f.name)
        if f.computation is not None:
            out[:, k] = UNARY[f.computation](context)
        if given is not None:
            has = np.isfinite(given)
            out[has, k] = given[has]
    return out


@dataclass(frozen=True)
class GraphFeatures:
    """A batch of scene graphs with features, ready for a recogniser.

    Attributes
    ----------
    node_features : ndarray of shape (n_nodes, n_unary); NaN marks a missing value
    edges : ndarray of int, shape (n_edges, 2)
    edge_features : ndarray of shape (n_edges, n_pairwise)
    node_ptr : ndarray of int, shape (n_scenes + 1,)
    labels : ndarray of int, shape (n_nodes,), -1 where unlabelled
    confidence : ndarray of shape (n_nodes, n_classes) or None
    unary_names, pairwise_names : tuple of str
    class_features : ndarray of shape (n_nodes, n_classes, n_class_features) or None
        Per node and class, features that speak about that class only (the ontology representation's distances to
        each class's typical values); None in the raw representation.
    class_feature_names : tuple of str
    representation : {'ontology', 'raw'}
        How the features were shaped (see ``kbrec.features._shaping``).
    class_affinity : ndarray of shape (n_classes, n_classes) or None
        The domain's stated neighbour affinities (``kbrec:neighbourAffinity``: log ratios of how often two classes
        are neighbours to chance), which a CRF with ``cooccurrence='stated'`` takes as its co-occurrence bias; None
        when the ontology states none.
    reverse_edge_features : ndarray of shape (n_edges, n_pairwise) or None
        The same pairwise features read from each edge's other end, (j, i): a vertical distance's sign, a ratio's
        direction. The order of a scene's objects says nothing about the world (a file may list the walls last),
        so a model of pairs reads every edge both ways (see ``CRFRecognizer``). None: the features are symmetric
        (the same either way), as in graphs built by hand.
    """

    node_features: NDArray[np.float64]
    edges: NDArray[np.int64]
    edge_features: NDArray[np.float64]
    node_ptr: NDArray[np.int64]
    labels: NDArray[np.int64]
    confidence: NDArray[np.float64] | None
    unary_names: tuple[str, ...]
    pairwise_names: tuple[str, ...]
    class_names: tuple[str, ...]
    class_features: NDArray[np.float64] | None = None
    class_feature_names: tuple[str, ...] = ()
    representation: str = "raw"
    reverse_edge_features: NDArray[np.float64] | None = None
    class_affinity: NDArray[np.float64] | None = None

    @property
    def n_scenes(self) -> int:
        return len(self.node_ptr) - 1

    def unary_columns(self) -> NDArray[np.float64]:
        """The unary features and, side by side, every class's class features, shape (n_nodes, n_unary +
        n_classes * n_class_features): a log-linear model can then weigh how far an object is from every class's
        typical values for each class it scores (a picture is known also by not being a wall)."""
        if self.class_features is None or not self.class_features.shape[2]:
            return self.node_features
        flat = self.class_features.reshape(len(self.node_features), -1)
        return np.concatenate([self.node_features, flat], axis=1)

    def select_scenes(self, keep: NDArray[np.bool_]) -> GraphFeatures:
        """The scenes where ``keep`` (shape (n_scenes,)) is True, renumbered, as a new GraphFeatures."""
        sizes = np.diff(self.node_ptr)
        node_keep = np.repeat(keep, sizes)
        new_index = np.cumsum(node_keep) - 1
        edge_keep = node_keep[self.edges[:, 0]] if len(self.edges) else np.zeros(0, bool)
        return GraphFeatures(
            self.node_features[node_keep], new_index[self.edges[edge_keep]].reshape(-1, 2), self.edge_features[edge_keep],
            np.concatenate([[0], np.cumsum(sizes[keep])]).astype(np.int64), self.labels[node_keep],
            None if self.confidence is None else self.confidence[node_keep], self.unary_names, self.pairwise_names,
            self.class_names, None if self.class_features is None else self.class_features[node_keep],
            self.class_feature_names, self.representation,
            None if self.reverse_edge_features is None else self.reverse_edge_features[edge_keep], self.class_affinity)


def scene_edges(domain: DomainModel, batch: SceneBatch) -> NDArray[np.int64]:
    """The scene graphs' edges: the batch's own, or the pairs within the domain's context range (at most its
    ``context_neighbours`` nearest per object)."""
    if batch.edges is not None:
        return batch.edges
    return context_edges(batch.node_ptr, batch.primitives, domain.context_range, max_neighbours=domain.context_neighbours)


class FeatureExtractor:
    """Computes a domain's features for scene batches; which features comes from a feature set in the ontology.

    Parameters
    ----------
    domain : DomainModel
    feature_set : str, optional
        Notation (``#2``), name or IRI of one of the domain's feature sets; the domain's default when omitted.
    representation : {'ontology', 'raw'}, default='ontology'
        'ontology' shapes the features by the ontology's model of each class (log scales, per-class distances to
        the typical values; see ``kbrec.features._shaping``); 'raw' gives them as computed, as published.

    Notes
    -----
    An object that carries a value under a feature's name (``features`` in the scene file) keeps that value; the
    computation fills in the others. A measured feature no object carries, or a computation that needs a support
    surface in a scene without one, gives NaN: a missing value, not an error.
    """

    def __init__(self, domain: DomainModel, feature_set: str | None = None, *, representation: str = "ontology") -> None:
        if representation not in REPRESENTATIONS:
            raise ValueError(f"representation not supported: {representation!r}; use one of {', '.join(REPRESENTATIONS)}")
        self.domain = domain
        self.representation = representation
        self.feature_set = domain.feature_set(feature_set)
        chosen = [domain.feature(i) for i in self.feature_set.features]
        self.unary_features: tuple[Feature, ...] = tuple(f for f in chosen if f.kind == "unary")
        self.pairwise_features: tuple[Feature, ...] = tuple(f for f in chosen if f.kind == "pairwise")
        self.class_values = ClassValueModel.of(domain, self.unary_features) if representation == "ontology" else None

    @property
    def unary_names(self) -> tuple[str, ...]:
        return tuple(f.name for f in self.unary_features)

    @property
    def pairwise_names(self) -> tuple[str, ...]:
        return tuple(f.name for f in self.pairwise_features)

    def context(self, batch: SceneBatch) -> FeatureContext:
        return FeatureContext(batch.primitives, batch.scene_of, batch.supports, self.domain.contact_tolerance)

    def edges(self, batch: SceneBatch) -> NDArray[np.int64]:
        """The batch's own edges, or those within the domain's context range (:func:`scene_edges`)."""
        return scene_edges(self.domain, batch)

    def unary(self, batch: SceneBatch, context: FeatureContext | None = None) -> NDArray[np.float64]:
        """Node feature matrix, shape (n_nodes, n_unary)."""
        return unary_values(batch, self.unary_features, context or self.context(batch))

    def pairwise(self, batch: SceneBatch, edges: NDArray[np.int64], context: FeatureContext | None = None) -> NDArray[np.float64]:
        """Edge feature matrix, shape (n_edges, n_pairwise), for pairs (i, j) in ``edges``."""
        ctx = context or self.context(batch)
        out = np.full((len(edges), len(self.pairwise_features)), np.nan)
        i, j = edges[:, 0], edges[:, 1]
        for k, f in enumerate(self.pairwise_features):
            if f.computation is not None and len(edges):
                out[:, k] = PAIRWISE[f.computation](ctx, i, j)
        return out

    def transform(self, batch: SceneBatch) -> GraphFeatures:
        """Edges plus node and edge features for a whole batch, in the extractor's representation."""
        ctx = self.context(batch)
        edges = self.edges(batch)
        unary, pairwise = self.unary(batch, ctx), self.pairwise(batch, edges, ctx)
        reverse = self.pairwise(batch, edges[:, ::-1], ctx)
        class_features = None
        if self.class_values is not None:
            class_features = self.class_values.class_features(unary)
            unary = log_shaped(unary, np.array([f.log_scale for f in self.unary_features], bool))
            logs = np.array([f.log_scale for f in self.pairwise_features], bool)
            pairwise, reverse = log_shaped(pairwise, logs), log_shaped(reverse, logs)
        return GraphFeatures(unary, edges, pairwise, batch.node_ptr, batch.labels, batch.confidence, self.unary_names,
                             self.pairwise_names, batch.class_names, class_features,
                             self.class_values.names if self.class_values is not None else (), self.representation,
                             reverse, self.domain.affinity_matrix() if self.domain.affinities else None)
