"""A top-down picture of one frame of the world model, like the published Fig. 3: anchors as boxes (in view /
out of view), context edges, the table polygon and centre, the camera and the recognised labels."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from kbrec._atomic import atomic_write

__all__ = ["plot_frame"]


def plot_frame(frame: dict[str, Any], path: str | Path, *, title: str | None = None) -> Path:
    """Draw ``frame`` (anchors, result, camera, support; see :func:`simulate_waiter`'s ``plot_frame``) to a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Polygon

    anchors, result, camera, support = frame["anchors"], frame["result"], frame["camera"], frame["support"]
    truth = frame.get("truth", {})
    in_view = {o.anchor_id for o in result.objects}
    in_graph = in_view | set(result.context)
    fig, ax = plt.subplots(figsize=(7.5, 8.2), dpi=110)
    if support.present[0]:
        poly = support.polygon[0]
        ax.add_patch(Polygon(poly, closed=True, facecolor="#f3ead9", edgecolor="#8a6d3b", lw=1.5, label="table (fused)"))
        ax.plot(*support.centre[0, :2], marker="+", color="#8a6d3b", ms=14, mew=2, label="table centre")
    centre = {a.id: np.array(a.centroid[:2]) for a in anchors}
    for a_id, b_id in result.edges:
        if a_id in centre and b_id in centre:
            ax.plot(*zip(centre[a_id], centre[b_id]), color="#999999", lw=0.7, zorder=1)
    for a in anchors:
        axes = np.array(a.axes)
        ext = np.array(a.extents)
        corners = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]]) * 0.5
        xy = np.array(a.centroid[:2]) + corners[:, :1] * ext[0] * axes[:2, 0] + corners[:, 1:] * ext[1] * axes[:2, 1]
        colour = "#2ca02c" if a.id in in_view else ("#1f77b4" if a.id in in_graph else "#bbbbbb")
        ax.add_patch(Polygon(xy, closed=True, facecolor=colour, alpha=0.35, edgecolor=colour, lw=1.2, zorder=2))
        wrong = a.id in truth and truth[a.id] is not None and truth[a.id] != a.class_name
        ax.text(a.centroid[0], a.centroid[1], a.class_name + (f"\n(true {truth[a.id]})" if wrong else ""), fontsize=6.5,
                ha="center", va="center", color="#b00000" if wrong else "black", zorder=3)
    cam = np.array(camera.position[:2])
    forward = np.array(camera.target[:2]) - cam
    forward /= max(np.linalg.norm(forward), 1e-9)
    half = np.radians(camera.fov_deg) / 2
    for sign in (-1, 1):
        c, s = np.cos(sign * half), np.sin(sign * half)
        ray = np.array([c * forward[0] - s * forward[1], s * forward[0] + c * forward[1]])
        ax.plot(*zip(cam, cam + 1.6 * ray), color="#d62728", lw=1, ls="--")
    ax.plot(*cam, marker="o", color="#d62728", ms=8, label="camera")
    ax.plot([], [], color="#2ca02c", lw=6, alpha=0.5, label="in view (detected this frame)")
    ax.plot([], [], color="#1f77b4", lw=6, alpha=0.5, label="out of view, in the scene graph")
    ax.plot([], [], color="#bbbbbb", lw=6, alpha=0.5, label="other anchors")
    ax.plot([], [], color="#999999", lw=1, label="context edges (CRF)")
    ax.set_aspect("equal")
    pts = np.array([a.centroid[:2] for a in anchors] + [cam]) if anchors else cam[None]
    if support.present[0]:  # the whole table in the picture
        pts = np.concatenate([pts, support.vertices(0)])
    lo, hi = pts.min(axis=0) - 0.25, pts.max(axis=0) + 0.25
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.09), ncol=3, fontsize=7, frameon=False)
    ax.set_title(title or f"world model at t = {result.timestamp:.0f} s: {len(in_view)} in view, "
                 f"{len(result.context)} out of view in the scene graph, {len(anchors)} anchors", fontsize=9)
    fig.tight_layout()
    path = Path(path)
    with atomic_write(path, "wb") as fh:
        fig.savefig(fh, format="png")
    plt.close(fig)
    return path
