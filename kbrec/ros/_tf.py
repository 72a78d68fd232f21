"""``tf2_msgs/TFMessage`` as 4x4 transforms, and the chain from a sensor's frame to the world frame.

A tf tree gives each child frame one parent. :class:`TransformBuffer` keeps the last 10 s of every dynamic edge
(``/tf``; tf2's default cache) and the one transform of a static edge (``/tf_static``), and chains them: a
frame's pose in the world at a time is the product of the edges up to their common root, each interpolated
between the two transforms around that time (translation linearly, rotation along the great circle), as tf2
interpolates. Outside the times an edge has, its nearest transform is taken (tf2 would refuse to extrapolate).
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation, Slerp

from kbrec.ros._errors import MessageError
from kbrec.ros._typestore import header_ns

__all__ = ["TransformBuffer", "transform_matrix", "transforms_from_msg", "pose_matrix", "WORLD_FRAMES", "HISTORY_NS"]

Array = NDArray[np.float64]

WORLD_FRAMES = ("map", "odom")
"""The world frames tried in turn when none is named (REP 105: ``map``, else ``odom``); both are z up."""


def _frame(name: str) -> str:
    return str(name).lstrip("/")  # ROS 1 habits: "/map" is "map"


def transform_matrix(translation: tuple[float, float, float], rotation: tuple[float, float, float, float]) -> Array:
    """The 4x4 matrix of a translation and a unit quaternion (x, y, z, w).

    Raises
    ------
    MessageError
        A zero or non-finite quaternion, or a non-finite translation.
    """
    q = np.asarray(rotation, dtype=np.float64)
    t = np.asarray(translation, dtype=np.float64)
    if not (np.isfinite(q).all() and np.isfinite(t).all()) or np.linalg.norm(q) < 1e-9:
        raise MessageError(f"transform with translation {t.tolist()} and quaternion {q.tolist()} is not a pose "
                           "(a zero or non-finite quaternion, or a non-finite translation)")
    out = np.eye(4)
    out[:3, :3] = Rotation.from_quat(q / np.linalg.norm(q)).as_matrix()
    out[:3, 3] = t
    return out


def pose_matrix(pose: Any) -> Array:
    """The 4x4 matrix of a ``geometry_msgs/Pose``."""
    p, o = pose.position, pose.orientation
    return transform_matrix((p.x, p.y, p.z), (o.x, o.y, o.z, o.w))


def transforms_from_msg(msg: Any) -> list[tuple[str, str, int, Array]]:
    """(parent frame, child frame, stamp in ns, child-to-parent 4x4 transform) for each transform of a TFMessage."""
    out = []
    for ts in msg.transforms:
        tr, rot = ts.transform.translation, ts.transform.rotation
        out.append((_frame(ts.header.frame_id), _frame(ts.child_frame_id), header_ns(ts.header),
                    transform_matrix((tr.x, tr.y, tr.z), (rot.x, rot.y, rot.z, rot.w))))
    return out


HISTORY_NS = 10_000_000_000
"""How long a dynamic edge's transforms are kept, ns (tf2's default cache time)."""


@dataclass(kw_only=True)
class _Edge:
    parent: str
    static: bool
    stamps: list[int] = field(default_factory=list)
    matrices: list[Array] = field(default_factory=list)

    def at(self, stamp: int | None) -> Array:
        """The child-to-parent transform at ``stamp`` (None: the latest), interpolated between the two around it."""
        if stamp is None or self.static or len(self.stamps) == 1:
            return self.matrices[-1]
        i = bisect.bisect_left(self.stamps, stamp)
        if i == 0:
            return self.matrices[0]
        if i == len(self.stamps):
            return self.matrices[-1]
        (t0, t1), (m0, m1) = self.stamps[i - 1:i + 1], self.matrices[i - 1:i + 1]
        if self.stamps[i] == stamp or t1 == t0:
            return self.matrices[i]
        a = (stamp - t0) / (t1 - t0)
        out = np.eye(4)
        out[:3, :3] = Slerp([0.0, 1.0], Rotation.from_matrix(np.stack([m0[:3, :3], m1[:3, :3]])))([a]).as_matrix()[0]
        out[:3, 3] = (1 - a) * m0[:3, 3] + a * m1[:3, 3]
        return out


class TransformBuffer:
    """The recent transforms of every edge of a tf tree, and lookups along it at a time.

    Examples
    --------
    >>> buffer = TransformBuffer()                      # doctest: +SKIP
    >>> buffer.add(tf_message)                          # doctest: +SKIP
    >>> buffer.lookup("map", "camera_optical_frame")    # doctest: +SKIP
    """

    def __init__(self) -> None:
        self._edges: dict[str, _Edge] = {}
        self.latest: int | None = None  # the newest stamp of a dynamic transform, ns

    def add(self, msg: Any, *, static: bool = False) -> None:
        """Take in a TFMessage (``static``: from ``/tf_static``, valid at all times); a child given a new parent is
        re-parented, as tf does, and its history starts again."""
        for parent, child, stamp, matrix in transforms_from_msg(msg):
            if parent == child:
                continue
            edge = self._edges.get(child)
            if edge is None or edge.parent != parent or edge.static != static or static:
                edge = self._edges[child] = _Edge(parent=parent, static=static)
            i = bisect.bisect_right(edge.stamps, stamp)  # bags are nearly in order: an insertion near the end
            edge.stamps.insert(i, stamp)
            edge.matrices.insert(i, matrix)
            old = bisect.bisect_left(edge.stamps, edge.stamps[-1] - HISTORY_NS)
            if old:
                del edge.stamps[:old], edge.matrices[:old]
            if not static:
                self.latest = stamp if self.latest is None else max(self.latest, stamp)

    @property
    def frames(self) -> set[str]:
        return set(self._edges) | {e.parent for e in self._edges.values()}

    def _to_root(self, frame: str, stamp: int | None) -> tuple[str, Array]:
        """The root above ``frame`` and the frame-to-root transform at ``stamp``."""
        out, seen = np.eye(4), {frame}
        while frame in self._edges:
            edge = self._edges[frame]
            out = edge.at(stamp) @ out
            frame = edge.parent
            if frame in seen:  # a loop: tf would refuse it; stop where it closes
                break
            seen.add(frame)
        return frame, out

    def lookup(self, target: str, source: str, stamp: int | None = None) -> Array | None:
        """The 4x4 transform taking ``source`` coordinates to ``target`` coordinates at time ``stamp`` (ns; None:
        the latest transforms), or None when the two frames are not (yet) connected."""
        target, source = _frame(target), _frame(source)
        if target == source:
            return np.eye(4)
        root_s, source_to_root = self._to_root(source, stamp)
        root_t, target_to_root = self._to_root(target, stamp)
        if root_s != root_t:
            return None
        return np.linalg.inv(target_to_root) @ source_to_root

    def world_frame(self, preferred: str | None = None) -> str | None:
        """``preferred`` if given, else the first of :data:`WORLD_FRAMES` the tree knows, else None."""
        if preferred:
            return _frame(preferred)
        return next((f for f in WORLD_FRAMES if f in self.frames), None)
