"""Many scenes as one block-diagonal graph of arrays: the form every later step (features, CRF) consumes."""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import NDArray

from kbrec.geometry import Primitives, Supports

__all__ = ["SceneBatch"]


@dataclass(frozen=True)
class SceneBatch:
    """``n_scenes`` scenes with ``n_nodes`` objects in total, stored as arrays.

    Attributes
    ----------
    scene_ids : ndarray of str, shape (n_scenes,)
    node_ptr : ndarray of int, shape (n_scenes + 1,)
        Objects of scene s are nodes ``node_ptr[s]:node_ptr[s + 1]``.
    object_ids : ndarray of str, shape (n_nodes,)
    labels : ndarray of int, shape (n_nodes,)
        Index into ``class_names``; -1 for an unlabelled object.
    primitives : Primitives
        Geometry of every node.
    measured : dict of str to ndarray of shape (n_nodes,)
        Feature values measured elsewhere, keyed by feature name; NaN where an object has none.
    confidence : ndarray of shape (n_nodes, n_classes) or None
        Local recogniser confidences; NaN rows for objects without them.
    track_ids : ndarray of str, shape (n_nodes,)
        Track id or "" when untracked.
    supports : Supports
        The support surface of each scene (NaN rows when there is none).
    edges : ndarray of int, shape (n_edges, 2) or None
        Global node indices, i < j within one scene; None to let the context range decide.
    class_names : tuple of str
    metadata : tuple of dict
        Per-scene metadata (source, seed, generator internals).
    """

    scene_ids: NDArray[np.str_]
    node_ptr: NDArray[np.int64]
    object_ids: NDArray[np.str_]
    labels: NDArray[np.int64]
    primitives: Primitives
    measured: dict[str, NDArray[np.float64]]
    confidence: NDArray[np.float64] | None
    track_ids: NDArray[np.str_]
    supports: Supports
    edges: NDArray[np.int64] | None
    class_names: tuple[str, ...]
    metadata: tuple[dict[str, object], ...] = field(default=())

    @property
    def n_scenes(self) -> int:
        return len(self.node_ptr) - 1

    @property
    def n_nodes(self) -> int:
        return int(self.node_ptr[-1])

    @property
    def scene_of(self) -> NDArray[np.int64]:
        """Scene index of every node, shape (n_nodes,)."""
        return np.repeat(np.arange(self.n_scenes), np.diff(self.node_ptr))

    def with_edges(self, edges: NDArray[np.int64]) -> SceneBatch:
        return replace(self, edges=np.asarray(edges, dtype=np.int64).reshape(-1, 2))

    def scene(self, s: int) -> SceneBatch:
        """One scene as a batch of one (a copy)."""
        return SceneBatch.concatenate([self], select=[s])

    @staticmethod
    def concatenate(batches: list[SceneBatch], select: list[int] | None = None) -> SceneBatch:
        """Join batches (same class list) into one; ``select`` keeps only these scenes of a single batch."""
        if select is not None:
            (b,) = batches
            parts = []
            for s in select:
                lo, hi = int(b.node_ptr[s]), int(b.node_ptr[s + 1])
                nodes = np.arange(lo, hi)
                edges = None
                if b.edges is not None:
                    keep = (b.edges[:, 0] >= lo) & (b.edges[:, 0] < hi)
                    edges = b.edges[keep] - lo
                parts.append(SceneBatch(
                    b.scene_ids[s:s + 1], np.array([0, hi - lo]), b.object_ids[lo:hi], b.labels[lo:hi],
                    b.primitives.take(nodes), {k: v[lo:hi] for k, v in b.measured.items()},
                    None if b.confidence is None else b.confidence[lo:hi], b.track_ids[lo:hi],
                    Supports(b.supports.centre[s:s + 1], b.supports.polygon[s:s + 1]), edges, b.class_names,
                    b.metadata[s:s + 1] if b.metadata else ()))
            batches = parts
        if not batches:
            raise ValueError("no scenes to concatenate")
        classes = batches[0].class_names
        for b in batches[1:]:
            if b.class_names[: len(classes)] != classes[: len(b.class_names)]:
                raise ValueError(f"cannot join scene batches with different classes: {classes} vs {b.class_names}")
            if len(b.class_names) > len(classes):
                classes = b.class_names
        sizes = np.array([b.n_nodes for b in batches])
        offsets = np.concatenate([[0], np.cumsum(sizes)])
        ptr = np.concatenate([[0]] + [b.node_ptr[1:] + off for b, off in zip(batches, offsets[:-1])])
        names = sorted({k for b in batches for k in b.measured})
        measured = {k: np.concatenate([b.measured.get(k, np.full(b.n_nodes, np.nan)) for b in batches]) for k in names}
        confidence = None
        if any(b.confidence is not None for b in batches):
            confidence = np.full((int(offsets[-1]), len(classes)), np.nan)
            for b, off in zip(batches, offsets[:-1]):
                if b.confidence is not None:
                    confidence[off:off + b.n_nodes, : b.confidence.shape[1]] = b.confidence
        max_v = max(b.supports.polygon.shape[1] for b in batches)

        def pad(poly: NDArray[np.float64]) -> NDArray[np.float64]:
            if poly.shape[1] == max_v:
                return poly
            return np.concatenate([poly, np.repeat(poly[:, -1:], max_v - poly.shape[1], axis=1)], axis=1)

        edges = None
        if all(b.edges is not None for b in batches):
            edges = np.concatenate([b.edges + off for b, off in zip(batches, offsets[:-1])]).astype(np.int64).reshape(-1, 2)
        return SceneBatch(
            np.concatenate([b.scene_ids for b in batches]), ptr.astype(np.int64),
            np.concatenate([b.object_ids for b in batches]), np.concatenate([b.labels for b in batches]),
            Primitives.concatenate([b.primitives for b in batches]), measured, confidence,
            np.concatenate([b.track_ids for b in batches]),
            Supports(np.concatenate([b.supports.centre for b in batches]), np.concatenate([pad(b.supports.polygon) for b in batches])),
            edges, classes, tuple(m for b in batches for m in (b.metadata or ({},) * b.n_scenes)))
