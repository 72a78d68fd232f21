"""Many scenes as one block-diagonal graph of arrays: the form every later step (features, CRF) consumes."""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import NDArray

from kbrec.geometry import Primitives, Supports

__all__ = ["SceneBatch"]


@dataclass(frozen=True, kw_only=True)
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
    undersized : ndarray of bool, shape (n_nodes,) or None
        Objects a segmentation found smaller than the domain's smallest object (``"undersized": true`` in a scene
        file): recognition calls them unknown, as no class of the domain can be that small. None: none flagged.
    off_support : ndarray of bool, shape (n_nodes,) or None
        Objects a segmentation found in a frame where the domain's support (a table top) is not in view
        (``"off_support": true``): the domain's objects stand on its support, so recognition calls them unknown.
        None: none flagged.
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
    undersized: NDArray[np.bool_] | None = None
    off_support: NDArray[np.bool_] | None = None

    def __post_init__(self) -> None:
        """Every per-node array has one row per node and every per-scene one a row per scene: a batch built with
        one array of the wrong length fails here, naming it, not later in a feature computation."""
        ptr = np.asarray(self.node_ptr)
        if ptr.ndim != 1 or len(ptr) < 1 or ptr[0] != 0 or (np.diff(ptr) < 0).any():
            raise ValueError(f"SceneBatch: node_ptr must start at 0 and never decrease; got {ptr!r}")
        n, k = int(ptr[-1]), len(ptr) - 1
        per_node = {"object_ids": self.object_ids, "labels": self.labels, "track_ids": self.track_ids,
                    **{f"measured[{name!r}]": v for name, v in self.measured.items()},
                    **({"undersized": self.undersized} if self.undersized is not None else {}),
                    **({"off_support": self.off_support} if self.off_support is not None else {})}
        for name, value in per_node.items():
            if len(value) != n:
                raise ValueError(f"SceneBatch: {name} has {len(value)} entries for {n} objects")
        if len(self.primitives) != n:
            raise ValueError(f"SceneBatch: primitives has {len(self.primitives)} entries for {n} objects")
        if len(self.scene_ids) != k or len(self.supports.centre) != k:
            raise ValueError(f"SceneBatch: {len(self.scene_ids)} scene ids and {len(self.supports.centre)} supports "
                             f"for {k} scenes")
        if self.metadata and len(self.metadata) != k:
            raise ValueError(f"SceneBatch: {len(self.metadata)} metadata entries for {k} scenes")
        if self.confidence is not None and np.shape(self.confidence)[0] != n:
            raise ValueError(f"SceneBatch: confidence has {np.shape(self.confidence)[0]} rows for {n} objects")
        if self.edges is not None and np.shape(self.edges)[1:] != (2,):
            raise ValueError(f"SceneBatch: edges must have shape (n_edges, 2); got {np.shape(self.edges)}")

    @classmethod
    def one_scene(cls, *, scene_id: str, primitives: Primitives, class_names: tuple[str, ...] = (),
                  object_ids: NDArray[np.str_] | list[str] | None = None, labels: NDArray[np.int64] | None = None,
                  measured: dict[str, NDArray[np.float64]] | None = None, confidence: NDArray[np.float64] | None = None,
                  track_ids: NDArray[np.str_] | None = None, supports: Supports | None = None,
                  edges: NDArray[np.int64] | None = None, metadata: dict[str, object] | None = None,
                  undersized: NDArray[np.bool_] | None = None,
                  off_support: NDArray[np.bool_] | None = None) -> SceneBatch:
        """A batch of one scene of ``len(primitives)`` objects: unlabelled, untracked, ids ``o0, o1, ...`` and no
        support unless given (what a frame of detections or a segmentation is)."""
        n = len(primitives)
        return cls(scene_ids=np.array([scene_id]), node_ptr=np.array([0, n], dtype=np.int64),
                   object_ids=np.array([f"o{i}" for i in range(n)] if object_ids is None else object_ids, dtype=str),
                   labels=np.full(n, -1, dtype=np.int64) if labels is None else np.asarray(labels, dtype=np.int64),
                   primitives=primitives, measured=dict(measured or {}), confidence=confidence,
                   track_ids=np.full(n, "", dtype=str) if track_ids is None else np.asarray(track_ids, dtype=str),
                   supports=Supports.none(1) if supports is None else supports, edges=edges,
                   class_names=tuple(class_names), metadata=() if metadata is None else (metadata,),
                   undersized=None if undersized is None else np.asarray(undersized, dtype=bool),
                   off_support=None if off_support is None else np.asarray(off_support, dtype=bool))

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
                    scene_ids=b.scene_ids[s:s + 1], node_ptr=np.array([0, hi - lo]), object_ids=b.object_ids[lo:hi],
                    labels=b.labels[lo:hi], primitives=b.primitives.take(nodes),
                    measured={k: v[lo:hi] for k, v in b.measured.items()},
                    confidence=None if b.confidence is None else b.confidence[lo:hi], track_ids=b.track_ids[lo:hi],
                    supports=Supports(b.supports.centre[s:s + 1], b.supports.polygon[s:s + 1]), edges=edges,
                    class_names=b.class_names, metadata=b.metadata[s:s + 1] if b.metadata else (),
                    undersized=None if b.undersized is None else b.undersized[lo:hi],
                    off_support=None if b.off_support is None else b.off_support[lo:hi]))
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

        def flags(name: str) -> NDArray[np.bool_] | None:
            if all(getattr(b, name) is None for b in batches):
                return None
            return np.concatenate([np.zeros(b.n_nodes, bool) if getattr(b, name) is None else getattr(b, name)
                                   for b in batches])

        edges = None
        if all(b.edges is not None for b in batches):
            edges = np.concatenate([b.edges + off for b, off in zip(batches, offsets[:-1])]).astype(np.int64).reshape(-1, 2)
        return SceneBatch(
            scene_ids=np.concatenate([b.scene_ids for b in batches]), node_ptr=ptr.astype(np.int64),
            object_ids=np.concatenate([b.object_ids for b in batches]), labels=np.concatenate([b.labels for b in batches]),
            primitives=Primitives.concatenate([b.primitives for b in batches]), measured=measured, confidence=confidence,
            track_ids=np.concatenate([b.track_ids for b in batches]),
            supports=Supports(np.concatenate([b.supports.centre for b in batches]),
                              np.concatenate([pad(b.supports.polygon) for b in batches])),
            edges=edges, class_names=classes, metadata=tuple(m for b in batches for m in (b.metadata or ({},) * b.n_scenes)),
            undersized=flags("undersized"), off_support=flags("off_support"))
