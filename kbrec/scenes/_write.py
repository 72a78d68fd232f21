"""Writing the versioned scene file: the header (``make_header``), then one JSON line per scene, written
atomically (a temporary file, then a rename).

The header is validated against the schema (``_check``) before anything is written; scenes are taken as they are,
from ``scene_dicts`` of batches that were checked when they were read or generated. Nothing here reads a file.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from kbrec._atomic import atomic_write
from kbrec.scenes._batch import SceneBatch
from kbrec.scenes._check import FORMAT, VERSION, _schema_problems

__all__ = ["make_header", "scene_dicts", "write_scene_dicts", "write_scenes"]


def make_header(domain: str | None = None, classes: tuple[str, ...] | list[str] | None = None, **extra: object) -> dict[str, object]:
    """A scene-file header: format, version, optional domain and class list, and any extra fields (source, seed)."""
    header: dict[str, object] = {"format": FORMAT, "version": VERSION}
    if domain:
        header["domain"] = domain
    if classes is not None:
        header["classes"] = list(classes)
    header.update({k: v for k, v in extra.items() if v is not None})
    return header


def _round(values: np.ndarray) -> list[Any]:
    return np.round(values, 6).tolist()


def scene_dicts(batch: SceneBatch) -> Iterator[dict[str, Any]]:
    """The scenes of a batch as dictionaries of the file format."""
    p = batch.primitives
    centroid, extents, axes = _round(p.centroid), _round(p.extents), _round(p.axes)
    area = p.area
    by_scene_edges: dict[int, list[list[str]]] = {}
    if batch.edges is not None and len(batch.edges):
        scene_of = batch.scene_of[batch.edges[:, 0]]
        for s, (a, b) in zip(scene_of.tolist(), batch.edges.tolist()):
            by_scene_edges.setdefault(s, []).append([str(batch.object_ids[a]), str(batch.object_ids[b])])
    measured = {k: v for k, v in batch.measured.items()}
    present = batch.supports.present
    for s in range(batch.n_scenes):
        objects = []
        for i in range(int(batch.node_ptr[s]), int(batch.node_ptr[s + 1])):
            if p.is_patch[i]:
                ax = p.axes[i]
                geometry: dict[str, Any] = {"type": "patch", "centroid": centroid[i], "normal": _round(ax[:, 2]),
                                            "axis": _round(ax[:, 0]), "extents": extents[i][:2]}
                if math.isfinite(area[i]):
                    geometry["area"] = round(float(area[i]), 6)
            else:
                geometry = {"type": "box", "centroid": centroid[i], "extents": extents[i], "rotation": axes[i]}
            obj: dict[str, Any] = {"id": str(batch.object_ids[i])}
            if batch.labels[i] >= 0:
                obj["label"] = batch.class_names[batch.labels[i]]
            obj["geometry"] = geometry
            feats = {k: round(float(v[i]), 6) for k, v in measured.items() if math.isfinite(v[i])}
            if feats:
                obj["features"] = feats
            if batch.confidence is not None and np.all(np.isfinite(batch.confidence[i])):
                obj["confidence"] = _round(batch.confidence[i])
            if batch.track_ids[i]:
                obj["track"] = str(batch.track_ids[i])
            if batch.undersized is not None and batch.undersized[i]:
                obj["undersized"] = True
            if batch.off_support is not None and batch.off_support[i]:
                obj["off_support"] = True
            objects.append(obj)
        scene: dict[str, Any] = {"id": str(batch.scene_ids[s]), "objects": objects}
        if batch.edges is not None:
            scene["edges"] = by_scene_edges.get(s, [])
        if present[s]:
            poly = batch.supports.polygon[s]
            keep = [0] + [k for k in range(1, len(poly)) if not np.allclose(poly[k], poly[k - 1])]
            scene["support"] = {"centroid": _round(batch.supports.centre[s]), "polygon": _round(poly[keep])}
        if batch.metadata and batch.metadata[s]:
            scene["metadata"] = batch.metadata[s]
        yield scene


def write_scene_dicts(path: str | Path, scenes: Iterable[dict[str, Any]], header: dict[str, object]) -> int:
    """Write scene dictionaries as a JSON Lines scene file, atomically (temporary file, then rename). Returns the count."""
    path = Path(path)
    problems = _schema_problems(header, "header", "header")
    if problems:
        raise ValueError("invalid scene-file header: " + "; ".join(problems))
    count = 0
    with atomic_write(path, "w", encoding="utf-8") as fh:
        fh.write(json.dumps(header, separators=(",", ":")) + "\n")
        for scene in scenes:
            fh.write(json.dumps(scene, separators=(",", ":"), allow_nan=False) + "\n")
            count += 1
    return count


def write_scenes(path: str | Path, batches: Iterable[SceneBatch], header: dict[str, object]) -> int:
    """Write batches as a JSON Lines scene file, atomically (temporary file, then rename). Returns the scene count."""
    return write_scene_dicts(path, (scene for batch in batches for scene in scene_dicts(batch)), header)
