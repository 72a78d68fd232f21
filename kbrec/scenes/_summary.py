"""A summary of a scene file: scene, object and edge counts and objects per class, read in streamed batches."""

from __future__ import annotations

from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

from kbrec.scenes._read import ReadReport, iter_scene_batches

__all__ = ["summarise_scene_file"]


def summarise_scene_file(path: str | Path, *, classes: tuple[str, ...] | None = None, skip_invalid: bool = False,
                         resolve_label: Any = None, domain: Any = None) -> dict[str, Any]:
    """Read a whole scene file (validating every scene, against ``domain`` when given) and count what it holds."""
    report = ReadReport()
    per_class: Counter[str] = Counter()
    totals = {"scenes": 0, "objects": 0, "unlabelled": 0, "with_confidence": 0, "scenes_with_edges": 0, "edges": 0,
              "scenes_with_support": 0}
    names: tuple[str, ...] = ()
    for batch in iter_scene_batches(path, classes=classes, skip_invalid=skip_invalid, report=report,
                                    resolve_label=resolve_label, domain=domain):
        names = batch.class_names
        totals["scenes"] += batch.n_scenes
        totals["objects"] += batch.n_nodes
        totals["unlabelled"] += int(np.sum(batch.labels < 0))
        if batch.confidence is not None:
            totals["with_confidence"] += int(np.sum(np.all(np.isfinite(batch.confidence), axis=1)))
        if batch.edges is not None:
            totals["scenes_with_edges"] += batch.n_scenes
            totals["edges"] += len(batch.edges)
        totals["scenes_with_support"] += int(np.sum(batch.supports.present))
        for k, n in zip(*np.unique(batch.labels[batch.labels >= 0], return_counts=True)):
            per_class[batch.class_names[k]] += int(n)
    return {"file": str(path), **totals, "classes": list(names), "objects_per_class": dict(sorted(per_class.items())),
            "skipped": report.skipped}
