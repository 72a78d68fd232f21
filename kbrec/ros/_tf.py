"""``tf2_msgs/TFMessage`` as 4x4 transforms, and the chain from a sensor's frame to the world frame.

A tf tree gives each child frame one parent. :class:`TransformBuffer` keeps the latest transform of every edge,
static (``/tf_static``) and dynamic (``/tf``) alike, and chains them: a frame's pose in the world is the product
of the edges up to their common root. It does not interpolate in time: a replay feeds it the bag's transforms in
the order they were recorded, so each frame is looked up with the latest transform received before it.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from kbrec.ros._errors import MessageError
from kbrec.ros._typestore import header_ns

__all__ = ["TransformBuffer", "transform_matrix", "transforms_from_msg", "pose_matrix", "WORLD_FRAMES"]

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


class TransformBuffer:
    """The latest transform of every edge of a tf tree, and lookups along it.

    Examples
    --------
    >>> buffer = TransformBuffer()                      # doctest: +SKIP
    >>> buffer.add(tf_message)                          # doctest: +SKIP
    >>> buffer.lookup("map", "camera_optical_frame")    # doctest: +SKIP
    """

    def __init__(self) -> None:
        self._parent: dict[str, tuple[str, Array]] = {}

    def add(self, msg: Any) -> None:
        """Take in a TFMessage; a child given a new parent is re-parented, as tf does."""
        for parent, child, _, matrix in transforms_from_msg(msg):
            if parent != child:
                self._parent[child] = (parent, matrix)

    @property
    def frames(self) -> set[str]:
        return set(self._parent) | {p for p, _ in self._parent.values()}

    def _to_root(self, frame: str) -> tuple[str, Array]:
        """The root above ``frame`` and the frame-to-root transform."""
        out, seen = np.eye(4), {frame}
        while frame in self._parent:
            frame, matrix = self._parent[frame]
            out = matrix @ out
            if frame in seen:  # a loop: tf would refuse it; stop where it closes
                break
            seen.add(frame)
        return frame, out

    def lookup(self, target: str, source: str) -> Array | None:
        """The 4x4 transform taking ``source`` coordinates to ``target`` coordinates, or None when the two frames are
        not (yet) connected."""
        target, source = _frame(target), _frame(source)
        if target == source:
            return np.eye(4)
        root_s, source_to_root = self._to_root(source)
        root_t, target_to_root = self._to_root(target)
        if root_s != root_t:
            return None
        return np.linalg.inv(target_to_root) @ source_to_root

    def world_frame(self, preferred: str | None = None) -> str | None:
        """``preferred`` if given, else the first of :data:`WORLD_FRAMES` the tree knows, else None."""
        if preferred:
            return _frame(preferred)
        return next((f for f in WORLD_FRAMES if f in self.frames), None)
