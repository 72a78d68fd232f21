"""Whether relations hold in a batch's geometry: the check that placement made the sampled relations true."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from kbrec.geometry import border_frame, box_gap, is_on, is_under
from kbrec.scenes import SceneBatch

__all__ = ["directed_relations", "relation_holds"]


def relation_holds(batch: SceneBatch, subject: NDArray[np.int64], target: NDArray[np.int64], kind: NDArray[np.str_],
                   *, context_range: float, contact_tolerance: float) -> NDArray[np.bool_]:
    """For each (subject, target, kind), True when the geometry satisfies the relation.

    on / under: resting on, or right below, the target (``geometry.is_on`` / ``is_under``); near: box gap within the
    context range; left / right / behind / front: within the context range and, seen from the target's nearest
    support border (or from the room centre), the offset's dominant direction is that one.
    """
    p = batch.primitives
    out = np.zeros(len(subject), bool)
    spatial = np.isin(kind, ("near", "left", "right", "behind", "front"))
    close = np.zeros(len(subject), bool)
    if spatial.any():  # one box gap per distinct pair (the gap is symmetric), whatever the rows' kinds
        a, b = np.minimum(subject[spatial], target[spatial]), np.maximum(subject[spatial], target[spatial])
        keys, row = np.unique(a * len(p) + b, return_inverse=True)
        close[spatial] = (box_gap(p, keys // len(p), keys % len(p)) <= context_range + 1e-9)[row]
    directional = np.isin(kind, ("left", "right", "behind", "front"))
    lateral, ahead = np.zeros(len(subject)), np.zeros(len(subject))
    if directional.any():
        lateral[directional], ahead[directional] = _offset_in_frame(batch, subject[directional], target[directional])
    for k in np.unique(kind):
        sel = kind == k
        i, j = subject[sel], target[sel]
        if k == "on":
            out[sel] = is_on(p, i, j, contact_tolerance)
        elif k == "under":
            out[sel] = is_under(p, i, j, contact_tolerance)
        elif k == "near":
            out[sel] = close[sel]
        else:
            out[sel] = _dominant(lateral[sel], ahead[sel])[str(k)] & close[sel]
    return out


def directed_relations(batch: SceneBatch, subject: NDArray[np.int64], target: NDArray[np.int64], *,
                       contact_tolerance: float) -> dict[str, NDArray[np.bool_]]:
    """For pairs already known to be within the context range (``features.context_edges``): which of on, under,
    left, right, behind and front hold of each (subject, target), as ``relation_holds`` decides them."""
    p = batch.primitives
    out = {"on": is_on(p, subject, target, contact_tolerance), "under": is_under(p, subject, target, contact_tolerance)}
    return out | _dominant(*_offset_in_frame(batch, subject, target))


def _dominant(lateral: NDArray, ahead: NDArray) -> dict[str, NDArray[np.bool_]]:
    """Which direction dominates each offset (lateral > 0 is to the left)."""
    return {"left": lateral > np.abs(ahead), "right": -lateral > np.abs(ahead),
            "behind": ahead > np.abs(lateral), "front": -ahead > np.abs(lateral)}


def _offset_in_frame(batch: SceneBatch, i: NDArray[np.int64], j: NDArray[np.int64]) -> tuple[NDArray, NDArray]:
    """Offset of ``i`` from ``j`` as (lateral, ahead): seen from ``j``'s nearest support border, or from the room
    centre when the scene has no support; lateral > 0 is to the left."""
    p = batch.primitives
    scenes = batch.scene_of[j]
    xy = p.centroid[j, :2]
    forward = np.zeros((len(j), 2))
    present = batch.supports.present[scenes]
    if np.any(present):
        f, _ = border_frame(xy[present], batch.supports.polygon[scenes[present]])
        forward[present] = f
    norm = np.linalg.norm(xy, axis=1, keepdims=True)
    room = -xy / np.where(norm > 1e-6, norm, 1.0)
    forward[~present] = np.where(norm[~present] > 1e-6, room[~present], np.array([[1.0, 0.0]]))
    left = np.stack([-forward[:, 1], forward[:, 0]], axis=1)
    delta = p.centroid[i, :2] - xy
    return np.einsum("nk,nk->n", delta, left), np.einsum("nk,nk->n", delta, forward)
