"""A picture of a segmentation, for a person to judge it: the colour image beside the segments (for an organised
cloud, pixel by pixel), or a top and a side view of the points coloured by segment (for any other cloud).

matplotlib loads when a picture is drawn, not when kbrec.perception is imported.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from kbrec._atomic import atomic_write
from kbrec.perception._cloud import Cloud
from kbrec.perception._prepare import apply_transform
from kbrec.perception._segment import Segmentation

__all__ = ["pixel_segments", "plot_segmentation"]

Array = NDArray[np.float64]


def pixel_segments(cloud: Cloud, segmentation: Segmentation, *, scale: float = 1.0, reach: float | None = None) -> NDArray[np.int64]:
    """Segment of each input point (-1: none, or no return): the segment of the nearest segmented point within
    ``reach`` (default: two grid cells of the segmentation's points) after the segmentation's transform."""
    out = np.full(len(cloud), -1, dtype=np.int64)
    seg_points = segmentation.cloud.points
    finite = np.isfinite(cloud.points).all(axis=1)
    if not len(seg_points) or not finite.any():
        return out
    world = apply_transform(cloud.points[finite] * scale, segmentation.transform)
    tree = cKDTree(seg_points)
    if reach is None:
        spacing, _ = tree.query(seg_points[:: max(1, len(seg_points) // 2000)], k=2)
        reach = 2.0 * float(np.median(spacing[:, 1]))
    distance, nearest = tree.query(world, distance_upper_bound=reach, workers=-1)
    hit = np.isfinite(distance)
    labels = np.full(len(world), -1, dtype=np.int64)
    labels[hit] = segmentation.segment_of[nearest[hit]]
    out[finite] = labels
    return out


def _palette(n: int) -> Array:
    import matplotlib

    cmap = matplotlib.colormaps["tab20"]
    return np.array([cmap(i % 20)[:3] for i in range(max(n, 1))])


def plot_segmentation(path: str | Path, cloud: Cloud, segmentation: Segmentation, *, scale: float = 1.0,
                      names: list[str] | None = None, title: str = "") -> Path:
    """Write a PNG of ``segmentation`` of ``cloud``; ``names`` (one per segment, e.g. recognised classes) label
    the segments, else their ids."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    n = segmentation.n_segments
    names = names if names is not None else [str(i) for i in segmentation.scene.object_ids]
    colours = _palette(n)
    labels = pixel_segments(cloud, segmentation, scale=scale)
    grey = np.array([0.85, 0.85, 0.85])
    painted = np.where(labels[:, None] >= 0, colours[np.maximum(labels, 0)], grey)
    painted[~np.isfinite(cloud.points).all(axis=1)] = 1.0
    if cloud.grid is not None:
        rows, cols = cloud.grid
        fig, axes = plt.subplots(1, 2, figsize=(12, 4.8))
        shown = cloud.colors if cloud.colors is not None else np.repeat(_depth_shade(cloud)[:, None], 3, axis=1)
        axes[0].imshow(np.clip(np.nan_to_num(shown, nan=1.0), 0, 1).reshape(rows, cols, 3))
        axes[0].set_title("colour" if cloud.colors is not None else "depth")
        axes[1].imshow(painted.reshape(rows, cols, 3))
        axes[1].set_title(f"{n} segments")
        pixel = np.indices((rows, cols)).reshape(2, -1).T
        for i in range(n):
            where = pixel[labels == i]
            if len(where):
                r, c = np.median(where, axis=0)
                axes[1].text(c, r, names[i], fontsize=7, ha="center", va="center",
                             bbox={"boxstyle": "round,pad=0.15", "fc": "white", "alpha": 0.7, "lw": 0})
        for ax in axes:
            ax.set_axis_off()
    else:
        pts = segmentation.cloud.points
        own = segmentation.segment_of
        c = np.where(own[:, None] >= 0, colours[np.maximum(own, 0)], grey)
        fig, axes = plt.subplots(1, 2, figsize=(12, 5))
        for ax, (a, b), view in zip(axes, ((0, 1), (0, 2)), ("top view (x, y)", "side view (x, z)")):
            ax.scatter(pts[:, a], pts[:, b], s=0.5, c=c, linewidths=0)
            ax.set_aspect("equal")
            ax.set_title(view)
            for i in range(n):
                where = pts[own == i]
                if len(where):
                    ax.text(*np.median(where[:, [a, b]], axis=0), names[i], fontsize=7, ha="center")
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=80)
    plt.close(fig)
    path = Path(path)
    with atomic_write(path, "wb") as fh:
        fh.write(buffer.getvalue())
    return path


def _depth_shade(cloud: Cloud) -> Array:
    """Grey levels from the distance to the sensor (near is dark), for a cloud without colours."""
    d = np.linalg.norm(cloud.points, axis=1)
    lo, hi = np.nanpercentile(d, [1, 99]) if np.isfinite(d).any() else (0.0, 1.0)
    return np.clip((d - lo) / max(hi - lo, 1e-9), 0, 1)
