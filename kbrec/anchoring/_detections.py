"""One frame's detections, the world model's input: boxes with confidence vectors, optional track ids, the support
surface seen, and (for simulations) the true object behind each detection. Checked once, here."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from kbrec._errors import KbrecError
from kbrec.geometry import Primitives
from kbrec.scenes import SceneBatch

__all__ = ["Detections", "DetectionError", "check_detections"]

Array = NDArray[np.float64]


class DetectionError(KbrecError, ValueError):
    """A frame of detections cannot be used at all (wrong shapes, confidence vectors of the wrong length); the world
    model is left as it was."""


@dataclass(frozen=True)
class Detections:
    """``n`` detections of one frame, in the world frame (z up).

    Attributes
    ----------
    centroid : ndarray of shape (n, 3)
    axes : ndarray of shape (n, 3, 3)
        Box axes as columns (a rotation).
    extents : ndarray of shape (n, 3)
    confidence : ndarray of shape (n, k) or None
        Local recogniser confidences over the domain's classes (rows may be NaN: none for that detection).
    track_ids : ndarray of str, shape (n,)
        Tracker ids, "" when untracked.
    measured : dict of str to ndarray of shape (n,)
        Measured features by name.
    support_centre : ndarray of shape (3,) or None
    support_polygon : ndarray of shape (v, 2) or None
        The support surface seen in this frame (the table top), if any.
    truth : ndarray of str, shape (n,)
        Id of the true object behind each detection ("" unknown): simulations use it to score anchoring.
    labels : ndarray of str, shape (n,)
        True class names ("" unknown), for scoring.
    """

    centroid: Array
    axes: Array
    extents: Array
    confidence: Array | None = None
    track_ids: NDArray[np.str_] | None = None
    measured: dict[str, Array] = field(default_factory=dict)
    support_centre: Array | None = None
    support_polygon: Array | None = None
    truth: NDArray[np.str_] | None = None
    labels: NDArray[np.str_] | None = None

    def __len__(self) -> int:
        return len(self.centroid)

    @classmethod
    def from_scene(cls, batch: SceneBatch, scene: int = 0, *, truth: list[str] | None = None,
                   labels: list[str] | None = None) -> Detections:
        """The objects of one scene of a batch (e.g. a segmentation or a detector's scene file) as detections."""
        lo, hi = int(batch.node_ptr[scene]), int(batch.node_ptr[scene + 1])
        p = batch.primitives
        sup = batch.supports
        poly = sup.vertices(scene) if sup.present[scene] else None
        return cls(p.centroid[lo:hi].copy(), p.axes[lo:hi].copy(), p.extents[lo:hi].copy(),
                   None if batch.confidence is None else batch.confidence[lo:hi].copy(), batch.track_ids[lo:hi].copy(),
                   {k: v[lo:hi].copy() for k, v in batch.measured.items()},
                   sup.centre[scene].copy() if sup.present[scene] else None, poly,
                   None if truth is None else np.asarray(truth, dtype=str),
                   None if labels is None else np.asarray(labels, dtype=str))

    def take(self, index: NDArray[np.intp]) -> Detections:
        return Detections(self.centroid[index], self.axes[index], self.extents[index],
                          None if self.confidence is None else self.confidence[index],
                          None if self.track_ids is None else self.track_ids[index],
                          {k: v[index] for k, v in self.measured.items()}, self.support_centre, self.support_polygon,
                          None if self.truth is None else self.truth[index], None if self.labels is None else self.labels[index])

    def primitives(self) -> Primitives:
        return Primitives.boxes(self.centroid, self.extents, self.axes)


MAX_COORDINATE = 1e6
"""Metres: detections with coordinates or extents beyond this are dropped."""


def _numbers(values: object, what: str) -> NDArray[np.float64]:
    try:
        return np.array(values, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise DetectionError(f"detections: {what} must be numbers ({exc})") from None


def check_detections(det: Detections, n_classes: int) -> tuple[Detections, list[str], NDArray[np.intp]]:
    """Validate a frame: returns the usable detections (rows with bad geometry dropped, confidence rows normalised),
    notes saying what was changed, and the input index of each kept detection. Raises DetectionError when the frame
    as a whole is malformed."""
    notes: list[str] = []
    try:
        centroid = np.asarray(det.centroid, dtype=np.float64)
        if centroid.size == 0:
            centroid = centroid.reshape(0, 3)
        if centroid.ndim != 2 or centroid.shape[1] != 3:
            raise ValueError(f"centroid has shape {centroid.shape}")
        n = len(centroid)
        axes = np.asarray(det.axes, dtype=np.float64).reshape(n, 3, 3)
        extents = np.asarray(det.extents, dtype=np.float64).reshape(n, 3)
    except (TypeError, ValueError) as exc:
        raise DetectionError(f"detections: centroid must be (n, 3), axes (n, 3, 3) and extents (n, 3) numbers ({exc})") from None
    conf = None
    if det.confidence is not None:
        conf = _numbers(det.confidence, "confidence")
        if conf.ndim != 2 or conf.shape[0] != n:
            raise DetectionError(f"detections: confidence must have shape ({n}, {n_classes}); got {conf.shape}")
        if conf.shape[1] != n_classes:
            raise DetectionError(f"detections: confidence vectors have {conf.shape[1]} entries, but the world knows "
                                 f"{n_classes} classes; give one value per class in the domain's class order")
    track = np.full(n, "", dtype=object) if det.track_ids is None else np.asarray(det.track_ids, dtype=object).reshape(-1)
    if len(track) != n:
        raise DetectionError(f"detections: {len(track)} track ids for {n} detections")
    measured = {}
    for name, values in det.measured.items():
        v = _numbers(values, f"measured feature {name!r}").reshape(-1)
        if len(v) != n:
            raise DetectionError(f"detections: measured feature {name!r} has {len(v)} values for {n} detections")
        measured[name] = v
    ok = np.isfinite(centroid).all(axis=1) & np.isfinite(extents).all(axis=1) & np.isfinite(axes).all(axis=(1, 2))
    ok &= (extents >= 0).all(axis=1)
    with np.errstate(invalid="ignore"):  # beyond 1,000 km: no sensor sees it, and squared distances would overflow
        ok &= (np.abs(centroid) <= MAX_COORDINATE).all(axis=1) & (extents <= MAX_COORDINATE).all(axis=1)
    with np.errstate(invalid="ignore"):
        rot_ok = np.abs(np.einsum("nji,njk->nik", axes, axes) - np.eye(3)).max(axis=(1, 2)) < 1e-3
    ok &= rot_ok
    for i in np.flatnonzero(~ok):
        notes.append(f"dropped detection {i}: NaN, infinite, negative or beyond-1000-km geometry, or axes that are "
                     "not a rotation")
    if conf is not None:
        bad = ~(np.isfinite(conf).all(axis=1) & (conf >= 0).all(axis=1)) & ok
        for i in np.flatnonzero(bad):
            notes.append(f"detection {i}: confidence has NaN or negative values; treated as unknown (uniform)")
        conf[bad] = np.nan
        total = conf.sum(axis=1)
        good = ~bad & np.isfinite(total)
        zero = good & (total <= 0)
        conf[zero] = np.nan
        for i in np.flatnonzero(zero & ok):
            notes.append(f"detection {i}: confidence sums to 0; treated as unknown (uniform)")
        off = good & (total > 0) & (np.abs(total - 1.0) > 1e-6)
        if (off & ok).any():
            notes.append(f"normalised {int((off & ok).sum())} confidence vector(s) that did not sum to 1")
        conf[off] = conf[off] / total[off, None]
    support_centre = det.support_centre
    support_polygon = det.support_polygon
    if support_polygon is not None:
        poly = np.asarray(support_polygon, dtype=np.float64)
        centre = np.asarray(support_centre, dtype=np.float64) if support_centre is not None else None
        if poly.ndim != 2 or poly.shape[1] != 2 or len(poly) < 3 or not np.isfinite(poly).all() \
                or centre is None or centre.shape != (3,) or not np.isfinite(centre).all():
            notes.append("ignored the frame's support surface: its polygon or centre is malformed")
            support_centre = support_polygon = None
        else:
            support_centre, support_polygon = centre, poly
    keep = np.flatnonzero(ok)
    clean = Detections(centroid, axes, extents, conf, track.astype(str), measured, support_centre, support_polygon,
                       None if det.truth is None else np.asarray(det.truth, dtype=str).reshape(-1),
                       None if det.labels is None else np.asarray(det.labels, dtype=str).reshape(-1))
    if clean.truth is not None and len(clean.truth) != n or clean.labels is not None and len(clean.labels) != n:
        raise DetectionError(f"detections: truth/labels must have one entry per detection ({n})")
    return (clean if len(keep) == n else clean.take(keep)), notes, keep
