"""Checked scenes assembled into the arrays of one SceneBatch, a chunk of scenes at a time.

A scene passes the per-object checks of ``_check`` and the rules that span a scene (unique object ids, known
class labels, edges between objects of the scene, a finite support), or is refused whole with its problems and
nothing is appended. The reader (``_read``) streams a file through one builder; this module imports only
``_check``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from kbrec.geometry import Primitives, Supports
from kbrec.scenes._batch import SceneBatch
from kbrec.scenes._check import COORDINATE_LIMIT, _check_magnitudes, _confidence, _finite, _geometry

__all__: list[str] = []


class _ChunkBuilder:
    """Turns validated scene dictionaries into one SceneBatch."""

    def __init__(self, classes: list[str], dynamic: bool, resolve_label: Any, max_extent: float | None = None,
                 feature_map: Any = None) -> None:
        self.classes, self.dynamic, self.resolve_label = classes, dynamic, resolve_label
        self.max_extent = max_extent
        self.feature_map = feature_map
        self.reset()

    def reset(self) -> None:
        self.scene_ids: list[str] = []
        self.sizes: list[int] = []
        self.object_ids: list[str] = []
        self.labels: list[int] = []
        self.kinds: list[bool] = []
        self.centroid: list[list[float]] = []
        self.axes: list[np.ndarray] = []
        self.extents: list[list[float]] = []
        self.area: list[float] = []
        self.measured: list[dict[str, float]] = []
        self.confidence: list[list[float] | None] = []
        self.tracks: list[str] = []
        self.undersized: list[bool] = []
        self.off_support: list[bool] = []
        self.edges: list[list[int]] = []
        self.any_edges_missing = False
        self.support_centre: list[list[float]] = []
        self.support_polygon: list[list[list[float]]] = []
        self.metadata: list[dict[str, object]] = []

    def label_index(self, label: str | None, where: str, problems: list[str]) -> int:
        if label is None:
            return -1
        name = self.resolve_label(label)
        if name is None:  # a label map may say "ignore this label": the object stays, unlabelled
            return -1
        if name in self.classes:
            return self.classes.index(name)
        if self.dynamic:
            self.classes.append(name)
            return len(self.classes) - 1
        problems.append(f"{where}.label: unknown class {label!r}; known: {', '.join(self.classes)} "
                        "(map foreign labels with a label map, or skip such scenes with --skip-invalid)")
        return -1

    def add(self, scene: dict[str, Any], where: str) -> list[str]:
        """Check one schema-valid scene and append it; returns its problems (nothing is appended then)."""
        problems: list[str] = []
        ids: dict[str, int] = {}
        rows = []
        for k, obj in enumerate(scene["objects"]):
            at = f"{where}.objects[{k}]"
            if obj["id"] in ids:
                problems.append(f"{at}.id: duplicate object id {obj['id']!r} (also objects[{ids[obj['id']]}])")
            ids[obj["id"]] = k
            label = self.label_index(obj.get("label"), at, problems)
            geometry = _geometry(obj["geometry"], f"{at}.geometry", problems)
            _check_magnitudes(geometry[1], geometry[3], f"{at}.geometry", self.max_extent, problems)
            features = obj.get("features") or {}
            if self.feature_map is not None:
                features = self.feature_map.apply({k: v for k, v in features.items() if v is not None and _finite(v)})
            measured = {}
            for name, value in features.items():
                if value is None:
                    continue
                if not _finite(value):
                    shown = value if isinstance(value, float) else "an integer beyond the float range"
                    problems.append(f"{at}.features.{name}: {shown} is not a finite number (leave the feature out when unknown)")
                    continue
                measured[name] = float(value)
            conf = _confidence(obj.get("confidence"), self.classes, f"{at}.confidence", problems)
            rows.append((obj["id"], label, geometry, measured, conf, str(obj.get("track", "")), obj.get("undersized") is True,
                         obj.get("off_support") is True))
        edges = []
        if "edges" in scene:
            for e, (a, b) in enumerate(scene["edges"]):
                for end in (a, b):
                    if end not in ids:
                        problems.append(f"{where}.edges[{e}]: no object with id {end!r} in this scene")
                if a == b:
                    problems.append(f"{where}.edges[{e}]: an edge joins an object to itself ({a!r})")
                elif a in ids and b in ids:
                    edges.append(sorted((ids[a], ids[b])))
        support = scene.get("support")
        if support is not None:
            if not _finite(support["centroid"]) or not _finite(support["polygon"]):
                problems.append(f"{where}.support: NaN or infinite coordinates")
            elif max(abs(v) for v in [*support["centroid"], *(c for p in support["polygon"] for c in p)]) > COORDINATE_LIMIT:
                problems.append(f"{where}.support: a coordinate beyond {COORDINATE_LIMIT:g} m; give lengths in metres")
        if problems:
            return problems
        offset = len(self.object_ids)
        self.scene_ids.append(scene["id"])
        self.sizes.append(len(rows))
        for oid, label, (is_patch, c, ax, ext, area), measured, conf, track, small, off in rows:
            self.object_ids.append(oid)
            self.labels.append(label)
            self.kinds.append(is_patch)
            self.centroid.append(c)
            self.axes.append(ax)
            self.extents.append(ext)
            self.area.append(area)
            self.measured.append(measured)
            self.confidence.append(conf)
            self.tracks.append(track)
            self.undersized.append(small)
            self.off_support.append(off)
        if "edges" in scene:
            self.edges += [[offset + a, offset + b] for a, b in edges]
        else:
            self.any_edges_missing = True
        if support is not None:
            self.support_centre.append(list(map(float, support["centroid"])))
            self.support_polygon.append([list(map(float, p)) for p in _counter_clockwise(support["polygon"])])
        else:
            self.support_centre.append([math.nan] * 3)
            self.support_polygon.append([[math.nan, math.nan]] * 3)
        self.metadata.append(dict(scene.get("metadata") or {}))
        return []

    def build(self) -> SceneBatch:
        n = len(self.object_ids)
        names = sorted({k for m in self.measured for k in m})
        measured = {k: np.array([m.get(k, np.nan) for m in self.measured]) for k in names}
        confidence = None
        if any(c is not None for c in self.confidence):
            confidence = np.full((n, len(self.classes)), np.nan)
            for i, c in enumerate(self.confidence):
                if c is not None:
                    confidence[i, : len(c)] = c
        max_v = max((len(p) for p in self.support_polygon), default=3)
        polygon = np.array([p + [p[-1]] * (max_v - len(p)) for p in self.support_polygon], dtype=float).reshape(-1, max_v, 2)
        prims = Primitives(np.array(self.centroid, dtype=float).reshape(n, 3), np.array(self.axes, dtype=float).reshape(n, 3, 3),
                           np.array(self.extents, dtype=float).reshape(n, 3), np.array(self.kinds, dtype=bool),
                           np.array(self.area, dtype=float))
        batch = SceneBatch(
            scene_ids=np.array(self.scene_ids, dtype=str),
            node_ptr=np.concatenate([[0], np.cumsum(self.sizes)]).astype(np.int64),
            object_ids=np.array(self.object_ids, dtype=str), labels=np.array(self.labels, dtype=np.int64),
            primitives=prims, measured=measured, confidence=confidence, track_ids=np.array(self.tracks, dtype=str),
            supports=Supports(np.array(self.support_centre, dtype=float).reshape(-1, 3), polygon),
            edges=None if self.any_edges_missing else np.array(self.edges, dtype=np.int64).reshape(-1, 2),
            class_names=tuple(self.classes), metadata=tuple(self.metadata),
            undersized=np.array(self.undersized, dtype=bool) if any(self.undersized) else None,
            off_support=np.array(self.off_support, dtype=bool) if any(self.off_support) else None)
        self.reset()
        return batch


def _counter_clockwise(points: list[list[float]]) -> list[list[float]]:
    pts = np.asarray(points, dtype=float)
    x, y = pts[:, 0], pts[:, 1]
    with np.errstate(over="ignore", invalid="ignore"):  # coordinates near the float limit: keep the given order
        signed = 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)
    return points if signed >= 0 else points[::-1]
