"""Segments against a rendered frame's ground truth: which object each segment is (IoU), how many objects were
recovered as one primitive, and the labelled scene that training the local recogniser needs."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from kbrec.perception._segment import Segmentation
from kbrec.scenes import SceneBatch

__all__ = ["SegmentationQuality", "match_truth", "label_segments"]


@dataclass(frozen=True)
class SegmentationQuality:
    """How one segmentation matches its ground truth.

    Attributes
    ----------
    visible_points : ndarray of int, shape (n_objects,)
        Sensor returns of each true object (before down-sampling).
    best_iou : ndarray of shape (n_objects,)
        Highest IoU of any segment with the object (on the down-sampled points).
    segment_object : ndarray of int, shape (n_segments,)
        The object each segment overlaps with IoU >= ``min_iou`` (at most one can), -1 for none.
    segment_iou : ndarray of shape (n_segments,)
    """

    visible_points: NDArray[np.int64]
    best_iou: NDArray[np.float64]
    segment_object: NDArray[np.int64]
    segment_iou: NDArray[np.float64]
    min_iou: float = 0.5

    def recovered(self, min_points: int = 200) -> tuple[int, int]:
        """(recovered, total) over objects with at least ``min_points`` visible returns."""
        seen = self.visible_points >= min_points
        return int((self.best_iou[seen] >= self.min_iou).sum()), int(seen.sum())

    @property
    def spurious_segments(self) -> int:
        """Segments that are no object (background, noise, fragments)."""
        return int((self.segment_object < 0).sum())


def match_truth(segmentation: Segmentation, visible_points: NDArray[np.int64], *, min_iou: float = 0.5) -> SegmentationQuality:
    """Intersection over union of every segment with every true object on the segmented points.

    ``visible_points`` is :attr:`RenderedFrame.visible_points` (it also gives the number of objects).
    """
    truth = segmentation.cloud.truth
    if truth is None:
        raise ValueError(f"{segmentation.cloud.source}: the cloud has no ground truth (render it with render_scene)")
    n_obj, n_seg = len(visible_points), segmentation.n_segments
    seg = segmentation.segment_of
    obj = np.where(truth >= 0, truth, n_obj)  # background as an extra column
    inter = np.zeros((n_seg + 1, n_obj + 1), dtype=np.int64)
    np.add.at(inter, (np.where(seg >= 0, seg, n_seg), obj), 1)
    seg_size = inter.sum(axis=1)[:n_seg]
    obj_size = inter.sum(axis=0)[:n_obj]
    inter = inter[:n_seg, :n_obj]
    union = seg_size[:, None] + obj_size[None, :] - inter
    iou = np.where(union > 0, inter / np.maximum(union, 1), 0.0)
    best = iou.max(axis=0) if n_seg else np.zeros(n_obj)
    which = iou.argmax(axis=1) if n_obj else np.zeros(n_seg, dtype=np.int64)
    seg_iou = iou[np.arange(n_seg), which] if n_obj else np.zeros(n_seg)
    seg_obj = np.where(seg_iou >= min_iou, which, -1).astype(np.int64)
    return SegmentationQuality(np.asarray(visible_points, np.int64), best, seg_obj, seg_iou, min_iou)


def label_segments(segmentation: Segmentation, quality: SegmentationQuality, truth: SceneBatch, scene: int = 0) -> SceneBatch:
    """The segmented scene with each segment labelled by the true object it matches (-1 where none) and that
    object's id in ``metadata["truth_ids"]``."""
    lo = int(truth.node_ptr[scene])
    s = segmentation.scene
    matched = quality.segment_object >= 0
    labels = np.full(s.n_nodes, -1, dtype=np.int64)
    labels[matched] = truth.labels[lo + quality.segment_object[matched]]
    ids = [str(truth.object_ids[lo + o]) if o >= 0 else "" for o in quality.segment_object]
    meta = ({**(s.metadata[0] if s.metadata else {}), "truth_ids": ids},)
    return replace(s, labels=labels, class_names=truth.class_names, metadata=meta)
